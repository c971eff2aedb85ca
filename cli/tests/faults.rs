//! Hostile but fair input and faults, through the binaries: every case ends with a clear
//! one-line error naming the problem and a documented exit status, never a panic, a hang
//! or a success it did not earn. (Signals, dead and stopped peers are in `launch.rs`.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;
use testkit::output_with_watchdog;

fn paper() -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/paper.toml")
        .display()
        .to_string()
}

fn bin(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_hamnet")).with_file_name(name)
}

/// Runs `name args` with a watchdog: nothing here may take long.
fn run(name: &str, args: &[&str]) -> Output {
    output_with_watchdog(Command::new(bin(name)).args(args), Duration::from_secs(60))
}

/// Exit status 2, one line on stderr containing every needle, no panic.
fn refused(o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
}

#[test]
fn absurd_step_counts_are_refused_up_front_with_the_number() {
    let p = paper();
    let o = run(
        "hamnet",
        &["sim", "--scenario", &p, "--set", "experiment.duration=1e12"],
    );
    refused(&o, &["experiment.duration", "1.000e15", "grid steps"]);
    let o = run(
        "hamnet",
        &[
            "sim",
            "--scenario",
            &p,
            "--set",
            "trigger.h=1e-300",
            "--set",
            "experiment.dt=1e-300",
        ],
    );
    refused(&o, &["experiment.duration", "grid steps"]);
    let o = run(
        "hamnet",
        &[
            "launch",
            "--scenario",
            &p,
            "--set",
            "experiment.duration=1e12",
        ],
    );
    refused(&o, &["grid steps"]);
}

#[test]
fn a_speed_whose_period_the_clock_cannot_hold_is_refused_before_start() {
    let p = paper();
    let o = run(
        "hamnet",
        &[
            "launch",
            "--scenario",
            &p,
            "--mode",
            "realtime",
            "--speed",
            "1000",
        ],
    );
    refused(&o, &["--speed 1000", "µs"]);
    for speed in ["1e-300", "0", "-1", "nan", "inf", "1e300"] {
        let arg = format!("--speed={speed}");
        let o = run(
            "hamnet",
            &["launch", "--scenario", &p, "--mode", "realtime", &arg],
        );
        refused(&o, &["--speed"]);
    }
}

#[test]
fn a_tolerance_that_is_not_a_positive_fraction_or_given_to_a_lockstep_run_is_refused() {
    let p = paper();
    for t in ["0", "-0.1", "nan", "inf"] {
        let arg = format!("--tolerance={t}");
        let o = run(
            "hamnet",
            &["launch", "--scenario", &p, "--mode", "realtime", &arg],
        );
        refused(&o, &["--tolerance", "positive"]);
    }
    // A lock-step run is held to bit-identity; a tolerance would claim less (even the
    // default's value, given explicitly).
    for t in ["0.2", "0.05"] {
        let o = run("hamnet", &["launch", "--scenario", &p, "--tolerance", t]);
        refused(&o, &["--tolerance", "bit-identity"]);
    }
}

#[test]
fn out_of_range_process_arguments_are_one_line_errors_not_panics() {
    // Refused before any file is written (no --out needed).
    let p = paper();
    for role in ["plant", "network", "controller"] {
        for t in ["1e300", "0", "-5", "nan"] {
            let arg = format!("--barrier-timeout={t}");
            let o = run(role, &["--scenario", &p, "--run", "faults", &arg]);
            refused(&o, &["--barrier-timeout"]);
        }
        let o = run(
            role,
            &["--scenario", &p, "--run", "faults", "--speed", "1e-300"],
        );
        refused(&o, &["--speed"]);
        let o = run(
            role,
            &["--scenario", &p, "--run", "faults", "--trace-every", "0"],
        );
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn bisections_refuse_tolerances_they_cannot_reach() {
    let p = paper();
    let cases: [&[&str]; 4] = [
        &[
            "max-sigma",
            "--scenario",
            &p,
            "--delta-max",
            "0.3",
            "--tol",
            "1e-17",
        ],
        &[
            "max-delay",
            "--scenario",
            &p,
            "--sigma",
            "0.1",
            "--tol",
            "0",
        ],
        &["table1", "--tol", "1e-300"],
        &[
            "max-sigma",
            "--scenario",
            &p,
            "--delta-max",
            "0.3",
            "--tol",
            "nan",
        ],
    ];
    for args in cases {
        let o = run("certify", args);
        refused(&o, &["--tol"]);
    }
}

#[test]
fn sweeps_refuse_keys_varied_twice_or_owned_by_seeds() {
    let p = paper();
    let o = run(
        "hamnet",
        &[
            "sweep",
            "--scenario",
            &p,
            "--vary",
            "trigger.sigma=0.1,0.2",
            "--vary",
            "trigger.sigma=0.3",
            "--quiet",
        ],
    );
    refused(&o, &["trigger.sigma", "twice"]);
    let o = run(
        "hamnet",
        &[
            "sweep",
            "--scenario",
            &p,
            "--vary",
            "network.seed=1,2,3",
            "--seeds",
            "2",
            "--quiet",
        ],
    );
    refused(&o, &["network.seed", "--seeds"]);
}

#[test]
fn tradeoff_refuses_a_threshold_that_is_not_a_positive_energy() {
    for t in ["nan", "-1", "0", "inf"] {
        let arg = format!("--threshold={t}");
        let o = run("hamnet", &["tradeoff", &arg, "--delta-max", "0.3"]);
        refused(&o, &["--threshold"]);
    }
}

#[test]
fn scenario_errors_take_one_line_and_name_the_key() {
    let dir = std::env::temp_dir().join(format!("hamnet-faults-toml-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[plant\nkind = \"pendulum\"\n").unwrap();
    let o = run("hamnet", &["sim", "--scenario", bad.to_str().unwrap()]);
    refused(&o, &["TOML parse error", "line 1"]);
    let o = run(
        "hamnet",
        &[
            "sim",
            "--scenario",
            &paper(),
            "--set",
            "trigger.sigma=\"x\"",
        ],
    );
    refused(&o, &["trigger.sigma"]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_non_finite_energy_stops_a_linear_loop_naming_the_value() {
    // A certified 2-state linear plant whose H overflows at x0: the indices become
    // infinite at the first step; the run stops (exit 1) naming the non-finite value.
    let o = run(
        "hamnet",
        &[
            "sim",
            "--scenario",
            &paper(),
            "--integrator",
            "grid",
            "--set",
            "plant={kind=\"linear\",j=[[0.0,1.0],[-1.0,0.0]],r=[[0.0,0.0],[0.0,0.5]],g=[[0.0],[1.0]],m=[[1.0,0.0],[0.0,1.0]]}",
            "--set",
            "experiment.x0=[1e200,0.0,0.0]",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("non-finite"), "{err}");
}

#[test]
fn every_numeric_argument_takes_any_number_without_a_panic() {
    // Each numeric flag of every command, with values at and beyond every edge: the
    // answer is a result or a refusal (0, 1, 2, 3), never a crash (101) or a hang.
    let p = paper();
    let dir = std::env::temp_dir().join(format!("hamnet-faults-num-{}", std::process::id()));
    let d = dir.to_str().unwrap().to_string();
    let run_id = format!("faults-num-{}", std::process::id());
    assert!(run(
        "hamnet",
        &[
            "sim",
            "--scenario",
            &p,
            "--out",
            &d,
            "--set",
            "experiment.duration=1"
        ]
    )
    .status
    .success());
    let values = [
        "nan",
        "inf",
        "-inf",
        "-1",
        "0",
        "1e-308",
        "1e308",
        "18446744073709551616",
        "x",
    ];
    type Case<'a> = (&'a str, Vec<&'a str>, &'a str);
    let cases: Vec<Case> = vec![
        (
            "hamnet",
            vec!["launch", "--scenario", &p, "--mode", "realtime"],
            "--speed",
        ),
        ("hamnet", vec!["launch", "--scenario", &p], "--trace-every"),
        ("hamnet", vec!["launch", "--scenario", &p], "--rt-priority"),
        ("hamnet", vec!["sim", "--table", "3"], "--seeds"),
        (
            "hamnet",
            vec![
                "sweep",
                "--scenario",
                &p,
                "--vary",
                "trigger.sigma=0.1",
                "--quiet",
            ],
            "--seeds",
        ),
        (
            "hamnet",
            vec![
                "sweep",
                "--scenario",
                &p,
                "--vary",
                "trigger.sigma=0.1",
                "--quiet",
            ],
            "--jobs",
        ),
        (
            "hamnet",
            vec!["tradeoff", "--delta-max", "0.3", "--seeds", "1"],
            "--duration",
        ),
        (
            "hamnet",
            vec!["tradeoff", "--delta-max", "0.3", "--seeds", "1"],
            "--threshold",
        ),
        ("hamnet", vec!["tradeoff", "--seeds", "1"], "--delta-max"),
        ("hamnet", vec!["export", &d, "--csv"], "--every"),
        ("hamnet", vec!["export", &d, "--csv"], "--from"),
        ("hamnet", vec!["export", &d, "--csv"], "--to"),
        (
            "certify",
            vec!["max-sigma", "--scenario", &p],
            "--delta-max",
        ),
        (
            "certify",
            vec!["max-sigma", "--scenario", &p, "--delta-max", "0.3"],
            "--tol",
        ),
        ("certify", vec!["max-delay", "--scenario", &p], "--sigma"),
        ("certify", vec!["table1"], "--tol"),
        (
            "plant",
            vec!["--scenario", &p, "--run", &run_id],
            "--barrier-timeout",
        ),
        (
            "network",
            vec!["--scenario", &p, "--run", &run_id],
            "--speed",
        ),
        (
            "controller",
            vec!["--scenario", &p, "--run", &run_id],
            "--trace-every",
        ),
    ];
    for (name, args, flag) in &cases {
        for v in values {
            let mut a = args.clone();
            let arg = format!("{flag}={v}");
            a.push(&arg);
            // A value that is accepted would start a run that waits for peers or runs
            // long: those cases get a barrier timeout / short horizon to end quickly.
            if ["plant", "network", "controller"].contains(name) {
                a.extend(["--out", &d]);
                if *flag != "--barrier-timeout" {
                    a.extend(["--barrier-timeout", "0.2"]);
                }
            }
            if *name == "plant" {
                a.extend(["--speed", "1"]);
            }
            let o = run(name, &a);
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(
                matches!(o.status.code(), Some(0..=3)) && !err.contains("panicked"),
                "{name} {a:?}: {:?} {err}",
                o.status.code()
            );
        }
    }
    // Accepted values ran a process to its barrier timeout: its run leaves only
    // iceoryx2's management segment, removed here.
    let run = transport::RunId::new(&run_id).unwrap();
    transport::clean_stale_resources(&run);
    transport::cleanup::remove_run_files(&run);
    assert!(transport::cleanup::leftover_files(&run).is_empty());
    let _ = std::fs::remove_dir_all(dir);
}

/// A 200 KB tmpfs mounted for one test, unmounted on drop (also when the test fails).
struct TinyDisk(PathBuf);

impl TinyDisk {
    /// `None` where this process may not mount (not root, no CAP_SYS_ADMIN).
    fn mount(name: &str) -> Option<Self> {
        let dir = std::env::temp_dir().join(format!("hamnet-full-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).ok()?;
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=200k", "tmpfs"])
            .arg(&dir)
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            Some(Self(dir))
        } else {
            let _ = std::fs::remove_dir(&dir);
            None
        }
    }
}

impl Drop for TinyDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).output();
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_full_disk_is_named_with_its_path_and_leaves_no_recording_that_looks_complete() {
    let Some(disk) = TinyDisk::mount("full") else {
        eprintln!("skipped: this machine does not let the test mount a tmpfs (run as root to check a full disk)");
        return;
    };
    let run_dir = disk.0.join("run");
    let run_id = format!("full-{}", std::process::id());
    let guard = testkit::RunGuard::new(&run_id).with_launch_dir(&run_dir);
    let o = run(
        "hamnet",
        &[
            "launch",
            "--scenario",
            &paper(),
            "--run",
            &run_id,
            "--set",
            "experiment.duration=100",
            "--out",
            run_dir.to_str().unwrap(),
        ],
    );
    drop(guard);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    // Which writer meets the full disk first depends on timing (a process's rows, its
    // summary or log, or the recording): each names the device's error and the path.
    assert!(
        err.to_lowercase().contains("no space left on device")
            && err.contains(run_dir.to_str().unwrap()),
        "{err}"
    );
    assert!(
        !run_dir.join("recording.mcap").exists(),
        "a recording was left behind"
    );
    assert!(!err.contains("panicked"), "{err}");
    // The failed launch's row files stay for a post-mortem (and fill the disk); the sim
    // below gets the disk's 200 KB afresh.
    let _ = std::fs::remove_dir_all(&run_dir);

    let sim_dir = disk.0.join("sim");
    let o = run(
        "hamnet",
        &[
            "sim",
            "--scenario",
            &paper(),
            "--integrator",
            "grid",
            "--set",
            "experiment.duration=100",
            "--out",
            sim_dir.to_str().unwrap(),
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("No space left on device") && err.contains("recording.mcap"),
        "{err}"
    );
    assert!(
        !sim_dir.join("recording.mcap").exists(),
        "a truncated recording looks complete"
    );
    assert!(
        !sim_dir.join("recording.mcap.partial").exists(),
        "the partial recording stays"
    );
}
