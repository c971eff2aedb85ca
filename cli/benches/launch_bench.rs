//! Benchmarks of the distributed emulator that print numbers (no timing assertions):
//!
//! 1. lock-step speed: a whole `hamnet launch` (certify, start-up, run, collection) of the
//!    paper pendulum for 100 simulated seconds at dt = 1 ms, with and without the CPU
//!    wake-up latency request, and for 3600 s: simulated seconds per wall second (target
//!    ≥ 1000×), the processes' part, the launcher's peak RSS (≤ 64 MB) and the recording's
//!    size per simulated hour (≤ 20 MB);
//! 2. one-way IPC latency sample → network → controller without injected delay, over
//!    iceoryx2 (the emulator's own session, payloads and wake-up events) and, as the
//!    baseline in the same run, over UDP loopback with the same payload bytes (p50/p99;
//!    target p99 ≤ 50 µs): receivers blocking on wake-ups or spin-polling, with and
//!    without the CPU wake-up latency request, every 500 µs, and sparse (every 20 ms);
//! 3. realtime timing at speed 1 (dt = 1 ms, 20 s): first the machine's floor (two bare
//!    periodic processes with the emulator's clock and nothing else), then launches with
//!    the defaults, with `--allow-cpu-idle` and with `--rt-priority 10`: delivery error
//!    p50/p99/max (target p99 < 200 µs) and deadline misses (target < 0.1 % of cycles).
//!
//! 4. (only with `HAMNET_BENCH_ONLY=soak`) a realtime soak: a launch of
//!    `HAMNET_SOAK_SECONDS` (default 600) at speed 1, dt = 1 ms, the resident memory of the
//!    launcher and of each process sampled every minute, nothing lost (every sample offered,
//!    every row recorded, the comparison within tolerance), and the deadline misses next to
//!    the machine floor measured in the same bench run, before and after the soak
//!    (target: ≤ 1.2× the floor's rate).
//!
//! Run: `cargo bench -p hamnet-cli --bench launch_bench` (after `cargo build --release`).
//! `HAMNET_BENCH_QUICK=1` shortens parts 2 and 3;
//! `HAMNET_BENCH_ONLY=lockstep|ipc|realtime|soak` runs one part.

use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use transport::clock::{monotonic_ns, tune_for_deadlines, RealClock};
use transport::cpu_latency::CpuLatencyRequest;
use transport::payloads::{net_kind, NetMsg, SampleMsg, MAX_PORT};
use transport::stats::{CycleStats, Percentiles};
use transport::{Mode, Role, RunSpec, Session};

const ROLE_VAR: &str = "HAMNET_BENCH_ROLE";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn hamnet_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("bench exe");
    // target/release/deps/launch_bench-… → target/release/hamnet
    exe.parent()
        .and_then(|d| d.parent())
        .expect("target dir")
        .join("hamnet")
}

fn quick() -> bool {
    std::env::var_os("HAMNET_BENCH_QUICK").is_some()
}

fn main() {
    if let Ok(role) = std::env::var(ROLE_VAR) {
        child(&role);
        return;
    }
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    // HAMNET_BENCH_ONLY=lockstep|ipc|realtime runs one part.
    let only = std::env::var("HAMNET_BENCH_ONLY").ok();
    let part = |name: &str| only.as_deref().is_none_or(|o| o == name);
    if part("lockstep") {
        lockstep_speed();
    }
    if part("ipc") {
        ipc_latency();
    }
    if part("realtime") {
        realtime_timing();
    }
    // The soak takes minutes: only when asked for by name.
    if only.as_deref() == Some("soak") {
        soak();
    }
    let _ = std::fs::remove_dir_all(run_dir());
}

/// Where the bench's launches put their run (one directory, reused, removed at the end).
fn run_dir() -> PathBuf {
    std::env::temp_dir().join(format!("hamnet-bench-{}", std::process::id()))
}

fn launch(extra: &[&str]) -> (serde_json::Value, f64) {
    let started = Instant::now();
    let out = Command::new(hamnet_bin())
        .current_dir(root())
        .args([
            "launch",
            "--scenario",
            "scenarios/paper.toml",
            "--json",
            "--out",
        ])
        .arg(run_dir())
        .args(extra)
        .output()
        .expect("hamnet launch runs (cargo build --release first)");
    let wall = started.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "launch failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (serde_json::from_slice(&out.stdout).expect("json"), wall)
}

fn lockstep_speed() {
    // 100 s three times (with and without the wake-up latency request), 3600 s once:
    // issue 10's targets are ≥ 1000× for the whole command, launcher ≤ 64 MB resident,
    // ≤ 20 MB of run directory per simulated hour.
    // The fixed cost of a launch (processes, iceoryx2 nodes and services, barrier,
    // teardown, certify): a 1000× launch of 100 s has 0.1 s in all.
    let floor = (0..3)
        .map(|_| {
            let (v, wall) = launch(&["--mode", "lockstep", "--set", "experiment.duration=0.2"]);
            assert_eq!(v["comparison"]["bit_identical"], true);
            wall
        })
        .fold(f64::INFINITY, f64::min);
    println!(
        "lock-step launch of 0.2 simulated s (the fixed cost of a launch): best of 3 {floor:.3} s whole command"
    );
    for (seconds, repeats, allow_idle) in [(100, 3, false), (100, 3, true), (3600, 1, false)] {
        let mut best = 0.0f64;
        let mut walls = Vec::new();
        let duration = format!("experiment.duration={seconds}");
        let mut args = vec!["--mode", "lockstep", "--set", duration.as_str()];
        if allow_idle {
            args.push("--allow-cpu-idle");
        }
        let mut last = serde_json::Value::Null;
        for _ in 0..repeats {
            let (v, wall) = launch(&args);
            assert_eq!(v["comparison"]["bit_identical"], true);
            walls.push(format!("{wall:.3}"));
            best = best.max(f64::from(seconds) / wall);
            last = v;
        }
        let processes = last["processes_wall_time_s"].as_f64().unwrap_or(f64::NAN);
        let phase = |k: &str| last["phases"][k].as_f64().unwrap_or(f64::NAN);
        let bytes = last["recording"]["bytes"].as_f64().unwrap_or(f64::NAN);
        let rss_mb = last["peak_rss_kb"].as_f64().unwrap_or(f64::NAN) / 1024.0;
        println!(
            "lock-step launch{}, paper pendulum, {seconds} simulated s at dt = 1 ms: wall {} s (whole command) → best {best:.0}× real time (target ≥ 1000×); last run: processes {processes:.3} s ({:.0}×; certify {:.3} s, collect after them {:.3} s), launcher peak RSS {rss_mb:.1} MB (≤ 64), recording {:.2} MB = {:.1} MB per simulated hour (≤ 20)",
            if allow_idle { " --allow-cpu-idle" } else { "" },
            walls.join(" / "),
            f64::from(seconds) / processes,
            phase("certify_s"),
            phase("reference_wait_s") + phase("collect_s"),
            bytes / 1e6,
            bytes / 1e6 * 3600.0 / f64::from(seconds),
        );
    }
}

fn realtime_duration() -> &'static str {
    if quick() {
        "5"
    } else {
        "20"
    }
}

fn realtime_timing() {
    bare_periodic_floor();
    for extra in [
        &[][..],
        &["--allow-cpu-idle"][..],
        &["--rt-priority", "10"][..],
    ] {
        realtime_timing_with(extra);
    }
}

/// The machine's own floor: two processes that do nothing but keep a 1 ms period with
/// the emulator's clock (sleep, then spin; its timer slack and scheduler slice; 0 µs CPU
/// wake-up latency requested), no IPC, no model, no traces. Deadline misses counted as
/// the emulator counts them.
fn bare_periodic_floor() {
    let (mut cycles, mut misses) = (0, 0);
    let mut p99 = Vec::new();
    for st in bare_periodic(realtime_duration()) {
        cycles += st.cycles;
        misses += st.deadline_misses;
        p99.push(format!("{:.1}", st.jitter.p99_us));
    }
    println!(
        "machine floor: two bare 1 ms periodic processes, {} s: deadline misses {misses} of {cycles} cycles ({:.3} %); jitter p99 {} µs",
        realtime_duration(),
        100.0 * misses as f64 / cycles.max(1) as f64,
        p99.join(" / ")
    );
}

/// Two bare periodic processes (the emulator's clock, nothing else) side by side for
/// `seconds`: the timing of each.
fn bare_periodic(seconds: &str) -> Vec<CycleStats> {
    let me = std::env::current_exe().expect("bench exe");
    let children: Vec<_> = (0..2)
        .map(|_| {
            Command::new(&me)
                .env(ROLE_VAR, "bare-periodic")
                .env("HAMNET_BENCH_SECONDS", seconds)
                .stdout(Stdio::piped())
                .spawn()
                .expect("bench child")
        })
        .collect();
    children
        .into_iter()
        .map(|c| {
            let out = c.wait_with_output().expect("bare periodic child");
            serde_json::from_slice(&out.stdout).expect("cycle stats")
        })
        .collect()
}

fn realtime_timing_with(extra: &[&str]) {
    let duration = realtime_duration();
    let set = format!("experiment.duration={duration}");
    let mut args = vec!["--mode", "realtime", "--speed", "1", "--set", &set];
    args.extend(extra);
    let (v, _) = launch(&args);
    let t = &v["timing"];
    let cycles = t["plant"]["cycles"].as_u64().unwrap_or(0)
        + t["controller"]["cycles"].as_u64().unwrap_or(0);
    let misses = t["plant"]["deadline_misses"].as_u64().unwrap_or(0)
        + t["controller"]["deadline_misses"].as_u64().unwrap_or(0);
    let d = &t["delivery_error"];
    let ipc = &t["ipc_sample_latency"];
    println!(
        "realtime launch {}, speed 1, dt = 1 ms, {duration} s: delivery error p50 {:.1} µs p99 {:.1} µs max {:.1} µs ({} packets); deadline misses {misses} of {cycles} cycles ({:.3} %); jitter p99 plant {:.1} µs controller {:.1} µs; IPC plant→network p50 {:.1} µs p99 {:.1} µs; ISE vs reference {:.2e}",
        if extra.is_empty() { "(defaults)".to_string() } else { extra.join(" ") },
        d["p50_us"].as_f64().unwrap_or(f64::NAN),
        d["p99_us"].as_f64().unwrap_or(f64::NAN),
        d["max_us"].as_f64().unwrap_or(f64::NAN),
        d["count"],
        100.0 * misses as f64 / cycles.max(1) as f64,
        t["plant"]["jitter"]["p99_us"].as_f64().unwrap_or(f64::NAN),
        t["controller"]["jitter"]["p99_us"].as_f64().unwrap_or(f64::NAN),
        ipc["p50_us"].as_f64().unwrap_or(f64::NAN),
        ipc["p99_us"].as_f64().unwrap_or(f64::NAN),
        v["comparison"]["ise_relative_difference"].as_f64().unwrap_or(f64::NAN),
    );
}

/// Resident memory of `pid` (KiB), from /proc.
fn rss_kb(pid: u64) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// The (cycles, deadline misses) of [`bare_periodic`] for `seconds`.
fn bare_floor(seconds: u64) -> (u64, u64) {
    bare_periodic(&seconds.to_string())
        .iter()
        .fold((0, 0), |(c, m), st| (c + st.cycles, m + st.deadline_misses))
}

/// The realtime soak (part 4).
fn soak() {
    let seconds = env_number_or("HAMNET_SOAK_SECONDS", 600);
    // The floor in the same bench run, a tenth of the soak (at least 60 s) before it and as
    // much after it: the VM's stalls come and go over minutes, and a floor on one side of
    // the soak only measures another stretch of the machine's time than the soak's.
    let floor_s = (seconds / 10).max(60);
    let (before_cycles, before_misses) = bare_floor(floor_s);
    println!(
        "soak: machine floor before, {floor_s} s: {before_misses} of {before_cycles} cycles missed ({:.3} %)",
        100.0 * before_misses as f64 / before_cycles.max(1) as f64
    );
    let dir = run_dir();
    let _ = std::fs::remove_dir_all(&dir);
    let started = Instant::now();
    let mut child = Command::new(hamnet_bin())
        .current_dir(root())
        .args([
            "launch",
            "--scenario",
            "scenarios/paper.toml",
            "--mode",
            "realtime",
            "--speed",
            "1",
            "--quiet",
            "--json",
            "--set",
            &format!("experiment.duration={seconds}"),
            "--out",
        ])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("hamnet launch runs (cargo build --release first)");
    let launcher = u64::from(child.id());
    let mut samples: Vec<(u64, Vec<(String, u64)>)> = Vec::new();
    let mut next_sample = Duration::from_secs(30);
    loop {
        if let Some(_status) = child.try_wait().expect("wait") {
            break;
        }
        if started.elapsed() >= next_sample {
            let mut row = vec![("launcher".to_string(), rss_kb(launcher).unwrap_or(0))];
            if let Ok(t) = std::fs::read_to_string(dir.join("pids.json")) {
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) {
                    for role in ["plant", "network", "controller"] {
                        if let Some(pid) = v[role].as_u64() {
                            row.push((role.to_string(), rss_kb(pid).unwrap_or(0)));
                        }
                    }
                }
            }
            let minute = next_sample.as_secs();
            println!(
                "soak t = {minute:>4} s: RSS {}",
                row.iter()
                    .map(|(r, kb)| format!("{r} {:.1} MB", *kb as f64 / 1024.0))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            samples.push((minute, row));
            next_sample += Duration::from_secs(60);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let out = child.wait_with_output().expect("launch output");
    assert!(
        out.status.success(),
        "soak launch failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let (after_cycles, after_misses) = bare_floor(floor_s);
    println!(
        "soak: machine floor after, {floor_s} s: {after_misses} of {after_cycles} cycles missed ({:.3} %)",
        100.0 * after_misses as f64 / after_cycles.max(1) as f64
    );
    let (f_cycles, f_misses) = (before_cycles + after_cycles, before_misses + after_misses);
    let floor = f_misses as f64 / f_cycles.max(1) as f64;
    println!(
        "soak: machine floor, before and after ({} s): {f_misses} of {f_cycles} cycles missed ({:.3} %)",
        2 * floor_s,
        100.0 * floor
    );
    let t = &v["timing"];
    let cycles = t["plant"]["cycles"].as_u64().unwrap_or(0)
        + t["controller"]["cycles"].as_u64().unwrap_or(0);
    let misses = t["plant"]["deadline_misses"].as_u64().unwrap_or(0)
        + t["controller"]["deadline_misses"].as_u64().unwrap_or(0);
    let rate = misses as f64 / cycles.max(1) as f64;
    // Memory growth per role between the first and the last sample.
    let growth: Vec<String> = samples
        .first()
        .zip(samples.last())
        .map(|((_, a), (_, b))| {
            a.iter()
                .zip(b)
                .map(|((r, x), (_, y))| format!("{r} {:+.1} MB", (*y as f64 - *x as f64) / 1024.0))
                .collect()
        })
        .unwrap_or_default();
    let expected_rows = seconds * 1000 + 1;
    println!(
        "soak: {seconds} s realtime launch: deadline misses {misses} of {cycles} cycles ({:.3} %) = {:.2}× the floor; recording {} of {expected_rows} rows; samples offered {} of {}; within tolerance: {}; RSS growth first → last sample: {}",
        100.0 * rate,
        if floor > 0.0 { rate / floor } else { f64::INFINITY },
        v["recording"]["rows"],
        v["samples"],
        seconds * 5 + 1,
        v["comparison"]["within_tolerance"],
        growth.join(", ")
    );
}

fn env_number_or(key: &str, default: u64) -> u64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// One configuration of the latency runs.
#[derive(Clone, Copy)]
struct LatencyRun {
    /// Receivers spin-poll instead of blocking on wake-ups.
    spin: bool,
    /// No CPU wake-up latency request (`--allow-cpu-idle`).
    allow_idle: bool,
    /// Time between samples.
    period_us: u64,
    messages: u64,
}

fn ipc_latency() {
    let n = if quick() { 500 } else { 3000 };
    for allow_idle in [true, false] {
        for spin in [false, true] {
            // The blocking runs are the emulator's way: repeated, since their tails vary
            // from run to run on a VM.
            let repeats = if spin || quick() { 1 } else { 3 };
            for _ in 0..repeats {
                ipc_latency_with(LatencyRun {
                    spin,
                    allow_idle,
                    period_us: 500,
                    messages: n,
                });
            }
        }
    }
    // Sparse samples, as in the emulator (the paper samples every 200 ms): caches and
    // branch predictors are cold at every message.
    ipc_latency_with(LatencyRun {
        spin: false,
        allow_idle: false,
        period_us: 20_000,
        messages: if quick() { 100 } else { 300 },
    });
}

/// Latency runs so far: each gets its own run id.
static RUNS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

fn ipc_latency_with(cfg: LatencyRun) {
    let LatencyRun {
        spin, allow_idle, ..
    } = cfg;
    let me = std::env::current_exe().expect("bench exe");
    let run = format!(
        "bench-ipc-{}-{}",
        std::process::id(),
        RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    );
    // iceoryx2: three processes through the emulator's own session.
    let spawn = |role: &str, extra: &[(&str, String)]| {
        let mut c = Command::new(&me);
        c.env(ROLE_VAR, role)
            .env("HAMNET_BENCH_RUN", &run)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if spin {
            c.env("HAMNET_BENCH_SPIN", "1");
        }
        if allow_idle {
            c.env("HAMNET_BENCH_ALLOW_IDLE", "1");
        }
        c.env("HAMNET_BENCH_PERIOD_US", cfg.period_us.to_string())
            .env("HAMNET_BENCH_MESSAGES", cfg.messages.to_string());
        for (k, v) in extra {
            c.env(k, v);
        }
        c.spawn().expect("bench child")
    };
    let c = spawn("iox-controller", &[]);
    let n = spawn("iox-network", &[]);
    let p = spawn("iox-plant", &[]);
    let iox = c.wait_with_output().expect("controller child");
    let _ = n.wait_with_output();
    let _ = p.wait_with_output();
    transport::cleanup::remove_run_files(&transport::RunId::new(&run).expect("bench run id"));
    // Sample → controller, and its two hops (the second hop includes nothing of the
    // network's work: its timestamp is taken just before publishing).
    let [iox, hop1, hop2]: [Percentiles; 3] =
        serde_json::from_slice(&iox.stdout).expect("iceoryx2 latency");

    // UDP loopback with the same payload bytes.
    let c = spawn("udp-controller", &[]);
    let mut c = c;
    let port_c = read_port(&mut c);
    let mut n = spawn("udp-network", &[("HAMNET_BENCH_NEXT", port_c.to_string())]);
    let port_n = read_port(&mut n);
    let p = spawn("udp-plant", &[("HAMNET_BENCH_NEXT", port_n.to_string())]);
    let udp = c.wait_with_output().expect("udp controller");
    let _ = n.wait_with_output();
    let _ = p.wait_with_output();
    let udp: Percentiles = serde_json::from_slice(&udp.stdout).expect("udp latency");
    println!(
        "one-way latency sample → network → controller, no injected delay, {} messages every {} µs, CPU wake-up latency {}, receivers {}: iceoryx2 p50 {:.1} µs p99 {:.1} µs max {:.1} µs (hops p50/p99: sample→network {:.1}/{:.1} µs, network→controller {:.1}/{:.1} µs) | UDP loopback p50 {:.1} µs p99 {:.1} µs max {:.1} µs",
        iox.count,
        cfg.period_us,
        if allow_idle {
            "not requested (--allow-cpu-idle)"
        } else {
            "0 µs requested"
        },
        if spin { "spin-polling" } else { "blocking on wake-ups (iceoryx2 events / recv)" },
        iox.p50_us, iox.p99_us, iox.max_us, hop1.p50_us, hop1.p99_us, hop2.p50_us, hop2.p99_us, udp.p50_us, udp.p99_us, udp.max_us
    );
}

fn read_port(child: &mut std::process::Child) -> u16 {
    use std::io::BufRead;
    let out = child.stdout.as_mut().expect("piped");
    let mut line = String::new();
    std::io::BufReader::new(out)
        .read_line(&mut line)
        .expect("port line");
    line.trim().parse().expect("a port number")
}

fn session(role: Role) -> Session {
    let run = std::env::var("HAMNET_BENCH_RUN").expect("run id");
    let spec = RunSpec {
        run_id: transport::RunId::new(&run).expect("bench run id"),
        mode: Mode::Realtime,
        speed: 1.0,
        scenario_hash: hamnet::ScenarioHash::of("bench"),
        stall_timeout: Duration::from_secs(10),
        barrier_timeout: Duration::from_secs(20),
        trace_every: 1,
    };
    let mut s = Session::open(role, spec).expect("session");
    s.barrier(Default::default()).expect("barrier");
    s
}

fn sample(i: u64) -> SampleMsg {
    SampleMsg {
        sample_index: i,
        tick: i,
        t: i as f64,
        sent_ns: monotonic_ns(),
        m: 1,
        _pad: 0,
        y1: [0.5; MAX_PORT],
    }
}

fn net_of(s: &SampleMsg) -> NetMsg {
    NetMsg {
        kind: net_kind::DELIVERY,
        m: 1,
        seq: s.sample_index,
        sample_index: s.sample_index,
        apply_tick: s.tick,
        horizon_tick: 0,
        t_sample: s.t,
        delay: 0.0,
        t_arrival: s.t,
        sent_ns: monotonic_ns(),
        sample_sent_ns: s.sent_ns,
        y: s.y1,
    }
}

fn as_bytes<T: Copy>(v: &T) -> Vec<u8> {
    // SAFETY: the payloads are #[repr(C)] plain data without implicit padding (a unit test
    // of `transport::payloads` checks it), so every byte read is initialised.
    unsafe {
        std::slice::from_raw_parts(v as *const T as *const u8, std::mem::size_of::<T>()).to_vec()
    }
}

fn from_bytes<T: Copy>(b: &[u8]) -> T {
    assert_eq!(b.len(), std::mem::size_of::<T>());
    // SAFETY: `b` holds the bytes of a T written by `as_bytes` in a sibling process.
    unsafe { std::ptr::read_unaligned(b.as_ptr() as *const T) }
}

fn spin() -> bool {
    std::env::var_os("HAMNET_BENCH_SPIN").is_some()
}

/// One datagram, or None when a non-blocking socket has none yet.
fn recv(sock: &UdpSocket, buf: &mut [u8]) -> Option<usize> {
    match sock.recv(buf) {
        Ok(n) => Some(n),
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
            std::hint::spin_loop();
            None
        }
        Err(e) => panic!("udp: {e}"),
    }
}

/// Period between samples of a latency run.
fn period() -> Duration {
    Duration::from_micros(env_number("HAMNET_BENCH_PERIOD_US"))
}

/// Messages left out of the statistics while the processes settle.
fn warm_up(n: u64) -> usize {
    (n / 10).min(50) as usize
}

fn env_number(key: &str) -> u64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{key} is set by the bench"))
}

fn child(role: &str) {
    tune_for_deadlines();
    // What the emulator's processes do unless --allow-cpu-idle is given.
    let _cpu_latency = if std::env::var_os("HAMNET_BENCH_ALLOW_IDLE").is_some() {
        CpuLatencyRequest::declined()
    } else {
        CpuLatencyRequest::hold(0)
    };
    let n = if role.starts_with("bare") {
        0
    } else {
        env_number("HAMNET_BENCH_MESSAGES")
    };
    match role {
        "iox-plant" => {
            let s = session(Role::Plant);
            let f = s.pubsub::<SampleMsg>(&s.names.samples(), 64).unwrap();
            let p = f.publisher_builder().create().unwrap();
            let clock =
                RealClock::new(monotonic_ns() + 50_000_000, 1.0, period().as_nanos() as u64);
            for i in 0..n {
                clock.sleep_until(clock.deadline_ns(i as f64 * period().as_secs_f64()));
                p.send_copy(sample(i)).unwrap();
                s.notify(Role::Network).unwrap();
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        "iox-network" => {
            let mut s = session(Role::Network);
            let f = s.pubsub::<SampleMsg>(&s.names.samples(), 64).unwrap();
            let sub = f.subscriber_builder().create().unwrap();
            let g = s.pubsub::<NetMsg>(&s.names.net(), 64).unwrap();
            let p = g.publisher_builder().create().unwrap();
            let mut got = 0;
            while got < n {
                while let Some(m) = sub.receive().unwrap() {
                    p.send_copy(net_of(&m)).unwrap();
                    s.notify(Role::Controller).unwrap();
                    got += 1;
                }
                if got < n {
                    if spin() {
                        std::hint::spin_loop();
                    } else {
                        s.wait(Role::Plant, Instant::now()).unwrap();
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        "iox-controller" => {
            let mut s = session(Role::Controller);
            let g = s.pubsub::<NetMsg>(&s.names.net(), 64).unwrap();
            let sub = g.subscriber_builder().create().unwrap();
            let mut lat = Vec::new();
            let (mut h1, mut h2) = (Vec::new(), Vec::new());
            while (lat.len() as u64) < n {
                while let Some(m) = sub.receive().unwrap() {
                    let now = monotonic_ns() as i64;
                    lat.push(now - m.sample_sent_ns as i64);
                    h1.push(m.sent_ns as i64 - m.sample_sent_ns as i64);
                    h2.push(now - m.sent_ns as i64);
                }
                if (lat.len() as u64) < n {
                    if spin() {
                        std::hint::spin_loop();
                    } else {
                        s.wait(Role::Network, Instant::now()).unwrap();
                    }
                }
            }
            let w = warm_up(n);
            println!(
                "{}",
                serde_json::to_string(&[
                    Percentiles::of_ns(&lat[w..]),
                    Percentiles::of_ns(&h1[w..]),
                    Percentiles::of_ns(&h2[w..]),
                ])
                .unwrap()
            );
        }
        "udp-controller" => {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            sock.set_nonblocking(spin()).unwrap();
            println!("{}", sock.local_addr().unwrap().port());
            let mut buf = vec![0u8; 4096];
            let mut lat = Vec::new();
            while (lat.len() as u64) < n {
                let Some(len) = recv(&sock, &mut buf) else {
                    continue;
                };
                let m: NetMsg = from_bytes(&buf[..len]);
                lat.push(monotonic_ns() as i64 - m.sample_sent_ns as i64);
            }
            println!(
                "{}",
                serde_json::to_string(&Percentiles::of_ns(&lat[warm_up(n)..])).unwrap()
            );
        }
        "udp-network" => {
            let next: u16 = std::env::var("HAMNET_BENCH_NEXT").unwrap().parse().unwrap();
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            sock.set_nonblocking(spin()).unwrap();
            println!("{}", sock.local_addr().unwrap().port());
            let mut buf = vec![0u8; 4096];
            let mut got = 0;
            while got < n {
                let Some(len) = recv(&sock, &mut buf) else {
                    continue;
                };
                got += 1;
                let s: SampleMsg = from_bytes(&buf[..len]);
                sock.send_to(&as_bytes(&net_of(&s)), ("127.0.0.1", next))
                    .unwrap();
            }
        }
        "udp-plant" => {
            let next: u16 = std::env::var("HAMNET_BENCH_NEXT").unwrap().parse().unwrap();
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            let clock =
                RealClock::new(monotonic_ns() + 50_000_000, 1.0, period().as_nanos() as u64);
            for i in 0..n {
                clock.sleep_until(clock.deadline_ns(i as f64 * period().as_secs_f64()));
                sock.send_to(&as_bytes(&sample(i)), ("127.0.0.1", next))
                    .unwrap();
            }
        }
        "bare-periodic" => {
            let seconds: f64 = std::env::var("HAMNET_BENCH_SECONDS")
                .unwrap()
                .parse()
                .unwrap();
            let period = 1_000_000u64;
            let clock = RealClock::new(monotonic_ns() + 50_000_000, 1.0, period);
            let mut stats = CycleStats::default();
            let mut late = Vec::new();
            for k in 0..(seconds * 1e3) as u64 {
                let deadline = clock.deadline_ns(k as f64 * 1e-3);
                let woke = clock.sleep_until(deadline);
                late.push(stats.record(k, woke as i64 - deadline as i64, period));
            }
            stats.jitter = Percentiles::of_ns(&late);
            println!("{}", serde_json::to_string(&stats).unwrap());
        }
        other => panic!("unknown bench role {other}"),
    }
}
