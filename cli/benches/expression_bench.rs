//! The expression plant against the built-in pendulum: one `hamnet sim` run of the paper
//! scenario (T = 20 s) per integrator, the plant written as `kind = "ph"`
//! (scenarios/pendulum-ph.toml) versus `kind = "pendulum"`, best of N, and their ratio.
//! The target (issue "Your own port-Hamiltonian system"): within 2× per run.
//! Run: `cargo bench -p hamnet-cli --bench expression_bench`.

use hamnet::sim::{simulate, Integrator, SimOptions};
use hamnet::Scenario;
use std::time::Instant;

const PENDULUM_PH: &str = include_str!("../../scenarios/pendulum-ph.toml");

fn best_of(s: &Scenario, opts: SimOptions, runs: usize) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let t0 = Instant::now();
        let r = simulate(s, opts).expect("the run");
        best = best.min(t0.elapsed().as_secs_f64());
        assert!(r.metrics.ise.is_finite());
    }
    best
}

fn main() {
    let built_in = Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &[]).expect("paper");
    let expr = Scenario::from_toml_str(PENDULUM_PH, &[]).expect("pendulum-ph");
    for integ in [Integrator::Exact, Integrator::Rk4, Integrator::Grid] {
        let opts = SimOptions::with(integ);
        let runs = if integ == Integrator::Grid { 20 } else { 50 };
        let a = best_of(&built_in, opts, runs);
        let b = best_of(&expr, opts, runs);
        println!(
            "{:<5} built-in pendulum {:>8.3} ms   expression pendulum {:>8.3} ms   ratio {:.2}× (target ≤ 2×, best of {runs})",
            integ.name(),
            a * 1e3,
            b * 1e3,
            b / a
        );
    }
}
