//! Prints how long the reference simulator takes for the paper's Table II plus Table III
//! over 100 seeds with the exact integrator (one thread). Run: `cargo bench -p hamnet-cli`.

use hamnet::sim::{Integrator, SimOptions};
use hamnet::tables::{table2, table3};
use std::time::Instant;

fn main() {
    for integ in [Integrator::Exact, Integrator::Rk4, Integrator::Grid] {
        let opts = SimOptions::with(integ);
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t0 = Instant::now();
            let t2 = table2(hamnet::PAPER_SCENARIO, opts).expect("table 2");
            let t3 = table3(hamnet::PAPER_SCENARIO, opts, 100).expect("table 3");
            best = best.min(t0.elapsed().as_secs_f64());
            assert_eq!((t2.len(), t3.len()), (8, 4));
        }
        println!(
            "Table II + Table III (100 seeds), {} integrator: {:.3} s (best of 5, 408 runs of 20 s)",
            integ.name(),
            best
        );
    }
}
