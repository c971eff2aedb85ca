//! What the theorem covers, decided before any LMI is solved.
//!
//! The LMIs prove stability for a loop in which, at every instant t, the controller holds
//! ŷ = y1(s) of a sampling instant s with t − s ≤ δ_M, and the trigger condition
//! eᵀΩe ≤ σ y1ᵀΩy1 held at the last sampling instant (e = ŷ − y1 there). A scenario is
//! covered when its network provides exactly that:
//!
//! - **No loss, static rule** (the paper): δ_M = h + τM.
//! - **Loss with acknowledgements and at most d consecutive losses**: the dropout-as-delay
//!   argument (docs/loss-and-triggers.md) gives δ_M = (d+1)h + τM. The run records its
//!   longest burst, so whether it stayed inside the assumption is known afterwards.
//! - **Loss without acknowledgements**: not covered. The sensor's memory is the last *sent*
//!   value; when that packet is lost and y1 settles near it, the trigger stays silent
//!   while the controller holds an older value — for ever. No δ_M bounds that.
//! - **The dynamic rule**: not covered. Between transmissions it allows
//!   eᵀΩe < σ y1ᵀΩy1 + η/θ with η ≥ 0, so the condition the LMI's S-procedure relies on
//!   does not hold at the samples; the static certificate proves nothing about it.
//!
//! The verdict of a scenario that is not covered is `not-covered` with one of these reasons;
//! no LMI is solved for it and a launch refuses it without `--uncertified`.

use hamnet::scenario::TriggerKind;
use hamnet::Scenario;

/// Whether, and under which delay bound, the theorem covers a scenario.
#[derive(Debug, Clone, PartialEq)]
pub enum Coverage {
    /// The LMI at `delta_max` proves the loop stable (when it is feasible).
    Covered {
        /// The delay bound δ_M the LMI is posed at.
        delta_max: f64,
        /// With loss: the most consecutive losses the certificate assumes.
        max_consecutive_losses: Option<u64>,
    },
    /// No certificate of this kind says anything about the scenario; why.
    NotCovered(String),
}

/// Decides what the theorem covers for scenario `s`.
pub fn coverage(s: &Scenario) -> Coverage {
    if s.actuation.is_some() {
        return Coverage::NotCovered(
            "the two-channel loop ([actuation]) is not covered by the single-channel LMI".into(),
        );
    }
    if s.trigger.kind == TriggerKind::Dynamic {
        return Coverage::NotCovered(
            "the dynamic trigger rule is not covered: between transmissions it allows \
             e'Ωe up to σ·y1'Ωy1 + η/θ, so the static condition the LMI relies on does not \
             hold at the samples (use kind = \"static\" to certify)"
                .into(),
        );
    }
    let (h, tau_max) = (s.trigger.h, s.delay_bounds().1);
    let loss = s.loss_model();
    if loss.is_none() {
        return Coverage::Covered {
            delta_max: h + tau_max,
            max_consecutive_losses: None,
        };
    }
    if !s.network.ack {
        return Coverage::NotCovered(
            "packet loss with network.ack = false is not covered: the sensor triggers against \
             the last value it sent, so one lost packet can silence the trigger for ever while \
             the controller holds an older value (set network.ack = true and \
             certify.max_consecutive_losses)"
                .into(),
        );
    }
    let model_burst = loss.max_burst();
    let d = match (s.certify.max_consecutive_losses, model_burst) {
        (Some(d), Some(b)) if b > d => {
            return Coverage::NotCovered(format!(
                "the loss trace has {b} consecutive losses, more than \
                 certify.max_consecutive_losses = {d}"
            ))
        }
        (Some(d), _) => d,
        (None, Some(b)) => b,
        (None, None) => {
            return Coverage::NotCovered(
                "this loss model can lose any number of packets in a row: set \
                 certify.max_consecutive_losses = d to certify under the assumption of at \
                 most d (δ_M = (d+1)h + τM; the run records whether it held)"
                    .into(),
            )
        }
    };
    Coverage::Covered {
        delta_max: (d + 1) as f64 * h + tau_max,
        max_consecutive_losses: Some(d),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(overrides: &[&str]) -> Scenario {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &o).unwrap()
    }

    fn delta(c: Coverage) -> (f64, Option<u64>) {
        match c {
            Coverage::Covered {
                delta_max,
                max_consecutive_losses,
            } => (delta_max, max_consecutive_losses),
            Coverage::NotCovered(why) => panic!("not covered: {why}"),
        }
    }

    fn reason(c: Coverage) -> String {
        match c {
            Coverage::NotCovered(why) => why,
            c => panic!("covered: {c:?}"),
        }
    }

    #[test]
    fn the_papers_loop_is_covered_at_h_plus_tau_max() {
        let (d, losses) = delta(coverage(&paper(&[])));
        assert!((d - 0.3).abs() < 1e-12);
        assert_eq!(losses, None);
    }

    #[test]
    fn acknowledged_loss_with_bounded_bursts_is_covered_as_extra_delay() {
        let s = paper(&[
            "network.loss={kind=\"bernoulli\",p=0.1}",
            "network.ack=true",
            "certify.max_consecutive_losses=2",
        ]);
        let (d, losses) = delta(coverage(&s));
        assert!((d - (3.0 * 0.2 + 0.1)).abs() < 1e-12, "{d}");
        assert_eq!(losses, Some(2));
        // A trace's own longest (cyclic) burst is used when no bound is given.
        let s = paper(&[
            "network.loss={kind=\"trace\",values=[1,0,0,1,1]}",
            "network.ack=true",
        ]);
        assert_eq!(delta(coverage(&s)).1, Some(3));
    }

    #[test]
    fn what_the_theorem_does_not_cover_is_said_with_the_key_to_change() {
        let no_ack = paper(&["network.loss={kind=\"bernoulli\",p=0.1}"]);
        assert!(reason(coverage(&no_ack)).contains("network.ack"));
        let unbounded = paper(&[
            "network.loss={kind=\"bernoulli\",p=0.1}",
            "network.ack=true",
        ]);
        assert!(reason(coverage(&unbounded)).contains("certify.max_consecutive_losses"));
        let trace_over = paper(&[
            "network.loss={kind=\"trace\",values=[0,1,1,1]}",
            "network.ack=true",
            "certify.max_consecutive_losses=2",
        ]);
        assert!(reason(coverage(&trace_over)).contains("3 consecutive losses"));
        let dynamic = paper(&[
            "trigger.kind=\"dynamic\"",
            "trigger.lambda=0.9",
            "trigger.theta=5.0",
        ]);
        assert!(reason(coverage(&dynamic)).contains("dynamic"));
    }
}
