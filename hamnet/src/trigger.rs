//! The periodic event-triggering mechanism of eq. (ETM) and Girard's dynamic variant.
//!
//! At every sampling instant, with e = ŷ − y and Γ = σ·yᵀΩy − eᵀΩe, where ŷ is the
//! sensor's memory (the last *sent* sample; with acknowledgements the last *delivered* one):
//! - **static** (the paper): transmit iff Γ ≤ 0, i.e. eᵀΩe ≥ σ yᵀΩy;
//! - **dynamic** (Girard 2015): transmit iff η + θΓ ≤ 0, then
//!   η ← λη + σ yᵀΩy − e⁺ᵀΩe⁺ with e⁺ = 0 if transmitted and e otherwise.
//!
//! The first sample is always transmitted; σ = 0 transmits every sample (static rule);
//! η = 0 throughout is the static rule. With θλ ≥ 1 and η0 ≥ 0, η never goes negative.

use crate::link::PortValues;
use nalgebra::DMatrix;

/// Which rule decides a transmission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TriggerRule {
    /// Transmit iff eᵀΩe ≥ σ yᵀΩy.
    Static,
    /// Transmit iff η + θΓ ≤ 0; η filters Γ with rate λ.
    Dynamic {
        /// 0 < λ < 1.
        lambda: f64,
        /// θ with θλ ≥ 1.
        theta: f64,
        /// η at the first sample, ≥ 0.
        eta0: f64,
    },
}

/// The event trigger with parameters σ, Ω, its rule, the sensor's memory ŷ and (dynamic
/// rule) the internal variable η.
#[derive(Debug, Clone)]
pub struct Trigger {
    sigma: f64,
    omega: DMatrix<f64>,
    rule: TriggerRule,
    eta: f64,
    memory: Option<PortValues>,
    /// The memory before the last transmission: what an acknowledged loss reverts to.
    previous: Option<PortValues>,
    /// eᵀΩe against `previous` at the last transmission: what η would have subtracted had
    /// the sample not been sent (an acknowledged loss puts it back).
    unsent_error: f64,
}

impl Trigger {
    /// The paper's static rule. `omega` must be symmetric positive definite and `sigma ≥ 0`;
    /// the scenario validation guarantees both before a trigger is built.
    pub fn new(sigma: f64, omega: DMatrix<f64>) -> Self {
        Self::with_rule(sigma, omega, TriggerRule::Static)
    }

    /// A trigger with the given rule (parameters validated by the scenario).
    pub fn with_rule(sigma: f64, omega: DMatrix<f64>, rule: TriggerRule) -> Self {
        let eta = match rule {
            TriggerRule::Static => 0.0,
            TriggerRule::Dynamic { eta0, .. } => eta0,
        };
        Self {
            sigma,
            omega,
            rule,
            eta,
            memory: None,
            previous: None,
            unsent_error: 0.0,
        }
    }

    /// (eᵀΩe, yᵀΩy) with e = ŷ − y.
    fn forms(&self, last: &[f64], y: &[f64]) -> (f64, f64) {
        if let ([l], [v]) = (last, y) {
            // One port (the paper's): the general sums' one term each, from 0.0 as they.
            let (w, e) = (self.omega[(0, 0)], l - v);
            return (0.0 + e * w * e, 0.0 + v * w * v);
        }
        let m = y.len();
        let mut ee = 0.0;
        let mut yy = 0.0;
        for i in 0..m {
            for j in 0..m {
                let w = self.omega[(i, j)];
                ee += (last[i] - y[i]) * w * (last[j] - y[j]);
                yy += y[i] * w * y[j];
            }
        }
        (ee, yy)
    }

    /// The static rule's value eᵀΩe − σyᵀΩy with e = ŷ − y (∞ before the first sample).
    pub fn condition(&self, y: &[f64]) -> f64 {
        match &self.memory {
            None => f64::INFINITY,
            Some(last) => {
                let (ee, yy) = self.forms(last, y);
                ee - self.sigma * yy
            }
        }
    }

    /// Decides on the sample `y` taken at a sampling instant, remembers it when sent and
    /// (dynamic rule) updates η.
    pub fn decide(&mut self, y: &[f64]) -> bool {
        let (send, gamma_after) = match &self.memory {
            None => {
                let (_, yy) = self.forms(y, y);
                self.unsent_error = 0.0;
                (true, self.sigma * yy)
            }
            Some(last) => {
                let (ee, yy) = self.forms(last, y);
                self.unsent_error = ee;
                let gamma = self.sigma * yy - ee;
                let send = match self.rule {
                    TriggerRule::Static => gamma <= 0.0,
                    TriggerRule::Dynamic { theta, .. } => self.eta + theta * gamma <= 0.0,
                };
                // Γ after the decision: e⁺ = 0 when sent.
                (send, if send { self.sigma * yy } else { gamma })
            }
        };
        if let TriggerRule::Dynamic { lambda, .. } = self.rule {
            self.eta = lambda * self.eta + gamma_after;
        }
        if send {
            std::mem::swap(&mut self.previous, &mut self.memory);
            match &mut self.memory {
                Some(m) => m.copy_from_slice(y),
                None => self.memory = Some(PortValues::from_slice(y)),
            }
        }
        send
    }

    /// The network acknowledged that the last transmission was lost: from the next sample
    /// on, the trigger compares against the value the controller actually holds, and η is
    /// updated as for a sample that was not sent (e⁺ = e against that value), clamped at 0
    /// so that η ≥ 0 stays an invariant.
    pub fn revert_last_transmission(&mut self) {
        std::mem::swap(&mut self.previous, &mut self.memory);
        self.previous = None;
        if let TriggerRule::Dynamic { .. } = self.rule {
            self.eta = (self.eta - self.unsent_error).max(0.0);
        }
    }

    /// The sensor's memory ŷ, `None` before the first sample.
    pub fn last_sent(&self) -> Option<&[f64]> {
        self.memory.as_deref()
    }

    /// The dynamic rule's η (0 for the static rule).
    pub fn eta(&self) -> f64 {
        self.eta
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar(sigma: f64) -> Trigger {
        Trigger::new(sigma, DMatrix::from_element(1, 1, 2.0))
    }

    #[test]
    fn the_first_sample_is_always_sent() {
        let mut t = scalar(100.0);
        assert!(t.decide(&[0.0]));
    }

    #[test]
    fn zero_sigma_is_periodic_sampling() {
        let mut t = scalar(0.0);
        assert!([1.0, 1.0, 0.5, 0.5, 0.0].iter().all(|&y| t.decide(&[y])));
    }

    #[test]
    fn a_hand_made_sequence_sends_when_the_error_is_large_enough() {
        // σ = 0.25: send iff (ŷ − y)² ≥ 0.25 y², i.e. |ŷ − y| ≥ |y|/2.
        let mut t = scalar(0.25);
        let ys = [1.0, 0.9, 0.7, 0.66, 0.4, 0.39, -0.1, 0.0];
        let sent: Vec<bool> = ys.iter().map(|&y| t.decide(&[y])).collect();
        // 1.0 first; 0.9: 0.01 < 0.2025 no; 0.7: 0.09 < 0.1225 no; 0.66: 0.1156 ≥ 0.1089 yes;
        // 0.4: 0.0676 ≥ 0.04 yes; 0.39: 0.0001 < 0.038 no; −0.1: 0.25 ≥ 0.0025 yes;
        // 0.0: 0.01 ≥ 0 yes (equality of the rule counts as a send).
        assert_eq!(
            sent,
            vec![true, false, false, true, true, false, true, true]
        );
        assert_eq!(t.last_sent(), Some(&[0.0][..]));
    }

    #[test]
    fn omega_cancels_for_a_scalar_output() {
        let mut a = Trigger::new(0.3, DMatrix::from_element(1, 1, 1.0));
        let mut b = Trigger::new(0.3, DMatrix::from_element(1, 1, 17.0));
        for k in 0..50 {
            let y = [(k as f64 * 0.37).sin()];
            assert_eq!(a.decide(&y), b.decide(&y));
        }
    }

    #[test]
    fn a_matrix_omega_weights_the_components() {
        // Ω = diag(1, 0.01): an error in the second component barely counts.
        let omega = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.01]);
        let mut t = Trigger::new(0.1, omega);
        assert!(t.decide(&[1.0, 1.0]));
        assert!(!t.decide(&[1.0, 0.0]));
        assert!(t.decide(&[0.5, 1.0]));
    }

    fn dynamic(sigma: f64, lambda: f64, theta: f64, eta0: f64) -> Trigger {
        Trigger::with_rule(
            sigma,
            DMatrix::from_element(1, 1, 1.0),
            TriggerRule::Dynamic {
                lambda,
                theta,
                eta0,
            },
        )
    }

    /// A decaying, oscillating output like the pendulum's.
    fn signal(k: usize) -> f64 {
        (-(k as f64) * 0.01).exp() * (k as f64 * 0.2).cos()
    }

    #[test]
    fn a_dynamic_rule_whose_eta_stays_zero_is_the_static_rule() {
        // σ = 0: Γ = −eᵀΩe ≤ 0, so the static rule sends every sample; the dynamic rule
        // then keeps η = λ·0 + σyᵀΩy − 0 = 0 and sends iff −θeᵀΩe ≤ 0: every sample too.
        let mut s = scalar(0.0);
        let mut d = dynamic(0.0, 0.5, 2.0, 0.0);
        for k in 0..200 {
            let y = [signal(k)];
            assert_eq!(s.decide(&y), d.decide(&y), "sample {k}");
            assert_eq!(d.eta(), 0.0);
        }
    }

    #[test]
    fn eta_never_goes_negative_when_theta_lambda_is_at_least_one() {
        for &(lambda, theta) in &[(0.9, 1.0 / 0.9), (0.5, 2.0), (0.9, 5.0), (0.2, 50.0)] {
            let mut d = dynamic(0.1, lambda, theta, 0.0);
            for k in 0..2000 {
                d.decide(&[signal(k)]);
                assert!(
                    d.eta() >= -1e-15,
                    "λ {lambda} θ {theta} k {k}: η {}",
                    d.eta()
                );
            }
        }
    }

    #[test]
    fn the_dynamic_rule_sends_no_more_than_the_static_rule_on_the_same_signal() {
        // Not a theorem for closed loops (the signals differ there), but on one open-loop
        // signal the dynamic rule with η ≥ 0 waits at least as long after each send.
        let mut s = scalar(0.1);
        let mut d = dynamic(0.1, 0.9, 5.0, 0.0);
        let sent_s = (0..2000).filter(|&k| s.decide(&[signal(k)])).count();
        let sent_d = (0..2000).filter(|&k| d.decide(&[signal(k)])).count();
        assert!(sent_d < sent_s, "dynamic {sent_d}, static {sent_s}");
    }

    #[test]
    fn an_acknowledged_loss_puts_the_memory_back_to_the_delivered_value() {
        let mut t = scalar(0.25);
        assert!(t.decide(&[1.0]));
        assert!(t.decide(&[0.4]));
        t.revert_last_transmission();
        assert_eq!(t.last_sent(), Some(&[1.0][..]));
        // Compared with 1.0 again, 0.45 is far enough to send (0.3025 ≥ 0.05).
        assert!(t.decide(&[0.45]));
        assert_eq!(t.last_sent(), Some(&[0.45][..]));
    }

    #[test]
    fn an_acknowledged_loss_updates_eta_as_for_a_sample_that_was_not_sent() {
        // σ = 0.25, λ = 0.5, θ = 2: sample 1.0 (first, sent): η = 0.5·0 + 0.25 = 0.25.
        // Sample 0.4: e = 0.6, Γ = 0.25·0.16 − 0.36 = −0.32, η + θΓ = −0.39 ≤ 0: sent,
        // η = 0.125 + 0.04 = 0.165. Lost and acknowledged: e⁺ = 0.6 after all, so
        // η = 0.125 + 0.04 − 0.36 < 0 → clamped to 0.
        let mut d = dynamic(0.25, 0.5, 2.0, 0.0);
        assert!(d.decide(&[1.0]));
        assert!((d.eta() - 0.25).abs() < 1e-15);
        assert!(d.decide(&[0.4]));
        assert!((d.eta() - 0.165).abs() < 1e-15);
        d.revert_last_transmission();
        assert_eq!(d.eta(), 0.0);
        assert_eq!(d.last_sent(), Some(&[1.0][..]));
    }
}
