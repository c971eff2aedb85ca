//! The `hamnet sim` binary end to end.

use std::path::PathBuf;
use std::process::{Command, Output};

fn paper() -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/paper.toml")
        .to_string_lossy()
        .into_owned()
}

fn hamnet(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hamnet"))
        .args(args)
        .output()
        .expect("hamnet runs")
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

#[test]
fn sim_prints_the_documented_json_keys() {
    for integ in ["exact", "dop853", "rk4", "grid"] {
        let o = hamnet(&[
            "sim",
            "--scenario",
            &paper(),
            "--integrator",
            integ,
            "--json",
        ]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v = json(&o);
        for key in [
            "transmissions",
            "inter_event_time",
            "ise",
            "iae",
            "itae",
            "metric",
            "integrator",
        ] {
            assert!(v.get(key).is_some(), "{integ}: missing {key}");
        }
        assert_eq!(v["integrator"], integ);
        assert_eq!(v["metric"], "H1");
        let ise = v["ise"].as_f64().unwrap();
        assert!(ise > 1.2 && ise < 1.45, "{integ}: ISE {ise}");
    }
}

#[test]
fn table2_matches_the_paper_in_at_least_22_of_24_cells() {
    let o = hamnet(&["sim", "--table", "2", "--json"]);
    assert_eq!(o.status.code(), Some(0));
    let cols = json(&o);
    let cols = cols.as_array().unwrap();
    assert_eq!(cols.len(), 8);
    let round = |x: f64| (x * 100.0).round() / 100.0;
    let mut matching = 0;
    for c in cols {
        for (ours, paper) in [
            ("ise", "paper_ise"),
            ("iae", "paper_iae"),
            ("itae", "paper_itae"),
        ] {
            if (round(c[ours].as_f64().unwrap()) - c[paper].as_f64().unwrap()).abs() < 1e-9 {
                matching += 1;
            }
        }
    }
    assert!(matching >= 22, "{matching}/24");
    let text = String::from_utf8(hamnet(&["sim", "--table", "2"]).stdout).unwrap();
    assert!(text.contains(&format!("{matching}/24")), "{text}");
}

#[test]
fn table3_reports_mean_min_and_max_over_seeds() {
    let o = hamnet(&["sim", "--table", "3", "--seeds", "8", "--json"]);
    assert_eq!(o.status.code(), Some(0));
    let v = json(&o);
    let cols = v.as_array().unwrap();
    assert_eq!(cols.len(), 4);
    for c in cols {
        assert_eq!(c["seeds"], 8);
        let ise = &c["ise"];
        let (lo, mean, hi) = (
            ise["min"].as_f64().unwrap(),
            ise["mean"].as_f64().unwrap(),
            ise["max"].as_f64().unwrap(),
        );
        assert!(lo <= mean && mean <= hi);
    }
    // Larger delays cost performance on average.
    assert!(cols[3]["ise"]["mean"].as_f64().unwrap() > cols[0]["ise"]["mean"].as_f64().unwrap());
}

#[test]
fn bad_scenarios_and_flags_exit_two_naming_the_key() {
    let p = paper();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["sim", "--scenario", &p, "--set", "trigger.h=-1"],
            "trigger.h",
        ),
        (
            vec!["sim", "--scenario", &p, "--set", "experiment.dt=0.0003"],
            "experiment.dt",
        ),
        (
            vec!["sim", "--scenario", &p, "--set", "nonsense"],
            "key=value",
        ),
        (
            vec!["sim", "--scenario", &p, "--set", "trigger.typo=1"],
            "trigger.typo",
        ),
        (
            vec!["sim", "--scenario", "/nonexistent.toml"],
            "cannot read",
        ),
        (vec!["sim"], "--scenario"),
        (
            vec!["sim", "--scenario", &p, "--integrator", "euler"],
            "euler",
        ),
        (vec!["sim", "--table", "4"], "4"),
    ];
    for (args, needle) in cases {
        let o = hamnet(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
    }
}

#[test]
fn a_diverging_run_exits_one_with_a_clear_message() {
    let o = hamnet(&[
        "sim",
        "--scenario",
        &paper(),
        "--integrator",
        "grid",
        "--set",
        "controller.k=1e6",
        "--set",
        "network.delay.kind=constant",
        "--set",
        "network.delay.max=0.2",
        "--set",
        "experiment.duration=200",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("non-finite"));
}

#[test]
fn out_writes_a_run_directory() {
    let dir = std::env::temp_dir().join(format!("hamnet-sim-out-{}", std::process::id()));
    let o = hamnet(&[
        "sim",
        "--scenario",
        &paper(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0));
    assert!(dir.join("recording.mcap").exists());
    let o = hamnet(&["export", "--csv", dir.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert!(trace.starts_with("t,q,p,x2,u1,u2,H1\n"));
    assert!(trace.lines().count() > 1000);
    let packets = std::fs::read_to_string(dir.join("packets.csv")).unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(
        packets.lines().count() as u64 - 1,
        m["transmissions"].as_u64().unwrap()
    );
    assert!(dir.join("scenario.toml").exists());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_trace_delay_file_is_read_relative_to_the_scenario() {
    let dir = std::env::temp_dir().join(format!("hamnet-sim-trace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(paper(), dir.join("s.toml")).unwrap();
    std::fs::write(dir.join("delays.txt"), "# recorded\n0.05\n0.01\n").unwrap();
    let s = dir.join("s.toml");
    let run = |extra: &[&str]| {
        let mut a = vec![
            "sim",
            "--scenario",
            s.to_str().unwrap(),
            "--json",
            "--set",
            "network.delay.kind=trace",
        ];
        a.extend_from_slice(extra);
        hamnet(&a)
    };
    let o = run(&["--set", "network.delay.file=delays.txt"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = run(&["--set", "network.delay.file=missing.txt"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("network.delay.file"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_interrupted_sweep_keeps_its_finished_runs_and_resume_finishes_it_identically() {
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    let root = std::env::temp_dir().join(format!("hamnet-sweep-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (a, b) = (root.join("interrupted"), root.join("fresh"));
    let sweep = |dir: &std::path::Path, extra: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_hamnet"));
        c.args([
            "sweep",
            "--scenario",
            &paper(),
            "--set",
            "experiment.duration=200",
            "--vary",
            "trigger.sigma=0.1,0.2",
            "--seeds",
            "30",
            "--integrator",
            "grid",
            "--jobs",
            "1",
            "--quiet",
            "--out",
        ])
        .arg(dir)
        .args(extra);
        c
    };
    let mut child = sweep(&a, &[])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Interrupt once a few runs are in the journal.
    let journal = a.join("runs.jsonl");
    let started = Instant::now();
    loop {
        let lines = std::fs::read_to_string(&journal).map_or(0, |t| t.lines().count());
        if lines >= 4 {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no runs journaled"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = testkit::wait_or_kill(&mut child, Duration::from_secs(60), "sweep");
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(
        err.contains("--resume") && err.contains("runs.jsonl"),
        "{err}"
    );
    let kept = std::fs::read_to_string(&journal).unwrap().lines().count() - 1;
    assert!((3..60).contains(&kept), "{kept} runs kept");
    assert!(
        !a.join("sweep.csv").exists(),
        "an interrupted sweep writes no summary"
    );
    // Resume runs the rest; the result is the fresh sweep's, byte for byte.
    let o = testkit::output_with_watchdog(&mut sweep(&a, &["--resume"]), Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = testkit::output_with_watchdog(&mut sweep(&b, &[]), Duration::from_secs(120));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["sweep.csv", "runs.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    // Another sweep does not resume this journal.
    let o = testkit::output_with_watchdog(
        &mut sweep(&a, &["--resume", "--set", "trigger.h=0.1"]),
        Duration::from_secs(60),
    );
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(root).unwrap();
}
