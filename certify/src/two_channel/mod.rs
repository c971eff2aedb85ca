//! The two-channel loop of the paper's Remark 1: the sensor channel (y1 sampled every h1,
//! event-triggered with (σ1, Ω1), delayed τ1 ≤ τ1M) AND the actuation channel (y2 sampled
//! every h2, event-triggered with (σ2, Ω2), delayed τ2 ≤ τ2M; the plant holds u1 = −ŷ2).
//!
//! The derivation (closed loop, functional V = H + ∇HᵀP∇H + V₂(Q1, δ1M) + V₂(Q2, δ2M),
//! one Wirtinger bound per delay, one S-procedure term per trigger, the Ξ blocks, the ν
//! elimination, why the Hessian vertices suffice, and the reduction to today's LMI) is in
//! `docs/two-channel-lmi.md`.
//!
//! - [`matrices`]: the two-channel matrices from an `Interconnection` and Ξ (full and
//!   ν-reduced) from one generic builder over a list of channels; with the one sensor
//!   channel and A_direct = A it is today's `crate::lmi::full_xi`.
//! - [`solve`]: the Clarabel SDP (same margin conventions as `crate::solve`).
//! - [`verify`]: the independent eigenvalue re-check of the FULL Ξ.
//! - [`check_two_channel`]: the verdict, with the single-channel `check`'s rules: certified
//!   only when Clarabel says `Solved` and the re-check confirms.

pub mod matrices;
pub mod solve;
pub mod verify;

pub use matrices::{
    full_xi, full_xi_of_channels, one_channel_full_xi, one_channel_reduced_xi, reduced_xi,
    reduced_xi_of_channels, Channel, ChannelParams, TwoChannelDecision, TwoChannelMatrices,
};
pub use solve::{solve_two_channel, TwoChannelSolve};
pub use verify::{verify_two_channel, TwoChannelVerification};

use crate::bisect::{bisect, check_tolerance};
use crate::check::{CertifyError, Problem, Verdict};
use clarabel::solver::SolverStatus;

/// The result of one two-channel check, with its evidence.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoChannelResult {
    /// Certified, infeasible or undecided.
    pub verdict: Verdict,
    /// (σ1, δ1M = h1 + τ1M) of the sensor channel.
    pub sensor: ChannelParams,
    /// (σ2, δ2M = h2 + τ2M) of the actuation channel.
    pub actuation: ChannelParams,
    /// Clarabel's final status, as its Debug name.
    pub solver_status: String,
    /// Solver wall time (s).
    pub solve_time_s: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The re-verified worst eigenvalue margin, when a point was re-checked.
    pub margin: Option<f64>,
    /// The solver's own margin t (NaN without a point).
    pub solver_margin: f64,
    /// P, Q1, Q2, Ω1, Ω2, present when the solver returned a point.
    pub decision: Option<TwoChannelDecision>,
    /// The independent re-check of `decision`.
    pub verification: Option<TwoChannelVerification>,
    /// One sentence explaining the verdict.
    pub reason: String,
}

fn validate(
    par: ChannelParams,
    sigma: &'static str,
    delta: &'static str,
) -> Result<(), CertifyError> {
    if !par.sigma.is_finite() || par.sigma < 0.0 {
        return Err(CertifyError::Parameter {
            name: sigma,
            requirement: "finite and ≥ 0",
            value: par.sigma,
        });
    }
    if !par.delta_max.is_finite() || par.delta_max <= 0.0 {
        return Err(CertifyError::Parameter {
            name: delta,
            requirement: "finite and > 0",
            value: par.delta_max,
        });
    }
    Ok(())
}

/// The verdict of a solve, by the rules of the single-channel check: `Solved` and a
/// confirmed re-check → certified; a primal infeasibility certificate → infeasible;
/// anything else (including `AlmostSolved` with a good point) → undecided.
fn judge(
    pb: &Problem,
    tc: &TwoChannelMatrices,
    sensor: ChannelParams,
    actuation: ChannelParams,
    out: TwoChannelSolve,
) -> TwoChannelResult {
    let verification = out
        .decision
        .as_ref()
        .map(|d| verify_two_channel(tc, &pb.vertices, sensor, actuation, d));
    let (verdict, reason) = match out.status {
        SolverStatus::Solved => match &verification {
            Some(v) if v.confirmed => (
                Verdict::Certified,
                format!(
                    "re-verified (full two-channel Ξ at {} vertices): worst eigenvalue margin {:.3e}",
                    pb.vertices.len(),
                    v.margin
                ),
            ),
            Some(v) => (
                Verdict::Undecided,
                format!(
                    "the solver reported a solution but the independent re-check gives margin {:.3e} (not positive)",
                    v.margin
                ),
            ),
            None => (Verdict::Undecided, "the solver returned no point".into()),
        },
        SolverStatus::PrimalInfeasible => (
            Verdict::Infeasible,
            format!(
                "Clarabel returned a primal infeasibility certificate: no P, Q1, Q2, Ω1, Ω2 with margin ε = {:e}",
                crate::solve::MARGIN_EPS
            ),
        ),
        other => (
            Verdict::Undecided,
            format!("the solver is unsure ({other:?}); neither certified nor infeasible"),
        ),
    };
    TwoChannelResult {
        verdict,
        sensor,
        actuation,
        solver_status: format!("{:?}", out.status),
        solve_time_s: out.solve_time_s,
        iterations: out.iterations,
        margin: verification.as_ref().map(|v| v.margin),
        solver_margin: out.margin,
        decision: out.decision,
        verification,
        reason,
    }
}

/// Checks the two-channel loop of `pb` (its Hessians: `pb.vertices`, local or global)
/// with the sensor channel at (σ1, δ1M) and the actuation channel at (σ2, δ2M).
pub fn check_two_channel(
    pb: &Problem,
    sensor: ChannelParams,
    actuation: ChannelParams,
) -> Result<TwoChannelResult, CertifyError> {
    validate(sensor, "sensor sigma", "sensor delta_max = h1 + tau1_max")?;
    validate(
        actuation,
        "actuation sigma",
        "actuation delta_max = h2 + tau2_max",
    )?;
    let tc = TwoChannelMatrices::new(&pb.ic);
    let out = solve_two_channel(
        &tc,
        &pb.vertices,
        sensor,
        actuation,
        (&pb.omega, &pb.actuation_omega),
    )?;
    Ok(judge(pb, &tc, sensor, actuation, out))
}

/// The largest certified actuation threshold σ2 at one (sensor, δ2M).
#[derive(Debug, Clone, PartialEq)]
pub struct ActuationSigmaMax {
    /// The actuation channel's δ2M searched at (s).
    pub delta_max: f64,
    /// The largest σ2 found certified; None when not even σ2 = 0 is certified.
    pub sigma_max: Option<f64>,
    /// The smallest σ2 known not to be certified (infinite if none failed up to the
    /// search cap of 1e3).
    pub sigma_upper: f64,
    /// Checks made.
    pub solves: u32,
    /// Solver wall time summed over the checks (s).
    pub solve_time_s: f64,
    /// The certified result at `sigma_max`.
    pub at_max: Option<TwoChannelResult>,
    /// Every σ2 checked, in order, with its verdict (an undecided σ2 counts as not
    /// certified; the verdict at `sigma_upper` says whether the bracket's upper end is
    /// proven infeasible or only undecided).
    pub checks: Vec<(f64, Verdict)>,
}

/// σ2_max for the actuation channel at δ2M, with the sensor channel fixed, by bisection
/// to `tol` in σ2. Sound because feasibility is monotone in σ2 (σ2𝒢2ᵀΩ2𝒢2 ⪰ 0 only
/// grows Ξ); undecided checks count as not certified.
///
/// The bracket is found on a ladder, not from σ2 = 0: at σ2 = 0 the supremum of the
/// margin is approached only as Ω2 → ∞ (e2 is forced to zero), so Clarabel often stops
/// at `AlmostSolved` there although small positive σ2 are certified. The ladder is
/// 0.01 · 2ᵏ upwards while certified, else 1e-3, 1e-4, 1e-5, 1e-6 and finally 0
/// downwards until one is certified.
pub fn max_actuation_sigma(
    pb: &Problem,
    sensor: ChannelParams,
    delta2_max: f64,
    tol: f64,
) -> Result<ActuationSigmaMax, CertifyError> {
    check_tolerance(tol)?;
    let mut checks = Vec::new();
    let mut time = 0.0;
    let mut certified = |sigma: f64| -> Result<Option<TwoChannelResult>, CertifyError> {
        let r = check_two_channel(
            pb,
            sensor,
            ChannelParams {
                sigma,
                delta_max: delta2_max,
            },
        )?;
        checks.push((sigma, r.verdict));
        time += r.solve_time_s;
        Ok((r.verdict == Verdict::Certified).then_some(r))
    };
    let mut lo: Option<(f64, TwoChannelResult)> = None;
    let mut hi = f64::INFINITY;
    let mut s = 0.01;
    match certified(s)? {
        Some(r) => {
            lo = Some((s, r));
            while s < 1e3 {
                s *= 2.0;
                match certified(s)? {
                    Some(r) => lo = Some((s, r)),
                    None => {
                        hi = s;
                        break;
                    }
                }
            }
        }
        None => {
            hi = s;
            for down in [1e-3, 1e-4, 1e-5, 1e-6, 0.0] {
                match certified(down)? {
                    Some(r) => {
                        lo = Some((down, r));
                        break;
                    }
                    None => hi = down,
                }
            }
        }
    }
    let Some((lo, witness)) = lo else {
        return Ok(ActuationSigmaMax {
            delta_max: delta2_max,
            sigma_max: None,
            sigma_upper: hi,
            solves: checks.len() as u32,
            solve_time_s: time,
            at_max: None,
            checks,
        });
    };
    let b = if hi.is_finite() {
        bisect(lo, hi, witness, tol, &mut certified)?
    } else {
        crate::bisect::Bracket { lo, hi, witness }
    };
    Ok(ActuationSigmaMax {
        delta_max: delta2_max,
        sigma_max: Some(b.lo),
        sigma_upper: b.hi,
        solves: checks.len() as u32,
        solve_time_s: time,
        at_max: Some(b.witness),
        checks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lmi::Params;
    use hamnet::ph::max_eigenvalue;
    use hamnet::Condition;

    fn paper_global() -> Problem {
        Problem::new(crate::table1::paper_interconnection(), Condition::Global).unwrap()
    }

    const SENSOR: ChannelParams = Params {
        sigma: 0.1,
        delta_max: 0.3,
    };
    /// A fast actuation channel inside the global region (σ2_max(δ2M = 0.01) ≈ 0.0229
    /// at this sensor channel, measured by the ignored test at the end).
    const FAST_ACTUATION: ChannelParams = Params {
        sigma: 0.01,
        delta_max: 0.01,
    };

    #[test]
    fn the_paper_pendulum_with_a_fast_actuation_channel_is_certified_and_re_verified() {
        let pb = paper_global();
        let r = check_two_channel(&pb, SENSOR, FAST_ACTUATION).unwrap();
        assert_eq!(r.verdict, Verdict::Certified, "{}", r.reason);
        assert_eq!(r.solver_status, "Solved");
        let d = r.decision.as_ref().unwrap();
        let tc = TwoChannelMatrices::new(&pb.ic);
        let v = verify_two_channel(&tc, &pb.vertices, SENSOR, FAST_ACTUATION, d);
        assert!(v.confirmed && v.margin > 0.0, "{v:?}");
        assert_eq!(v.xi_max_eigenvalues.len(), 2);
        assert_eq!(r.margin, Some(v.margin));
        eprintln!(
            "two-channel check (global; σ1 0.1, δ1M 0.3, σ2 0.01, δ2M 0.01): {} in {:.2} ms, {} iterations, margin {:.3e}",
            r.verdict.name(),
            r.solve_time_s * 1e3,
            r.iterations,
            v.margin
        );
    }

    #[test]
    fn an_actuation_channel_at_sigma2_0_01_and_delta2_0_05_is_certified_locally_but_not_globally() {
        // The global region at this sensor channel is small: σ2_max(δ2M = 0.05) ≈ 1.1e-4.
        let act = Params {
            sigma: 0.01,
            delta_max: 0.05,
        };
        let local = Problem::new(crate::table1::paper_interconnection(), Condition::Local).unwrap();
        let r = check_two_channel(&local, SENSOR, act).unwrap();
        assert_eq!(r.verdict, Verdict::Certified, "{}", r.reason);
        let r = check_two_channel(&paper_global(), SENSOR, act).unwrap();
        assert_ne!(r.verdict, Verdict::Certified, "{}", r.reason);
    }

    #[test]
    fn a_huge_actuation_delay_is_not_certified() {
        for cond in [Condition::Local, Condition::Global] {
            let pb = Problem::new(crate::table1::paper_interconnection(), cond).unwrap();
            let r = check_two_channel(
                &pb,
                SENSOR,
                Params {
                    sigma: 0.01,
                    delta_max: 5.0,
                },
            )
            .unwrap();
            assert_ne!(r.verdict, Verdict::Certified, "{cond:?}: {}", r.reason);
            if cond == Condition::Global {
                assert_eq!(r.verdict, Verdict::Infeasible, "{}", r.reason);
                assert!(r.decision.is_none() && r.margin.is_none());
            }
        }
    }

    #[test]
    fn a_tampered_decision_is_rejected_by_the_re_verification() {
        let pb = paper_global();
        let tc = TwoChannelMatrices::new(&pb.ic);
        let good = solve_two_channel(
            &tc,
            &pb.vertices,
            SENSOR,
            FAST_ACTUATION,
            (&pb.omega, &pb.actuation_omega),
        )
        .unwrap()
        .decision
        .unwrap();
        assert!(verify_two_channel(&tc, &pb.vertices, SENSOR, FAST_ACTUATION, &good).confirmed);
        let small_q2 = TwoChannelDecision {
            q2: &good.q2 * 1e-3,
            ..good.clone()
        };
        let flipped_p = TwoChannelDecision {
            p: -&good.p,
            ..good.clone()
        };
        let nan = TwoChannelDecision {
            omega2: &good.omega2 * f64::NAN,
            ..good.clone()
        };
        for (what, d) in [("Q2 × 1e-3", small_q2), ("−P", flipped_p), ("NaN Ω2", nan)] {
            let v = verify_two_channel(&tc, &pb.vertices, SENSOR, FAST_ACTUATION, &d);
            assert!(!v.confirmed, "{what}: {v:?}");
            // And through the verdict: Solved with this point attached is not certified.
            let out = TwoChannelSolve {
                status: SolverStatus::Solved,
                decision: Some(d),
                margin: 1.0,
                solve_time_s: 0.0,
                iterations: 0,
            };
            let r = judge(&pb, &tc, SENSOR, FAST_ACTUATION, out);
            assert_eq!(r.verdict, Verdict::Undecided, "{what}");
        }
    }

    #[test]
    fn the_reduced_and_full_forms_agree_on_negative_definiteness_at_the_solvers_point() {
        let pb = paper_global();
        let tc = TwoChannelMatrices::new(&pb.ic);
        let out = solve_two_channel(
            &tc,
            &pb.vertices,
            SENSOR,
            FAST_ACTUATION,
            (&pb.omega, &pb.actuation_omega),
        )
        .unwrap();
        assert_eq!(out.status, SolverStatus::Solved);
        let d = out.decision.unwrap();
        for h in &pb.vertices {
            let red = max_eigenvalue(&reduced_xi(&tc, h, SENSOR, FAST_ACTUATION, &d));
            let full = max_eigenvalue(&full_xi(&tc, h, SENSOR, FAST_ACTUATION, &d));
            // The solver imposed −Ξᵣ ⪰ tI.
            assert!(
                red <= -out.margin * (1.0 - 1e-6),
                "{red} vs t = {}",
                out.margin
            );
            assert!(red < 0.0 && full < 0.0, "reduced {red}, full {full}");
        }
    }

    #[test]
    fn a_vanishing_actuation_channel_keeps_todays_certificate() {
        // σ2, δ2M → 0: the two-channel LMI approaches today's one, so a point today's
        // LMI certifies stays certified. (Not σ2 = 0 or δ2M ≤ 2 ms: there the optimum
        // needs Ω2 → ∞ or Q2 ~ 1/δ2M and Clarabel tends to stop at AlmostSolved, an
        // honest "undecided", although the re-check of its point has a positive margin.
        // Where that edge lies depends on the machine's OpenBLAS kernels: σ2 = 1e-3,
        // δ2M = 5 ms was certified on the Intel machines of earlier sessions and
        // AlmostSolved on an AMD EPYC one, where σ2 = 3e-3 is certified with a margin of
        // 3.4e-3, as are all of σ2 ∈ {3e-3, 1e-2}, δ2M ∈ {3, 5, 10, 20} ms.)
        let pb = paper_global();
        let today = crate::check(&pb, SENSOR, crate::Form::Xi).unwrap();
        assert_eq!(today.verdict, Verdict::Certified);
        let r = check_two_channel(
            &pb,
            SENSOR,
            Params {
                sigma: 3e-3,
                delta_max: 5e-3,
            },
        )
        .unwrap();
        assert_eq!(r.verdict, Verdict::Certified, "{}", r.reason);
        // The actuation channel costs margin, it never adds any (see the next test).
        assert!(r.margin.unwrap() <= today.margin().unwrap() * (1.0 + 1e-6));
    }

    #[test]
    fn a_sensor_channel_todays_lmi_rejects_is_rejected_with_any_actuation_channel() {
        // Restricting the two-channel Ξ to w_d2 = ν2 = w, e2 = 0 gives today's Ξ plus
        // positive semidefinite terms (matrices.rs test), so two-channel feasibility
        // implies single-channel feasibility.
        let pb = paper_global();
        let sensor = Params {
            sigma: 0.1,
            delta_max: 0.9,
        };
        let today = crate::check(&pb, sensor, crate::Form::Xi).unwrap();
        assert_eq!(today.verdict, Verdict::Infeasible, "{}", today.reason);
        let r = check_two_channel(
            &pb,
            sensor,
            Params {
                sigma: 0.0,
                delta_max: 1e-3,
            },
        )
        .unwrap();
        assert_ne!(r.verdict, Verdict::Certified, "{}", r.reason);
    }

    #[test]
    fn the_solver_statuses_map_to_two_channel_verdicts_without_optimism() {
        let pb = paper_global();
        let tc = TwoChannelMatrices::new(&pb.ic);
        let good = solve_two_channel(
            &tc,
            &pb.vertices,
            SENSOR,
            FAST_ACTUATION,
            (&pb.omega, &pb.actuation_omega),
        )
        .unwrap();
        assert_eq!(
            judge(&pb, &tc, SENSOR, FAST_ACTUATION, good.clone()).verdict,
            Verdict::Certified
        );
        for status in [
            SolverStatus::AlmostSolved,
            SolverStatus::AlmostPrimalInfeasible,
            SolverStatus::MaxIterations,
            SolverStatus::NumericalError,
            SolverStatus::InsufficientProgress,
            SolverStatus::DualInfeasible,
            SolverStatus::MaxTime,
        ] {
            // Even with a perfectly good point attached, an unsure status is undecided.
            let out = TwoChannelSolve {
                status,
                ..good.clone()
            };
            let r = judge(&pb, &tc, SENSOR, FAST_ACTUATION, out);
            assert_eq!(r.verdict, Verdict::Undecided, "{status:?}");
        }
        let infeasible = TwoChannelSolve {
            status: SolverStatus::PrimalInfeasible,
            decision: None,
            margin: f64::NAN,
            ..good
        };
        let r = judge(&pb, &tc, SENSOR, FAST_ACTUATION, infeasible);
        assert_eq!(r.verdict, Verdict::Infeasible);
        assert!(
            r.reason.contains("infeasibility certificate"),
            "{}",
            r.reason
        );
    }

    #[test]
    fn bad_channel_parameters_are_bad_input_naming_the_channel() {
        let pb = paper_global();
        let bad = [
            (
                SENSOR,
                Params {
                    sigma: -1.0,
                    delta_max: 0.1,
                },
                "actuation sigma",
            ),
            (
                SENSOR,
                Params {
                    sigma: 0.1,
                    delta_max: 0.0,
                },
                "actuation delta_max",
            ),
            (
                Params {
                    sigma: f64::NAN,
                    delta_max: 0.3,
                },
                FAST_ACTUATION,
                "sensor sigma",
            ),
            (
                Params {
                    sigma: 0.1,
                    delta_max: f64::INFINITY,
                },
                FAST_ACTUATION,
                "sensor delta_max",
            ),
        ];
        for (s, a, name) in bad {
            let e = check_two_channel(&pb, s, a).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }

    /// Prints σ2_max at σ1 = 0.1, δ1M = 0.3 for a few δ2M (global and local vertices),
    /// with solve times. Run: `cargo test --release -p hamnet-certify two_channel --
    /// --ignored --nocapture`.
    #[test]
    #[ignore = "a measurement (a few dozen solves), not a check"]
    fn prints_the_largest_certified_actuation_threshold_for_a_few_actuation_delays() {
        for cond in [Condition::Global, Condition::Local] {
            let pb = Problem::new(crate::table1::paper_interconnection(), cond).unwrap();
            for delta2 in [0.005, 0.01, 0.02, 0.05, 0.1, 0.2] {
                let t0 = std::time::Instant::now();
                let s = max_actuation_sigma(&pb, SENSOR, delta2, 1e-6).unwrap();
                let wall = t0.elapsed().as_secs_f64();
                let margin = s.at_max.as_ref().and_then(|r| r.margin);
                let upper = s
                    .checks
                    .iter()
                    .find(|(x, _)| *x == s.sigma_upper)
                    .map(|(_, v)| v.name());
                let infeasible = s
                    .checks
                    .iter()
                    .filter(|(_, v)| *v == Verdict::Infeasible)
                    .map(|(x, _)| *x)
                    .fold(f64::INFINITY, f64::min);
                let undecided = s
                    .checks
                    .iter()
                    .filter(|(_, v)| *v == Verdict::Undecided)
                    .count();
                println!(
                    "{cond:?}: σ1 = 0.1, δ1M = 0.3, δ2M = {delta2}: σ2_max = {:?} (next {:.6}: {upper:?}; smallest σ2 proven infeasible {infeasible:.6}), re-verified margin at max {:?}, {} solves ({undecided} undecided), solver time {:.1} ms ({:.2} ms/solve), wall {:.1} ms",
                    s.sigma_max,
                    s.sigma_upper,
                    margin,
                    s.solves,
                    s.solve_time_s * 1e3,
                    s.solve_time_s * 1e3 / s.solves as f64,
                    wall * 1e3,
                );
            }
        }
    }
}
