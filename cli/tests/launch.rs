//! `hamnet launch` and the three processes end to end. Every test has its own run id
//! (hence its own iceoryx2 service prefix and /dev/shm file prefix), a watchdog that
//! kills what it started, and checks that nothing of its run is left in /dev/shm.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use testkit::{output_with_watchdog, wait_or_kill, RunGuard};
use transport::RunId;

fn paper() -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/paper.toml")
        .display()
        .to_string()
}

/// `n` sampling periods of the paper scenario (h = 0.2 s) of wall time at speed 1: the
/// unit of every timing bound here, with margins that hold on a loaded 2-core machine.
fn periods(n: f64) -> Duration {
    let s = hamnet::Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &[]).unwrap();
    Duration::from_secs_f64(n * s.trigger.h)
}

fn bin(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_hamnet")).with_file_name(name)
}

fn run_id(name: &str) -> String {
    format!("t-{name}-{}", std::process::id())
}

/// Cleans up after a test even when it fails: kills what the test started (by pid, and
/// the processes its launches recorded) and removes the run's files from /dev/shm.
fn guard(run: &str) -> RunGuard {
    RunGuard::new(run).with_launch_dir(&scratch_dir(run))
}

fn rid(run: &str) -> RunId {
    RunId::new(run).unwrap()
}

fn scratch_dir(run: &str) -> PathBuf {
    std::env::temp_dir().join(format!("hamnet-{run}"))
}

fn scratch(run: &str) -> PathBuf {
    let d = scratch_dir(run);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn assert_no_leftovers(run: &str) {
    let run = &rid(run);
    let left = transport::cleanup::leftover_files(run);
    transport::cleanup::remove_run_files(run);
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}

/// For processes started without the launcher: after the cleanup the next start would do
/// (stale resources of dead nodes), only iceoryx2's per-prefix management segment may be
/// left — every service of the run was removed by its processes — with the run's iceoryx2
/// root holding no file (its empty directories), and, after a refusal at the barrier, the
/// refusal left for late joiners (`…refused`, ignored after 10 s). Then those go too.
fn assert_only_the_management_segment_left(run: &str) {
    let run = &rid(run);
    transport::clean_stale_resources(run);
    let root = transport::names::run_root(run);
    let root_name = root.file_name().unwrap().to_string_lossy().into_owned();
    let left: Vec<String> = transport::cleanup::leftover_files(run)
        .into_iter()
        .filter(|f| !f.ends_with(".global_mgmt") && !f.ends_with(".refused"))
        .filter(|f| *f != root_name || !files_under(&root).is_empty())
        .collect();
    transport::cleanup::remove_run_files(run);
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    assert!(transport::cleanup::leftover_files(run).is_empty());
}

/// The command exited 0 (its stderr otherwise).
fn assert_succeeded(o: &Output) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every file (not directory) under `dir`, at any depth.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .flat_map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => files_under(&e.path()),
            _ => vec![e.path()],
        })
        .collect()
}

fn launch(run: &str, dir: &Path, extra: &[&str]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_hamnet"));
    cmd.args(["launch", "--scenario", &paper(), "--run", run, "--json"])
        .arg("--out")
        .arg(dir)
        .args(extra);
    output_with_watchdog(&mut cmd, Duration::from_secs(120))
}

/// `hamnet launch` of the paper scenario with `extra`, in the background (stdout and
/// stderr piped).
fn spawn_launch(run: &str, dir: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_hamnet"))
        .args(["launch", "--scenario", &paper(), "--run", run])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn json_file(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "not JSON ({e}): {}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    })
}

#[test]
fn a_lockstep_launch_of_the_paper_is_bit_identical_to_the_grid_simulation() {
    let run = run_id("lockstep");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let o = launch(&run, &dir, &["--mode", "lockstep", "--allow-cpu-idle"]);
    assert_succeeded(&o);
    let v = json(&o);
    assert_eq!(v["comparison"]["bit_identical"], true, "{v}");
    for role in ["plant", "network", "controller"] {
        assert_eq!(v["cpu_latency"][role], "declined", "{}", v["cpu_latency"]);
    }
    assert_eq!(v["certificate"]["verdict"], "certified");
    // The same keys as `hamnet sim --json`, and the same values to the last bit.
    let sim = Command::new(env!("CARGO_BIN_EXE_hamnet"))
        .args([
            "sim",
            "--scenario",
            &paper(),
            "--integrator",
            "grid",
            "--json",
        ])
        .output()
        .unwrap();
    let s: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    for key in [
        "transmissions",
        "inter_event_time",
        "ise",
        "iae",
        "itae",
        "metric",
        "delivered",
        "dropped",
        "final_state",
    ] {
        assert_eq!(v[key], s[key], "{key}");
    }
    let manifest = json_file(&dir.join("run.json"));
    for key in [
        "scenario",
        "seed",
        "mode",
        "certificate",
        "metrics",
        "processes",
        "versions",
    ] {
        assert!(manifest.get(key).is_some(), "run.json lacks {key}");
    }
    // The recording exports to exactly the CSV of the in-process grid simulation.
    let o = Command::new(env!("CARGO_BIN_EXE_hamnet"))
        .args(["export", "--csv"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 20_002);
    let s =
        hamnet::Scenario::from_toml_str(&std::fs::read_to_string(paper()).unwrap(), &[]).unwrap();
    let grid = hamnet::simulate(
        &s,
        hamnet::SimOptions {
            trace: true,
            ..hamnet::SimOptions::with(hamnet::Integrator::Grid)
        },
    )
    .unwrap();
    assert!(
        trace == grid.trace.unwrap().to_csv(),
        "the exported trace differs"
    );
    for f in ["plant.csv", "controller.csv", "network.csv"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    for f in ["plant.rows", "controller.rows", "reference.rows"] {
        assert!(!dir.join(f).exists(), "{f} left behind");
    }
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

/// A sampling period of exactly 64 ticks (one full output batch) ends on a full batch,
/// which the controller publishes without waking the plant; the wake-up it then owes the
/// plant when it blocks must not be lost (it was, once: the plant slept out its 5 ms wait
/// slice every period, and this 200 s run took ≥ 3125 × 5 ms ≈ 16 s instead of ~1.5 s).
#[test]
fn a_lockstep_launch_whose_sampling_period_is_one_full_output_batch_does_not_stall() {
    let run = run_id("batch64");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let started = Instant::now();
    let o = launch(
        &run,
        &dir,
        &[
            "--mode",
            "lockstep",
            "--set",
            "trigger.h=0.064",
            "--set",
            "experiment.duration=200",
        ],
    );
    let wall = started.elapsed();
    assert_succeeded(&o);
    let v = json(&o);
    assert_eq!(v["comparison"]["bit_identical"], true);
    // Half the stall's lower bound: far above a loaded machine's ~3 s, far below 16 s.
    assert!(
        wall < Duration::from_secs(8),
        "a 200 s lock-step run with 64-tick sampling periods took {wall:?}"
    );
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_short_realtime_launch_at_speed_four_is_within_tolerance_of_the_reference() {
    let run = run_id("realtime");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let started = Instant::now();
    let o = launch(
        &run,
        &dir,
        &[
            "--mode",
            "realtime",
            "--speed",
            "4",
            "--set",
            "experiment.duration=4",
            "--tolerance",
            testkit::LOADED_BOX_TOLERANCE,
        ],
    );
    let wall = started.elapsed();
    assert_succeeded(&o);
    let v = json(&o);
    // 4 simulated seconds at speed 4 take one wall second at least.
    assert!(wall >= Duration::from_millis(950), "{wall:?}");
    assert_eq!(
        v["comparison"]["within_tolerance"], true,
        "{}",
        v["comparison"]
    );
    assert!(v["transmissions"].as_u64().unwrap() >= 5);
    assert!(v["timing"]["plant"]["cycles"].as_u64().unwrap() == 4001);
    assert!(v["timing"]["delivery_error"]["count"].as_u64().unwrap() >= 5);
    // By default every process asks for a low CPU wake-up latency; whether the machine
    // grants it (root) or not, the run goes on and says which.
    let manifest = json_file(&dir.join("run.json"));
    for p in manifest["processes"].as_array().unwrap() {
        let state = p["cpu_latency"].as_str().unwrap();
        assert!(state == "held" || state == "unavailable", "{p}");
        assert_eq!(v["cpu_latency"][p["role"].as_str().unwrap()], state);
    }
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

fn pids(dir: &Path) -> serde_json::Value {
    let started = Instant::now();
    loop {
        if let Ok(t) = std::fs::read_to_string(dir.join("pids.json")) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) {
                return v;
            }
        }
        assert!(started.elapsed() < Duration::from_secs(30), "no pids.json");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits until the run is past its barrier (the plant has written trace rows).
fn wait_until_running(dir: &Path) {
    let started = Instant::now();
    while std::fs::metadata(dir.join("plant.rows")).map_or(0, |m| m.len()) < 10_000 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn killing_the_plant_mid_run_makes_the_launcher_fail_within_two_seconds_naming_it() {
    let run = run_id("sigkill");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let mut child = spawn_launch(
        &run,
        &dir,
        &["--mode", "realtime", "--set", "experiment.duration=60"],
    );
    let p = pids(&dir);
    wait_until_running(&dir);
    let plant = p["plant"].as_u64().unwrap() as i32;
    // SAFETY: killing the plant process this test's launcher started.
    unsafe { libc::kill(plant, libc::SIGKILL) };
    let killed = Instant::now();
    let status = wait_or_kill(
        &mut child,
        Duration::from_secs(10),
        "launcher after SIGKILL",
    );
    let took = killed.elapsed();
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    // The launcher notices at once (the child's exit); the rest stop within the
    // three-period stall time; 10 periods leave room for a loaded machine.
    assert!(took < periods(10.0), "took {took:?}");
    assert!(err.contains("plant"), "{err}");
    for role in ["network", "controller"] {
        let pid = p[role].as_u64().unwrap() as i32;
        // SAFETY: signal 0 only asks whether the process exists.
        let alive = unsafe { libc::kill(pid, 0) } == 0;
        assert!(!alive, "the {role} survived");
    }
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_non_finite_value_stops_the_run_with_an_error_naming_it() {
    let run = run_id("nonfinite");
    let _guard = guard(&run);
    let dir = scratch(&run);
    // p(0) = 1e200: the controller's output overflows on the first tick.
    let o = launch(&run, &dir, &["--set", "experiment.x0=[0.0,1e200,0.0]"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("non-finite value"), "{err}");
    // Every process left its summary behind, the failing one with the error.
    let plant = json_file(&dir.join("plant.json"));
    assert_eq!(plant["completed"], false);
    assert!(plant["error"].as_str().unwrap().contains("non-finite"));
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_uncertified_configuration_is_refused_unless_asked_for_loudly() {
    let run = run_id("uncertified");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let o = launch(&run, &dir, &["--set", "trigger.sigma=5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("refusing to launch") && err.contains("infeasible"),
        "{err}"
    );
    assert!(!dir.join("pids.json").exists(), "processes were started");

    let o = launch(
        &run,
        &dir,
        &[
            "--set",
            "trigger.sigma=5",
            "--set",
            "experiment.duration=2",
            "--uncertified",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("UNCERTIFIED"), "{err}");
    let manifest = json_file(&dir.join("run.json"));
    assert_eq!(manifest["certificate"]["uncertified_launch"], true);
    assert_eq!(manifest["certificate"]["verdict"], "infeasible");
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

fn start(guard: &RunGuard, role: &str, run: &str, dir: &Path, extra: &[&str]) -> Child {
    let child = Command::new(bin(role))
        .args([
            "--scenario",
            &paper(),
            "--run",
            run,
            "--mode",
            "lockstep",
            "--barrier-timeout",
            "5",
        ])
        .arg("--out")
        .arg(dir)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    guard.track(child.id());
    child
}

/// Starts one process of a 60 s realtime run of the paper scenario (long enough to be
/// interrupted, killed or stopped mid-run by the test).
/// Plant, network and controller of one realtime run, started separately (as in three
/// terminals), once all three are past the barrier and running.
fn start_running_realtime(guard: &RunGuard, run: &str, dir: &Path) -> [Child; 3] {
    let all = ["plant", "network", "controller"].map(|role| start_realtime(guard, role, run, dir));
    wait_until_running(dir);
    all
}

fn start_realtime(guard: &RunGuard, role: &str, run: &str, dir: &Path) -> Child {
    let child = Command::new(bin(role))
        .args([
            "--scenario",
            &paper(),
            "--run",
            run,
            "--barrier-timeout",
            "20",
            "--mode",
            "realtime",
        ])
        .args(["--set", "experiment.duration=60"])
        .arg("--out")
        .arg(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    guard.track(child.id());
    child
}

fn stderr_of(child: &mut Child) -> String {
    let mut s = String::new();
    use std::io::Read;
    child.stderr.take().unwrap().read_to_string(&mut s).unwrap();
    s
}

#[test]
fn processes_started_with_different_scenarios_refuse_to_run_together() {
    let run = run_id("mismatch");
    let guard = guard(&run);
    let dir = scratch(&run);
    let mut plant = start(&guard, "plant", &run, &dir, &[]);
    let mut network = start(
        &guard,
        "network",
        &run,
        &dir,
        &["--set", "trigger.sigma=0.2"],
    );
    let mut controller = start(&guard, "controller", &run, &dir, &[]);
    let mut errors = String::new();
    for (name, c) in [
        ("plant", &mut plant),
        ("network", &mut network),
        ("controller", &mut controller),
    ] {
        let st = wait_or_kill(c, Duration::from_secs(30), name);
        let e = stderr_of(c);
        assert!(!st.success(), "the {name} ran: {e}");
        errors.push_str(&e);
    }
    assert!(errors.contains("different scenario"), "{errors}");
    assert_only_the_management_segment_left(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_process_that_joins_after_a_refusal_learns_of_it_at_once() {
    let run = run_id("late-joiner");
    let guard = guard(&run);
    let dir = scratch(&run);
    let mut plant = start(&guard, "plant", &run, &dir, &[]);
    let mut network = start(
        &guard,
        "network",
        &run,
        &dir,
        &["--set", "trigger.sigma=0.2"],
    );
    for (name, c) in [("plant", &mut plant), ("network", &mut network)] {
        let st = wait_or_kill(c, Duration::from_secs(30), name);
        assert!(!st.success(), "the {name} ran");
    }
    // The controller comes after both have refused and exited; its barrier timeout is
    // long, so only the refusal they left can stop it quickly.
    let started = Instant::now();
    let mut controller = Command::new(bin("controller"))
        .args(["--scenario", &paper(), "--run", &run, "--mode", "lockstep"])
        .args(["--barrier-timeout", "60"])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    guard.track(controller.id());
    let st = wait_or_kill(&mut controller, Duration::from_secs(30), "controller");
    let waited = started.elapsed();
    let e = stderr_of(&mut controller);
    assert_eq!(st.code(), Some(1), "{e}");
    assert!(
        e.contains("different scenario") && e.contains("refused this run"),
        "{e}"
    );
    assert!(waited < Duration::from_secs(5), "waited {waited:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn three_processes_started_by_hand_leave_nothing_in_dev_shm_when_their_run_ends() {
    let run = run_id("by-hand");
    let guard = guard(&run);
    let dir = scratch(&run);
    let mut all = ["plant", "network", "controller"].map(|role| {
        let child = Command::new(bin(role))
            .args([
                "--scenario",
                &paper(),
                "--run",
                &run,
                "--barrier-timeout",
                "20",
            ])
            .args(["--set", "experiment.duration=2"])
            .arg("--out")
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        guard.track(child.id());
        child
    });
    for (c, name) in all.iter_mut().zip(["plant", "network", "controller"]) {
        let st = wait_or_kill(c, Duration::from_secs(60), name);
        assert_eq!(st.code(), Some(0), "{name}: {}", stderr_of(c));
    }
    assert_no_leftovers(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_others_notice_a_dead_peer_within_three_sampling_periods() {
    let run = run_id("dead-peer");
    let guard = guard(&run);
    let dir = scratch(&run);
    let [mut plant, mut network, mut controller] = start_running_realtime(&guard, &run, &dir);
    plant.kill().unwrap();
    let killed = Instant::now();
    let _ = plant.wait();
    for (name, c) in [("network", &mut network), ("controller", &mut controller)] {
        let st = wait_or_kill(c, Duration::from_secs(10), name);
        let took = killed.elapsed();
        let e = stderr_of(c);
        assert_eq!(st.code(), Some(1), "{name}: {e}");
        assert!(e.contains("plant") && e.contains("died"), "{name}: {e}");
        // A dead pid is seen within the 5 ms supervision slice; the bound is three
        // sampling periods (the hang-detection time) plus two of margin.
        assert!(took < periods(5.0), "{name} took {took:?}");
    }
    assert_no_leftovers(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn ctrl_c_in_one_process_stops_all_three_cleanly_with_their_traces() {
    let run = run_id("sigint");
    let guard = guard(&run);
    let dir = scratch(&run);
    let [mut plant, mut network, mut controller] = start_running_realtime(&guard, &run, &dir);
    // SAFETY: interrupting the network process this test started.
    unsafe { libc::kill(network.id() as i32, libc::SIGINT) };
    for (name, c) in [
        ("network", &mut network),
        ("plant", &mut plant),
        ("controller", &mut controller),
    ] {
        let st = wait_or_kill(c, Duration::from_secs(10), name);
        let e = stderr_of(c);
        assert_eq!(st.code(), Some(130), "{name}: {e}");
        let summary = std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap();
        assert!(summary.contains("interrupted"), "{summary}");
    }
    // Nothing lost: the plant's row file has many rows, every one of them whole.
    let mut rows = hamnet_io::rows::RowReader::open(&dir.join("plant.rows")).unwrap();
    let (mut row, mut n) = (Vec::new(), 0);
    while rows.next_row(&mut row).unwrap() {
        n += 1;
    }
    assert!(n > 100, "{n} rows");
    assert!(!rows.truncated(), "a torn row");
    assert_no_leftovers(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_launch_input_exits_two() {
    let run = run_id("bad");
    let _guard = guard(&run);
    let dir = scratch(&run);
    for (extra, needle) in [
        (vec!["--speed", "0"], "--speed"),
        (vec!["--set", "trigger.h=0"], "trigger.h"),
        (vec!["--bin-dir", "/nonexistent"], "binary"),
        (vec!["--run", "a b"], "run id"),
    ] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_hamnet"));
        cmd.args(["launch", "--scenario", &paper(), "--out"])
            .arg(&dir)
            .args(&extra);
        if !extra.contains(&"--run") {
            cmd.args(["--run", &run]);
        }
        let o = output_with_watchdog(&mut cmd, Duration::from_secs(30));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(needle), "{extra:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_killed_run_leaves_stale_resources_that_the_next_start_cleans() {
    let run = run_id("stale");
    let guard = guard(&run);
    let dir = scratch(&run);
    let mut all = start_running_realtime(&guard, &run, &dir);
    for c in &mut all {
        c.kill().unwrap();
    }
    for c in &mut all {
        let _ = c.wait();
    }
    assert!(
        !transport::cleanup::leftover_files(&rid(&run)).is_empty(),
        "SIGKILL should leave stale shared memory"
    );
    // A new run with the same id starts, cleans the dead nodes' resources and completes.
    let o = launch(&run, &dir, &["--set", "experiment.duration=2"]);
    assert_succeeded(&o);
    assert_no_leftovers(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_hung_network_is_noticed_within_three_sampling_periods() {
    let run = run_id("hung");
    let guard = guard(&run);
    let dir = scratch(&run);
    let [mut plant, mut network, mut controller] = start_running_realtime(&guard, &run, &dir);
    // SAFETY: stopping (not killing) the network process this test started.
    unsafe { libc::kill(network.id() as i32, libc::SIGSTOP) };
    let stopped = Instant::now();
    let st = wait_or_kill(&mut controller, Duration::from_secs(10), "controller");
    let took = stopped.elapsed();
    let e = stderr_of(&mut controller);
    assert_eq!(st.code(), Some(1), "{e}");
    assert!(e.contains("network") && e.contains("hung"), "{e}");
    // Silence is a hang after three sampling periods (not before); four more of margin
    // for a loaded machine.
    assert!(
        took >= periods(2.75) && took < periods(7.0),
        "took {took:?}"
    );
    let st = wait_or_kill(&mut plant, Duration::from_secs(10), "plant");
    assert!(!st.success());
    network.kill().unwrap();
    let _ = network.wait();
    assert_only_the_management_segment_left(&run);
    let _ = std::fs::remove_dir_all(dir);
}

/// Packets of the grid reference that take effect in the same tick as another one,
/// arriving before it but sent after it: the case whose order decides the stale drop.
fn inverted_same_tick_pairs(s: &hamnet::Scenario) -> usize {
    let r = hamnet::simulate(s, hamnet::SimOptions::with(hamnet::Integrator::Grid)).unwrap();
    let dt = s.experiment.dt;
    let tick = |t: f64| ((t / dt) - 1e-9).ceil() as i64;
    let p = &r.packets;
    let mut n = 0;
    for a in p {
        for b in p {
            if a.seq < b.seq && tick(a.t_arrival) == tick(b.t_arrival) && b.t_arrival < a.t_arrival
            {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn lockstep_runs_with_overtaking_packets_are_bit_identical_to_the_grid_simulation() {
    // τM > h: packets overtake each other, some are dropped as stale, and in these seeds
    // two packets take effect in the same tick in the opposite order of their sending.
    // (scripts/check-lockstep-identity runs all of τM ∈ {0.3, 0.4, 0.5} × seeds 1–50.)
    let cases = [(0.3, 3), (0.3, 9), (0.4, 10), (0.5, 3), (0.5, 6)];
    let text = std::fs::read_to_string(paper()).unwrap();
    let mut inverted = 0;
    for (tau, seed) in cases {
        let sets = [
            format!("network.delay.max={tau}"),
            format!("network.seed={seed}"),
            "experiment.duration=60".to_string(),
        ];
        let s = hamnet::Scenario::from_toml_str(&text, &sets).unwrap();
        inverted += inverted_same_tick_pairs(&s);
        let run = run_id(&format!("overtake{}-{seed}", (tau * 10.0) as u32));
        let _guard = guard(&run);
        let dir = scratch(&run);
        let mut extra = vec!["--uncertified", "--allow-cpu-idle"];
        for set in &sets {
            extra.extend(["--set", set.as_str()]);
        }
        let o = launch(&run, &dir, &extra);
        assert_succeeded(&o);
        let v = json(&o);
        assert_eq!(
            v["comparison"]["bit_identical"], true,
            "τM {tau} seed {seed}: {v}"
        );
        assert!(
            v["dropped"].as_u64().unwrap() > 0,
            "τM {tau} seed {seed} drops nothing"
        );
        assert_no_leftovers(&run);
        std::fs::remove_dir_all(dir).unwrap();
    }
    assert!(
        inverted >= 4,
        "the cases lost their same-tick inversions: {inverted}"
    );
}

#[test]
fn a_long_lockstep_run_keeps_every_process_in_bounded_memory_and_stays_bit_identical() {
    // 1500 simulated seconds (1 500 001 ticks): memory must not grow with the duration,
    // and past t ≈ 1100 s, where the pendulum's state decays below the smallest normal
    // float and every process flushes it to zero, the run stays bit-identical.
    let run = run_id("long");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let o = launch(
        &run,
        &dir,
        &["--allow-cpu-idle", "--set", "experiment.duration=1500"],
    );
    assert_succeeded(&o);
    let v = json(&o);
    assert_eq!(v["comparison"]["bit_identical"], true);
    assert_eq!(v["recording"]["rows"], 1_500_001);
    let x = v["final_state"].as_array().unwrap();
    assert!(
        x.iter().all(|v| v.as_f64() == Some(0.0)),
        "the state decayed to exact zeros: {x:?}"
    );
    // One ROS message per row took 38 bytes a row (57 MB here); the /rows blocks ~6.
    let bytes = v["recording"]["bytes"].as_u64().unwrap();
    assert!(bytes < 20_000_000, "recording of {bytes} bytes");
    // 64 MiB: a run that kept its rows in memory would need several hundred.
    let bound_kb = 64 * 1024;
    let launcher = v["peak_rss_kb"].as_u64().expect("the launcher's peak RSS");
    assert!(launcher < bound_kb, "launcher {launcher} KiB");
    let manifest = json_file(&dir.join("run.json"));
    for p in manifest["processes"].as_array().unwrap() {
        let kb = p["peak_rss_kb"].as_u64().expect("a process's peak RSS");
        assert!(kb < bound_kb, "{} {kb} KiB", p["role"]);
    }
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

/// A realtime launch of 60 simulated seconds at speed 2, started in the background.
fn start_realtime_launch(run: &str, dir: &Path) -> Child {
    spawn_launch(
        run,
        dir,
        &[
            "--mode",
            "realtime",
            "--speed",
            "2",
            "--allow-cpu-idle",
            "--quiet",
            "--set",
            "experiment.duration=60",
        ],
    )
}

fn alive(pid: u64) -> bool {
    transport::cleanup::pid_alive(pid as u32)
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|s| s.split_whitespace().nth(2) == Some("Z"))
}

#[test]
fn sigterm_or_sighup_to_the_launcher_stops_the_run_like_ctrl_c() {
    for (sig, name, code) in [(libc::SIGTERM, "term", 143), (libc::SIGHUP, "hup", 129)] {
        let run = run_id(&format!("sig{name}"));
        let _guard = guard(&run);
        let dir = scratch(&run);
        let mut child = start_realtime_launch(&run, &dir);
        let p = pids(&dir);
        wait_until_running(&dir);
        // SAFETY: a signal to the launcher this test started.
        unsafe { libc::kill(child.id() as i32, sig) };
        let st = wait_or_kill(&mut child, periods(25.0), "launcher after the signal");
        let err = stderr_of(&mut child);
        assert_eq!(st.code(), Some(code), "{name}: {err}");
        assert!(
            err.contains(&format!("SIG{}", name.to_uppercase())),
            "{err}"
        );
        for role in ["plant", "network", "controller"] {
            assert!(!alive(p[role].as_u64().unwrap()), "the {role} runs on");
            let s = json_file(&dir.join(format!("{role}.json")));
            assert!(
                s["error"].as_str().unwrap_or("").contains("interrupted"),
                "{s}"
            );
        }
        let manifest = json_file(&dir.join("run.json"));
        assert_eq!(manifest["completed"], false);
        assert!(
            manifest["error"].as_str().unwrap().contains("SIG"),
            "{manifest}"
        );
        assert_no_leftovers(&run);
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn a_sigkilled_launcher_takes_its_processes_with_it() {
    let run = run_id("sigkill-launcher");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let mut child = start_realtime_launch(&run, &dir);
    let p = pids(&dir);
    wait_until_running(&dir);
    child.kill().unwrap();
    let killed = Instant::now();
    let _ = child.wait();
    // The kernel sends each process SIGTERM (PR_SET_PDEATHSIG): they stop as on Ctrl-C.
    for role in ["plant", "network", "controller"] {
        let pid = p[role].as_u64().unwrap();
        while alive(pid) {
            assert!(killed.elapsed() < periods(15.0), "the {role} runs on");
            std::thread::sleep(Duration::from_millis(10));
        }
        let s = json_file(&dir.join(format!("{role}.json")));
        assert_eq!(s["completed"], false, "{s}");
    }
    // The launcher could not clean up; the processes removed their services, and the last
    // one out the run's management segment (as for runs started by hand).
    assert_no_leftovers(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_stopped_network_in_lockstep_is_named_not_the_peer_that_waited_for_it() {
    let run = run_id("stopped-net");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let mut child = spawn_launch(
        &run,
        &dir,
        &["--allow-cpu-idle", "--set", "experiment.duration=100000"],
    );
    let p = pids(&dir);
    wait_until_running(&dir);
    let network = p["network"].as_u64().unwrap() as i32;
    // SAFETY: stopping the network process this test's launcher started.
    unsafe { libc::kill(network, libc::SIGSTOP) };
    let st = wait_or_kill(&mut child, Duration::from_secs(30), "launcher");
    let err = stderr_of(&mut child);
    assert_eq!(st.code(), Some(1), "{err}");
    assert!(
        err.contains("the network") && err.contains("stopped"),
        "{err}"
    );
    assert_no_leftovers(&run);
    let _ = std::fs::remove_dir_all(dir);
}

/// (rows, last tick) of a row file.
fn last_tick(path: &Path) -> (u64, f64) {
    let mut r = hamnet_io::rows::RowReader::open(path).unwrap();
    let (mut row, mut n, mut last) = (Vec::new(), 0, f64::NAN);
    while r.next_row(&mut row).unwrap() {
        n += 1;
        last = row[0];
    }
    (n, last)
}

#[test]
fn a_sigkill_in_lockstep_loses_at_most_one_sampling_period_of_trace() {
    let run = run_id("lost");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let mut child = spawn_launch(
        &run,
        &dir,
        &["--allow-cpu-idle", "--set", "experiment.duration=2000"],
    );
    let p = pids(&dir);
    wait_until_running(&dir);
    std::thread::sleep(Duration::from_millis(300));
    let controller = p["controller"].as_u64().unwrap() as i32;
    // SAFETY: killing the controller process this test's launcher started.
    unsafe { libc::kill(controller, libc::SIGKILL) };
    let st = wait_or_kill(&mut child, Duration::from_secs(30), "launcher");
    assert_eq!(st.code(), Some(1));
    let (rows, c_last) = last_tick(&dir.join("controller.rows"));
    let (_, p_last) = last_tick(&dir.join("plant.rows"));
    // The plant cannot run ahead of the controller's outputs, so what the controller
    // computed reaches p_last; its file holds all but the last sampling period of it.
    let sps = 200.0;
    assert!(rows > 1000, "{rows} rows");
    assert!(
        p_last - c_last <= sps + 1.0,
        "controller to {c_last}, plant to {p_last}"
    );
    assert_no_leftovers(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_second_process_for_a_role_already_running_is_told_the_pid_that_holds_it() {
    let run = run_id("in-use");
    let guard = guard(&run);
    let dir = scratch(&run);
    let mut first = start(&guard, "plant", &run, &dir, &[]);
    // Until the first plant's node exists, the second cannot see it.
    std::thread::sleep(periods(1.0));
    let mut second = start(&guard, "plant", &run, &dir.join("second"), &[]);
    let st = wait_or_kill(&mut second, periods(50.0), "second plant");
    let e = stderr_of(&mut second);
    assert_eq!(st.code(), Some(1), "{e}");
    assert!(
        e.contains("in use") && e.contains(&first.id().to_string()),
        "{e}"
    );
    first.kill().unwrap();
    let _ = first.wait();
    assert_only_the_management_segment_left(&run);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_regional_certificate_lets_the_papers_own_experiment_launch_and_refuses_a_start_outside() {
    let run = run_id("region");
    let _guard = guard(&run);
    let dir = scratch(&run);
    let o = launch(
        &run,
        &dir,
        &[
            "--set",
            "trigger.sigma=0.2",
            "--set",
            "certify.condition=\"region\"",
        ],
    );
    assert_succeeded(&o);
    let v = json(&o);
    assert_eq!(v["certificate"]["verdict"], "certified");
    assert_eq!(v["certificate"]["x0_inside"], true);
    assert!(v["certificate"]["roa_level"].as_f64().unwrap() > 1.0);
    let o = launch(
        &run,
        &dir,
        &[
            "--set",
            "trigger.sigma=0.2",
            "--set",
            "certify.condition=\"region\"",
            "--set",
            "experiment.x0=[2.8,2.0,0.0]",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("outside the certified region"), "{err}");
    assert_no_leftovers(&run);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn lockstep_launches_of_expression_models_are_bit_identical_to_the_grid_simulation() {
    // A 4-state `kind = "ph"` plant (regional certificate) and a `kind = "ph"` controller.
    for name in ["coupled-pendulums", "saturating-controller"] {
        let run = run_id(&format!("ph-{name}"));
        let _guard = guard(&run);
        let dir = scratch(&run);
        let scenario = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../scenarios/{name}.toml"))
            .display()
            .to_string();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_hamnet"));
        cmd.args(["launch", "--scenario", &scenario, "--run", &run, "--json"])
            .args(["--set", "experiment.duration=10", "--allow-cpu-idle"])
            .arg("--out")
            .arg(&dir);
        let o = output_with_watchdog(&mut cmd, Duration::from_secs(120));
        assert_eq!(
            o.status.code(),
            Some(0),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v = json(&o);
        assert_eq!(v["comparison"]["bit_identical"], true, "{name}: {v}");
        assert_eq!(v["certificate"]["verdict"], "certified", "{name}");
        assert_no_leftovers(&run);
        std::fs::remove_dir_all(dir).unwrap();
    }
}
