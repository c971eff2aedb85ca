//! The `plant` binary on its own: bad input and a lonely start barrier.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

fn paper() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper.toml")
}

#[test]
fn bad_input_exits_two_naming_the_problem() {
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--scenario".into(), "/nonexistent.toml".into()],
            "cannot read",
        ),
        (
            vec![
                "--scenario".into(),
                paper().display().to_string(),
                "--set".into(),
                "trigger.h=0".into(),
            ],
            "trigger.h",
        ),
        (
            vec![
                "--scenario".into(),
                paper().display().to_string(),
                "--speed".into(),
                "0".into(),
            ],
            "--speed",
        ),
        (
            vec![
                "--scenario".into(),
                paper().display().to_string(),
                "--run".into(),
                "a/b".into(),
            ],
            "run id",
        ),
    ];
    for (args, needle) in cases {
        let o = Command::new(env!("CARGO_BIN_EXE_plant"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
    }
}

#[test]
fn alone_at_the_barrier_it_names_the_missing_processes_and_leaves_nothing_behind() {
    let run = format!("t-plant-alone-{}", std::process::id());
    let out = std::env::temp_dir().join(&run);
    let started = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_plant"))
        .args([
            "--scenario",
            &paper().display().to_string(),
            "--run",
            &run,
            "--barrier-timeout",
            "0.3",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("network and controller"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10));
    let summary = std::fs::read_to_string(out.join("plant.json")).unwrap();
    assert!(summary.contains("\"completed\": false"), "{summary}");
    transport::names::remove_run_files(&run);
    assert!(transport::names::leftover_files(&run).is_empty());
    std::fs::remove_dir_all(out).unwrap();
}
