//! Falsification next to certification: a seeded, budgeted search for a trajectory of the
//! scenario's loop that does **not** converge.
//!
//! What is searched (each candidate is one simulation of the scenario with a changed
//! initial state and a replayed delay sequence, so every counterexample is reproducible as
//! a scenario file):
//! - **Initial states** over energy levels: the plant state scaled along a random
//!   direction until H1 reaches a level drawn in (0, `max_energy`], the controller at rest.
//! - **Delay sequences** within [τm, τM] (the bound the certificate is about), not only
//!   random draws: constant τm, constant τM, alternating τm/τM, bang-bang sequences that
//!   switch with a random period, and uniform draws.
//! - **Trigger phases**: the first packet undelayed or not (whether the controller starts
//!   with y1(0) or waits a delay for it).
//!
//! A run does not converge when ‖∇H(ξ(T))‖ is above `tolerance` at the horizon (the set
//! {∇H = 0} is what every certificate's V̇ < 0 drives the state to) or it diverges. The
//! worst candidate (largest final ‖∇H‖) is reported either way.

use crate::ph::PortHamiltonian;
use crate::scenario::{DelayConfig, DelayKind, Scenario, ScenarioError};
use crate::sim::{simulate, Integrator, SimError, SimOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How hard to look.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Candidate runs.
    pub runs: usize,
    /// Seed of the search (candidates are a pure function of it).
    pub seed: u64,
    /// Horizon T of each run (s).
    pub horizon: f64,
    /// Largest initial plant energy H1(x1(0)) tried.
    pub max_energy: f64,
    /// ‖∇H(ξ(T))‖ above this is "does not converge".
    pub tolerance: f64,
}

impl Default for Budget {
    fn default() -> Self {
        Self {
            runs: 200,
            seed: 1,
            horizon: 60.0,
            max_energy: 1.9,
            tolerance: 1e-3,
        }
    }
}

/// Which family of delay sequence a candidate uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DelayPattern {
    /// Every packet τm.
    Shortest,
    /// Every packet τM.
    Longest,
    /// τm, τM, τm, …
    Alternating,
    /// τm or τM, switching every k packets (k random).
    BangBang,
    /// Uniform on [τm, τM].
    Uniform,
}

/// One candidate and what became of it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Candidate {
    /// Index of the candidate in the search.
    pub index: usize,
    /// The initial state tried.
    pub x0: Vec<f64>,
    /// Its plant energy H1(x1(0)).
    pub initial_energy: f64,
    /// The delay family.
    pub pattern: DelayPattern,
    /// Whether the first packet was undelayed.
    pub first_packet_undelayed: bool,
    /// ‖∇H(ξ(T))‖ (∞ when the run diverged).
    pub final_gradient: f64,
    /// H1(T) (∞ when the run diverged).
    pub final_h1: f64,
    /// The run did not converge.
    pub counterexample: bool,
}

/// The search's result.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Falsification {
    /// Candidates run.
    pub runs: usize,
    /// How many did not converge.
    pub counterexamples: usize,
    /// The worst candidate (largest final ‖∇H‖).
    pub worst: Candidate,
    /// The scenario that reproduces the worst candidate (canonical TOML).
    pub worst_scenario: String,
}

/// Why a search cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FalsifyError {
    /// The scenario or a candidate built from it does not validate.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A budget value is out of range.
    #[error("{0}")]
    Budget(String),
    /// The simulator failed on a candidate for another reason than divergence.
    #[error("candidate {index}: {error}")]
    Simulation {
        /// The candidate.
        index: usize,
        /// What the simulator said.
        error: String,
    },
}

/// A delay sequence of `n` packets of `pattern` in [lo, hi].
fn delays(pattern: DelayPattern, n: usize, lo: f64, hi: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    match pattern {
        DelayPattern::Shortest => vec![lo; n],
        DelayPattern::Longest => vec![hi; n],
        DelayPattern::Alternating => (0..n).map(|i| if i % 2 == 0 { lo } else { hi }).collect(),
        DelayPattern::BangBang => {
            let k = rng.random_range(1..=8usize);
            let start_high = rng.random::<bool>();
            (0..n)
                .map(|i| {
                    if ((i / k) % 2 == 0) == start_high {
                        hi
                    } else {
                        lo
                    }
                })
                .collect()
        }
        DelayPattern::Uniform => (0..n)
            .map(|_| lo + (hi - lo) * rng.random::<f64>())
            .collect(),
    }
}

/// A plant state with H1 = `energy` along a random direction (bisection on the scale).
fn state_at_energy(
    plant: &dyn PortHamiltonian,
    energy: f64,
    rng: &mut ChaCha8Rng,
) -> Option<Vec<f64>> {
    let n = plant.state_dim();
    let dir: Vec<f64> = (0..n).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect();
    let norm = dir.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    let at = |s: f64| -> Vec<f64> { dir.iter().map(|v| v / norm * s).collect() };
    let (mut lo, mut hi) = (0.0, 1.0);
    // Grow until H1 passes the level (or give up: H1 bounded along this direction).
    while plant.hamiltonian(&at(hi)) < energy {
        hi *= 2.0;
        if hi > 1e6 {
            return None;
        }
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if plant.hamiltonian(&at(mid)) < energy {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(at(hi))
}

/// Searches for a non-converging trajectory of `s`'s loop within `budget`.
pub fn falsify(s: &Scenario, budget: Budget) -> Result<Falsification, FalsifyError> {
    if budget.runs == 0 {
        return Err(FalsifyError::Budget("--runs must be ≥ 1".into()));
    }
    if !(budget.horizon.is_finite() && budget.horizon > 0.0) {
        return Err(FalsifyError::Budget(format!(
            "--horizon must be > 0, got {}",
            budget.horizon
        )));
    }
    if !(budget.max_energy.is_finite() && budget.max_energy > 0.0) {
        return Err(FalsifyError::Budget(format!(
            "--max-energy must be > 0, got {}",
            budget.max_energy
        )));
    }
    if !(budget.tolerance.is_finite() && budget.tolerance > 0.0) {
        return Err(FalsifyError::Budget(format!(
            "--tolerance must be > 0, got {}",
            budget.tolerance
        )));
    }
    s.validate()?;
    let plant = s.build_plant()?;
    let controller = s.build_controller()?;
    let (n1, n2) = (plant.state_dim(), controller.state_dim());
    let (lo, hi) = s.delay_bounds();
    let packets = (budget.horizon / s.trigger.h).ceil() as usize + 2;
    let patterns = [
        DelayPattern::Longest,
        DelayPattern::Alternating,
        DelayPattern::BangBang,
        DelayPattern::Uniform,
        DelayPattern::Shortest,
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(budget.seed);
    let mut worst: Option<(Candidate, Scenario)> = None;
    let mut counterexamples = 0;
    for index in 0..budget.runs {
        // The scenario's own x0 first, then energy levels.
        let (x1, energy) = if index == 0 {
            let x1 = s.experiment.x0[..n1].to_vec();
            let e = plant.hamiltonian(&x1);
            (x1, e)
        } else {
            let e = budget.max_energy * rng.random_range(0.05..=1.0f64);
            match state_at_energy(&plant, e, &mut rng) {
                Some(x) => (x, e),
                None => continue,
            }
        };
        let pattern = patterns[index % patterns.len()];
        let undelayed = index % (2 * patterns.len()) < patterns.len();
        let values = delays(pattern, packets, lo, hi, &mut rng);
        let mut c = s.clone();
        c.experiment.x0 = x1
            .iter()
            .copied()
            .chain(std::iter::repeat_n(0.0, n2))
            .collect();
        c.experiment.duration = budget.horizon;
        c.network.first_packet_undelayed = undelayed;
        c.network.delay = DelayConfig {
            kind: DelayKind::Trace,
            min: lo,
            max: hi,
            file: None,
            values: Some(values),
        };
        c.validate()?;
        // ‖∇H‖ and H1 at the end of `c` run to `horizon`.
        let end = |horizon: f64| -> Result<(f64, f64), FalsifyError> {
            let mut run = c.clone();
            run.experiment.duration = horizon;
            match simulate(&run, SimOptions::with(Integrator::Exact)) {
                Ok(r) => {
                    let xf = &r.metrics.final_state;
                    let mut g = vec![0.0; n1 + n2];
                    plant.gradient(&xf[..n1], &mut g[..n1]);
                    controller.gradient(&xf[n1..], &mut g[n1..]);
                    Ok((
                        g.iter().map(|v| v * v).sum::<f64>().sqrt(),
                        r.metrics.final_h1,
                    ))
                }
                Err(SimError::NonFinite { .. }) => Ok((f64::INFINITY, f64::INFINITY)),
                Err(e) => Err(FalsifyError::Simulation {
                    index,
                    error: e.to_string(),
                }),
            }
        };
        let (final_gradient, final_h1) = end(budget.horizon)?;
        let counterexample = if !final_gradient.is_finite() {
            true
        } else if final_gradient <= budget.tolerance {
            false
        } else {
            // Still above the tolerance: a counterexample unless it is decaying.
            let (half, _) = end(0.5 * budget.horizon)?;
            final_gradient > 0.5 * half
        };
        counterexamples += usize::from(counterexample);
        let cand = Candidate {
            index,
            x0: c.experiment.x0.clone(),
            initial_energy: energy,
            pattern,
            first_packet_undelayed: undelayed,
            final_gradient,
            final_h1,
            counterexample,
        };
        let is_worse = worst
            .as_ref()
            .is_none_or(|(w, _)| cand.final_gradient > w.final_gradient);
        if is_worse {
            worst = Some((cand, c));
        }
    }
    let (worst, scenario) = worst.ok_or_else(|| {
        FalsifyError::Budget("no candidate could be built (the plant energy is bounded)".into())
    })?;
    Ok(Falsification {
        runs: budget.runs,
        counterexamples,
        worst,
        worst_scenario: scenario.to_canonical_toml(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(overrides: &[&str]) -> Scenario {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml_str(crate::PAPER_SCENARIO, &o).unwrap()
    }

    fn small() -> Budget {
        Budget {
            runs: 20,
            horizon: 40.0,
            ..Budget::default()
        }
    }

    #[test]
    fn a_certified_configuration_yields_no_counterexample() {
        let f = falsify(&paper(&[]), small()).unwrap();
        assert_eq!(f.counterexamples, 0, "worst: {:?}", f.worst);
        assert!(f.worst.final_gradient <= 1e-3);
    }

    #[test]
    fn a_configuration_far_beyond_the_stable_region_is_falsified_reproducibly() {
        // Periodic sampling (σ = 0) of a stiff controller (K = 10) under a 1.5 s delay.
        let s = paper(&[
            "trigger.sigma=0.0",
            "network.delay.max=1.5",
            "controller.k=10.0",
        ]);
        let f = falsify(&s, small()).unwrap();
        assert!(f.counterexamples > 0, "worst: {:?}", f.worst);
        assert!(f.worst.counterexample);
        // The worst scenario reproduces the worst candidate.
        let again = Scenario::from_toml_str(&f.worst_scenario, &[]).unwrap();
        let r = simulate(&again, SimOptions::with(Integrator::Exact));
        match r {
            Ok(r) => assert!(
                (r.metrics.final_h1 - f.worst.final_h1).abs() <= 1e-9 * f.worst.final_h1.max(1.0)
            ),
            Err(SimError::NonFinite { .. }) => assert!(f.worst.final_h1.is_infinite()),
            Err(e) => panic!("{e}"),
        }
        // Same seed, same search.
        let g = falsify(&s, small()).unwrap();
        assert_eq!(g.counterexamples, f.counterexamples);
    }

    #[test]
    fn delay_patterns_stay_within_the_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for p in [
            DelayPattern::Shortest,
            DelayPattern::Longest,
            DelayPattern::Alternating,
            DelayPattern::BangBang,
            DelayPattern::Uniform,
        ] {
            let d = delays(p, 100, 0.02, 0.3, &mut rng);
            assert!(d.iter().all(|&t| (0.02..=0.3).contains(&t)), "{p:?}");
        }
    }
}
