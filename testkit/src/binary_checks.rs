//! Checks every process binary must pass on its own, shared by the `tests/` of `plant`,
//! `network` and `controller` (each calls them with its own binary).

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use transport::{Role, RunId};

/// Bad input exits with status 2 and a message naming the problem.
pub fn bad_input_exits_two(bin: &Path, scenario: &Path) {
    let paper = scenario.display().to_string();
    let cases: [(&[&str], &str); 4] = [
        (&["--scenario", "/nonexistent.toml"], "cannot read"),
        (&["--scenario", &paper, "--set", "trigger.h=0"], "trigger.h"),
        (&["--scenario", &paper, "--speed", "0"], "--speed"),
        (&["--scenario", &paper, "--run", "a/b"], "run id"),
    ];
    for (args, needle) in cases {
        let o = Command::new(bin)
            .args(args)
            .output()
            .expect("the binary runs");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
    }
}

/// Alone at the start barrier the process gives up after its timeout, names the two
/// missing roles, writes a summary saying it did not complete, and leaves nothing in
/// /dev/shm.
pub fn alone_at_the_barrier_names_the_missing(bin: &Path, scenario: &Path, role: Role) {
    let run = RunId::new(&format!("t-{}-alone-{}", role.name(), std::process::id()))
        .expect("a valid run id");
    let out = std::env::temp_dir().join(&run);
    let started = Instant::now();
    let o = Command::new(bin)
        .arg("--scenario")
        .arg(scenario)
        .args(["--run", run.as_str(), "--barrier-timeout", "0.3", "--out"])
        .arg(&out)
        .output()
        .expect("the binary runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let missing: Vec<&str> = Role::ALL
        .iter()
        .filter(|r| **r != role)
        .map(|r| r.name())
        .collect();
    assert!(err.contains(&missing.join(" and ")), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10));
    let summary =
        std::fs::read_to_string(out.join(format!("{}.json", role.name()))).expect("summary");
    assert!(summary.contains("\"completed\": false"), "{summary}");
    transport::cleanup::remove_run_files(&run);
    assert!(transport::cleanup::leftover_files(&run).is_empty());
    std::fs::remove_dir_all(out).expect("scratch directory");
}

/// Told to stop with a process that is not its parent (`--stop-with`: its parent is gone
/// already), the process stops at once by SIGTERM instead of waiting at the barrier for
/// peers that will never come, and leaves nothing in /dev/shm.
pub fn stops_at_once_when_the_process_to_stop_with_is_not_its_parent(
    bin: &Path,
    scenario: &Path,
    role: Role,
) {
    use std::os::unix::process::ExitStatusExt;
    let run = RunId::new(&format!("t-{}-orphan-{}", role.name(), std::process::id()))
        .expect("a valid run id");
    let out = std::env::temp_dir().join(&run);
    // pid 1 is never this test's child's parent: this test is.
    let mut child = Command::new(bin)
        .arg("--scenario")
        .arg(scenario)
        .args([
            "--run",
            run.as_str(),
            "--barrier-timeout",
            "30",
            "--stop-with",
            "1",
        ])
        .arg("--out")
        .arg(&out)
        .spawn()
        .expect("the binary runs");
    let status = crate::watchdog::wait_or_kill(
        &mut child,
        Duration::from_secs(10),
        &format!(
            "the {} whose parent is not the one to stop with",
            role.name()
        ),
    );
    assert_eq!(status.signal(), Some(libc::SIGTERM), "{status:?}");
    transport::cleanup::remove_run_files(&run);
    assert!(transport::cleanup::leftover_files(&run).is_empty());
    let _ = std::fs::remove_dir_all(out);
}
