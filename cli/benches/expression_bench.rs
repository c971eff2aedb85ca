//! The expression plant against the built-in pendulum: one `hamnet sim` run of the paper
//! scenario (T = 20 s) per integrator, the plant written as `kind = "ph"`
//! (scenarios/pendulum-ph.toml) versus `kind = "pendulum"`, best of N alternating runs, and their ratio.
//! The target (issue "Your own port-Hamiltonian system"): within 2× per run.
//! Run: `cargo bench -p hamnet-cli --bench expression_bench`.

use hamnet::sim::{simulate, Integrator, SimOptions};
use hamnet::Scenario;
use std::time::Instant;

const PENDULUM_PH: &str = include_str!("../../scenarios/pendulum-ph.toml");

/// Best time per run of each scenario, the runs of the two alternating: a shared machine
/// changes speed for seconds at a time, and alternating gives both sides the same ones.
fn best_of_alternating(a: &Scenario, b: &Scenario, opts: SimOptions, runs: usize) -> (f64, f64) {
    let time = |s: &Scenario| {
        let t0 = Instant::now();
        let r = simulate(s, opts).expect("the run");
        assert!(r.metrics.ise.is_finite());
        t0.elapsed().as_secs_f64()
    };
    let (mut best_a, mut best_b) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..runs {
        best_a = best_a.min(time(a));
        best_b = best_b.min(time(b));
    }
    (best_a, best_b)
}

fn main() {
    let built_in = Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &[]).expect("paper");
    let expr = Scenario::from_toml_str(PENDULUM_PH, &[]).expect("pendulum-ph");
    for integ in [Integrator::Exact, Integrator::Rk4, Integrator::Grid] {
        let opts = SimOptions::with(integ);
        let runs = if integ == Integrator::Grid { 20 } else { 50 };
        let (a, b) = best_of_alternating(&built_in, &expr, opts, runs);
        println!(
            "{:<5} built-in pendulum {:>8.3} ms   expression pendulum {:>8.3} ms   ratio {:.2}× (target ≤ 2×, best of {runs})",
            integ.name(),
            a * 1e3,
            b * 1e3,
            b / a
        );
    }
}
