//! Eight pendulum loops on the FIFO link of scenarios/shared-link.toml for 100 s
//! (dt = 1 ms, 20 kbit/s): simulated in process, and as a lock-step `hamnet launch` (one
//! network process, 8 plants, 8 controllers) timed as a whole command, best of N.
//! Issue "Many loops, one network" targets ≥ 100× real time for the launch.
//! Then realtime: 4 loops for 20 s at dt = 1 ms (9 processes), next to the machine floor
//! measured in the same run (8 bare 1 ms periodic processes — as many as the run's
//! periodic plants and controllers — that only sleep and spin to their deadlines): deadline
//! misses per role and the delivery error p99 (target ≤ 200 µs).
//! `HAMNET_BENCH_SECONDS=5` shortens the realtime part.
//! Run: `cargo build --release --workspace && cargo bench -p hamnet-cli --bench shared_medium_bench`.

use hamnet::scenario::MultiScenario;
use hamnet::sim::simulate_multi;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Instant;
use transport::clock::{monotonic_ns, tune_for_deadlines, RealClock};
use transport::cpu_latency::CpuLatencyRequest;
use transport::stats::{CycleStats, Percentiles};

const CHILD: &str = "HAMNET_SHARED_BENCH_BARE";

fn seconds() -> f64 {
    std::env::var("HAMNET_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0)
}

/// A bare periodic process: keeps a 1 ms period with the emulator's clock and nothing else.
fn bare_periodic() {
    tune_for_deadlines();
    let _latency = CpuLatencyRequest::hold(0);
    let period = 1_000_000u64;
    let clock = RealClock::new(monotonic_ns() + 50_000_000, 1.0, period);
    let mut stats = CycleStats::default();
    let mut late = Vec::new();
    for k in 0..(seconds() * 1e3) as u64 {
        let deadline = clock.deadline_ns(k as f64 * 1e-3);
        let woke = clock.sleep_until(deadline);
        late.push(stats.record(k, woke as i64 - deadline as i64, period));
    }
    stats.jitter = Percentiles::of_ns(&late);
    println!("{}", serde_json::to_string(&stats).unwrap());
}

/// The floor: 8 bare periodic processes at once; (misses, cycles).
fn floor() -> (u64, u64) {
    let me = std::env::current_exe().expect("bench exe");
    let children: Vec<_> = (0..8)
        .map(|_| {
            Command::new(&me)
                .env(CHILD, "1")
                .stdout(Stdio::piped())
                .spawn()
                .expect("bench child")
        })
        .collect();
    let (mut misses, mut cycles) = (0, 0);
    for c in children {
        let out = c.wait_with_output().expect("bare child");
        let st: CycleStats = serde_json::from_slice(&out.stdout).expect("cycle stats");
        misses += st.deadline_misses;
        cycles += st.cycles;
    }
    (misses, cycles)
}

/// target/release/deps/shared_medium_bench-… → target/release/hamnet
fn hamnet_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("bench exe");
    exe.parent()
        .and_then(|d| d.parent())
        .expect("target dir")
        .join("hamnet")
}

const SHARED_LINK: &str = include_str!("../../scenarios/shared-link.toml");

fn main() {
    if std::env::var_os(CHILD).is_some() {
        bare_periodic();
        return;
    }
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let head = SHARED_LINK.split("[[loops]]").next().expect("a head");
    let loops: String = (0..8)
        .map(|i| {
            format!(
                "[[loops]]\nname = \"l{i}\"\nx0 = [{}, 0.5, 0.0]\n",
                0.4 + 0.15 * i as f64
            )
        })
        .collect();
    let text = format!("{head}{loops}");
    // 8 × 25.6 ms per 0.2 s would saturate the link: 20 kbit/s keeps it bounded.
    let set = [
        "experiment.duration=100.0".to_string(),
        "medium.data_rate=20000.0".to_string(),
    ];
    let ms = MultiScenario::from_toml_str(&text, &set).expect("the bench scenario");
    let runs = 5;
    let mut best = f64::INFINITY;
    let mut sent = 0;
    for _ in 0..runs {
        let t0 = Instant::now();
        let r = simulate_multi(&ms).expect("the run");
        best = best.min(t0.elapsed().as_secs_f64());
        sent = r.loops.iter().map(|l| l.metrics.transmissions).sum::<u64>();
    }
    println!(
        "8 loops × 100 s on fifo, in process: {:.1} ms per run, {:.0}× real time ({sent} frames; best of {runs})",
        best * 1e3,
        100.0 / best
    );

    let bin = hamnet_bin();
    if !bin.is_file() {
        println!(
            "lock-step launch: skipped (no {}; build the workspace first)",
            bin.display()
        );
        return;
    }
    let dir = std::env::temp_dir().join(format!("hamnet-shared-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let file = dir.join("eight.toml");
    std::fs::write(&file, &text).expect("scenario");
    let mut best = f64::INFINITY;
    for i in 0..runs {
        let out = dir.join(format!("run{i}"));
        let t0 = Instant::now();
        let o = std::process::Command::new(&bin)
            .arg("launch")
            .arg("--scenario")
            .arg(&file)
            .args(["--set", &set[0], "--set", &set[1], "--quiet"])
            .arg("--out")
            .arg(&out)
            .output()
            .expect("hamnet launch");
        let wall = t0.elapsed().as_secs_f64();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        best = best.min(wall);
    }
    println!(
        "8 loops × 100 s on fifo, lock-step launch (17 processes), whole command: {:.0} ms, {:.0}× real time (target ≥ 100×; best of {runs})",
        best * 1e3,
        100.0 / best
    );

    // Realtime: the floor, then 4 loops of shared-link.toml.
    let secs = seconds();
    let (f_misses, f_cycles) = floor();
    println!(
        "machine floor: 8 bare 1 ms periodic processes, {secs} s: deadline misses {f_misses} of {f_cycles} cycles ({:.3} %)",
        100.0 * f_misses as f64 / f_cycles.max(1) as f64
    );
    let out = dir.join("realtime");
    let file = dir.join("four.toml");
    std::fs::write(&file, SHARED_LINK).expect("scenario");
    let o = std::process::Command::new(&bin)
        .arg("launch")
        .arg("--scenario")
        .arg(&file)
        .args(["--mode", "realtime", "--json", "--quiet"])
        .args(["--set", &format!("experiment.duration={secs}")])
        .arg("--out")
        .arg(&out)
        .output()
        .expect("hamnet launch");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    let Some(loops) = v["loops"].as_array() else {
        println!(
            "realtime launch failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        return;
    };
    let cycles = (secs * 1e3) as u64 + 1;
    for l in loops {
        let m = &l["deadline_misses"];
        println!(
            "realtime 4 loops × {secs} s, loop {}: deadline misses plant {} controller {} of {cycles} cycles each; delivery error p99 {:.0} µs (target ≤ 200 µs); within 5 % of the reference: {}",
            l["name"].as_str().unwrap_or("?"),
            m[0],
            m[1],
            l["delivery_error_p99_us"].as_f64().unwrap_or(f64::NAN),
            l["identical"]
        );
    }
    let misses: u64 = loops
        .iter()
        .map(|l| {
            l["deadline_misses"][0].as_u64().unwrap_or(0)
                + l["deadline_misses"][1].as_u64().unwrap_or(0)
        })
        .sum();
    let rate = misses as f64 / (8 * cycles) as f64;
    let floor_rate = f_misses as f64 / f_cycles.max(1) as f64;
    println!(
        "realtime miss rate {:.3} % vs floor {:.3} % ({:.2}× the floor)",
        100.0 * rate,
        100.0 * floor_rate,
        rate / floor_rate.max(1e-12)
    );
}
