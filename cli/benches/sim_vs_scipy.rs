//! `hamnet sim` (exact: piecewise DOP853, tolerance 1e-10) against scipy's
//! DOP853 (rtol = atol = 1e-10) on the same piecewise problem, side by side in one run:
//! the paper's pendulum scenario is simulated by hamnet, its applications (the instants
//! the held ŷ1 changes, and the values) are handed to `scripts/scipy_reference.py`, which
//! integrates the same pieces. Prints the time per run of each, the ratio (issue 10's
//! target: ≥ 500×) and the ISE of each (they must agree).
//!
//! Run: `cargo bench -p hamnet-cli --bench sim_vs_scipy` (needs python3 with scipy; says so
//! and stops otherwise). `HAMNET_BENCH_RUNS` sets hamnet's repetitions (default 2000);
//! `HAMNET_BENCH_ONLY=exact` leaves out the `dop853` runs (for callgrind).

use hamnet::sim::{simulate, Integrator, SimOptions};
use hamnet::Scenario;
use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Instant;

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let s = Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &[]).expect("paper scenario");
    let runs: usize = std::env::var("HAMNET_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    // hamnet: the whole run (trigger, delays, pieces, quadratures), many times.
    // In batches: the best batch is the figure (a shared 2-core machine slows down by
    // up to 1.5× for seconds at a time; the best batch is the code's speed, the mean
    // that of the machine's neighbours too). Both are printed.
    let opts = SimOptions::with(Integrator::Exact);
    let r = simulate(&s, opts).expect("simulates");
    let batches = 20;
    let per_batch = (runs / batches).max(1);
    let only_exact = std::env::var("HAMNET_BENCH_ONLY").is_ok_and(|v| v == "exact");
    // exact (Taylor steps on the pendulum) and dop853 (the same pieces in DOP853 steps),
    // batch after batch, so that both see the same machine.
    let (mut best, mut total) = ([f64::INFINITY; 2], [0.0; 2]);
    for _ in 0..batches {
        for (i, integ) in [Integrator::Exact, Integrator::Dop853]
            .into_iter()
            .enumerate()
        {
            if i == 1 && only_exact {
                continue;
            }
            let o = SimOptions::with(integ);
            let started = Instant::now();
            for _ in 0..per_batch {
                std::hint::black_box(simulate(&s, o).expect("simulates"));
            }
            let per_run = started.elapsed().as_secs_f64() / per_batch as f64;
            best[i] = best[i].min(per_run);
            total[i] += per_run;
        }
    }
    let (ours, ours_mean) = (best[0], total[0] / batches as f64);
    if !only_exact {
        let d = simulate(&s, SimOptions::with(Integrator::Dop853)).expect("simulates");
        println!(
            "hamnet dop853 {:.1} µs per run (best of {batches}; mean {:.1} µs), exact {:.2}× faster; ISE exact − dop853 = {:.1e}",
            best[1] * 1e6,
            total[1] / batches as f64 * 1e6,
            best[1] / ours,
            r.metrics.ise - d.metrics.ise
        );
    }
    // scipy: the same pieces (hamnet's applications, in order).
    let mut apps: Vec<(f64, f64)> = r
        .packets
        .iter()
        .filter_map(|p| p.t_applied.map(|t| (t, p.y[0])))
        .collect();
    apps.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (zeta, k, zeta_c) = match (&s.plant, &s.controller) {
        (
            hamnet::scenario::PlantConfig::Pendulum { zeta },
            hamnet::scenario::ControllerConfig::SpringDamper { k, zeta_c },
        ) => (*zeta, *k, *zeta_c),
        _ => unreachable!("the paper scenario is the pendulum with a spring-damper"),
    };
    let input = serde_json::json!({
        "zeta": zeta, "k": k, "zeta_c": zeta_c,
        "x0": s.experiment.x0, "t_end": s.experiment.duration,
        "applications": apps, "repeat": 10,
    });
    let child = Command::new("python3")
        .arg(root.join("scripts/scipy_reference.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let Ok(mut child) = child else {
        println!(
            "sim vs scipy: python3 not found: skipped (hamnet exact {:.1} µs per run)",
            ours * 1e6
        );
        return;
    };
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.to_string().as_bytes())
        .expect("write pieces");
    let out = child.wait_with_output().expect("python runs");
    if !out.status.success() {
        println!(
            "sim vs scipy: scipy_reference.py failed (is scipy installed?): {} — skipped (hamnet exact {:.1} µs per run)",
            String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or(""),
            ours * 1e6
        );
        return;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json from python");
    let theirs = v["best_seconds_per_run"]
        .as_f64()
        .expect("best_seconds_per_run");
    let theirs_mean = v["seconds_per_run"].as_f64().expect("seconds_per_run");
    println!(
        "sim vs scipy, paper pendulum (20 s, {} applications): hamnet exact {:.1} µs per run (best of {batches} batches of {per_batch}; mean {:.1} µs), scipy DOP853 rtol 1e-10 {:.1} ms per run (best of 10; mean {:.1} ms) → {:.0}× (target ≥ 500×; means {:.0}×); ISE hamnet {:.9} scipy {:.9} (relative difference {:.1e})",
        apps.len(),
        ours * 1e6,
        ours_mean * 1e6,
        theirs * 1e3,
        theirs_mean * 1e3,
        theirs / ours,
        theirs_mean / ours_mean,
        r.metrics.ise,
        v["ise"].as_f64().unwrap_or(f64::NAN),
        (r.metrics.ise - v["ise"].as_f64().unwrap_or(f64::NAN)).abs() / r.metrics.ise
    );
}
