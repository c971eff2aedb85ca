//! `hamnet sim` (exact: Taylor steps from breakpoint to breakpoint, tolerance 1e-10)
//! against scipy's DOP853 (rtol = atol = 1e-10) on the same piecewise problem, side by
//! side in one run: the paper's pendulum scenario is simulated by hamnet, its
//! applications (the instants the held ŷ1 changes, and the values) are handed to
//! `scripts/scipy_reference.py`, which integrates the same pieces. Prints the time per run
//! of each, the ratio (issue 10's target: ≥ 500×) and the ISE of each (they must agree).
//!
//! In rounds: each round times hamnet's batches, then scipy's runs, and each side's figure
//! is its best over every round. Why: a shared 2-core machine slows down by up to 2× for
//! seconds at a time; timed one after the other once, the two sides can see different
//! machines and the ratio swings by ±40 %; interleaved, both catch the same quiet moments.
//!
//! Run: `cargo bench -p hamnet-cli --bench sim_vs_scipy` (needs python3 with scipy; says so
//! and stops otherwise). `HAMNET_BENCH_RUNS` sets hamnet's repetitions (default 2000),
//! `HAMNET_BENCH_ROUNDS` the rounds (default 5); `HAMNET_BENCH_ONLY=exact` leaves out the
//! `dop853` runs and scipy (for callgrind and for comparing builds).

use hamnet::sim::{simulate, Integrator, SimOptions};
use hamnet::Scenario;
use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Instant;

/// Batches of hamnet's runs per round (of each integrator).
const BATCHES_PER_ROUND: usize = 4;

/// scipy's runs per round.
const SCIPY_RUNS_PER_ROUND: usize = 2;

/// Best and sum of a series of timings.
#[derive(Debug, Clone, Copy)]
struct Timing {
    best: f64,
    total: f64,
    count: usize,
}

impl Timing {
    fn new() -> Self {
        Self {
            best: f64::INFINITY,
            total: 0.0,
            count: 0,
        }
    }
    fn add(&mut self, seconds: f64) {
        self.best = self.best.min(seconds);
        self.total += seconds;
        self.count += 1;
    }
    fn mean(&self) -> f64 {
        self.total / self.count.max(1) as f64
    }
}

/// One scipy process over the pieces: (best, mean seconds per run, ISE), or why not.
fn scipy(root: &std::path::Path, input: &serde_json::Value) -> Result<(f64, f64, f64), String> {
    let mut child = Command::new("python3")
        .arg(root.join("scripts/scipy_reference.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|_| "python3 not found".to_string())?;
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.to_string().as_bytes())
        .expect("write pieces");
    let out = child.wait_with_output().expect("python runs");
    if !out.status.success() {
        return Err(format!(
            "scipy_reference.py failed (is scipy installed?): {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json from python");
    let number = |key: &str| v[key].as_f64().ok_or(format!("no {key} in scipy's answer"));
    Ok((
        number("best_seconds_per_run")?,
        number("seconds_per_run")?,
        number("ise")?,
    ))
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let s = Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &[]).expect("paper scenario");
    let env_number = |key: &str, default: usize| -> usize {
        std::env::var(key)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let runs = env_number("HAMNET_BENCH_RUNS", 2000);
    let rounds = env_number("HAMNET_BENCH_ROUNDS", 5).max(1);
    let only_exact = std::env::var("HAMNET_BENCH_ONLY").is_ok_and(|v| v == "exact");
    let batches = rounds * BATCHES_PER_ROUND;
    let per_batch = (runs / batches).max(1);
    let r = simulate(&s, SimOptions::with(Integrator::Exact)).expect("simulates");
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
        "applications": apps, "repeat": SCIPY_RUNS_PER_ROUND,
    });
    // exact (Taylor steps on the pendulum) and dop853 (the same pieces in DOP853 steps),
    // batch after batch, then scipy: so that all three see the same machine.
    let mut ours = [Timing::new(), Timing::new()];
    let mut theirs = Timing::new();
    let mut theirs_ise = f64::NAN;
    let mut per_round = Vec::new();
    let mut scipy_skipped = only_exact.then(|| "HAMNET_BENCH_ONLY=exact".to_string());
    for _ in 0..rounds {
        let mut round_best = f64::INFINITY;
        for _ in 0..BATCHES_PER_ROUND {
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
                ours[i].add(per_run);
                if i == 0 {
                    round_best = round_best.min(per_run);
                }
            }
        }
        if scipy_skipped.is_none() {
            match scipy(&root, &input) {
                Ok((best, mean, ise)) => {
                    // The mean of the round's runs, weighted as the runs.
                    theirs.best = theirs.best.min(best);
                    theirs.total += mean * SCIPY_RUNS_PER_ROUND as f64;
                    theirs.count += SCIPY_RUNS_PER_ROUND;
                    theirs_ise = ise;
                    per_round.push(best / round_best);
                }
                Err(why) => scipy_skipped = Some(why),
            }
        }
    }
    let exact = ours[0];
    if !only_exact {
        let d = simulate(&s, SimOptions::with(Integrator::Dop853)).expect("simulates");
        println!(
            "hamnet dop853 {:.1} µs per run (best of {batches}; mean {:.1} µs), exact {:.2}× faster; ISE exact − dop853 = {:.1e}",
            ours[1].best * 1e6,
            ours[1].mean() * 1e6,
            ours[1].best / exact.best,
            r.metrics.ise - d.metrics.ise
        );
    }
    if let Some(why) = scipy_skipped {
        println!(
            "sim vs scipy: {why}: skipped (hamnet exact {:.1} µs per run, best of {batches} batches of {per_batch}; mean {:.1} µs)",
            exact.best * 1e6,
            exact.mean() * 1e6
        );
        return;
    }
    let (lo, hi) = per_round
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    println!(
        "sim vs scipy, paper pendulum (20 s, {} applications): hamnet exact {:.1} µs per run (best of {batches} batches of {per_batch} in {rounds} rounds; mean {:.1} µs), scipy DOP853 rtol 1e-10 {:.1} ms per run (best of {}; mean {:.1} ms) → {:.0}× (target ≥ 500×; means {:.0}×; round by round {:.0}–{:.0}×); ISE hamnet {:.9} scipy {:.9} (relative difference {:.1e})",
        apps.len(),
        exact.best * 1e6,
        exact.mean() * 1e6,
        theirs.best * 1e3,
        theirs.count,
        theirs.mean() * 1e3,
        theirs.best / exact.best,
        theirs.mean() / exact.mean(),
        lo,
        hi,
        r.metrics.ise,
        theirs_ise,
        (r.metrics.ise - theirs_ise).abs() / r.metrics.ise
    );
}
