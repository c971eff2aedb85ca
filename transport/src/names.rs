//! Service names under a per-run prefix (`hamnet/<run-id>/…`) and the iceoryx2 config of a
//! run (its own file prefix, so one run's shared memory can be found and cleaned).

use crate::role::Role;
use iceoryx2::prelude::*;

/// Why a run id is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id `{0}` must be 1–40 characters of [A-Za-z0-9_-]")]
pub struct BadRunId(pub String);

/// Checks a run id: it becomes part of service names and of file names in /dev/shm.
pub fn validate_run_id(id: &str) -> Result<(), BadRunId> {
    let ok = !id.is_empty()
        && id.len() <= 40
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(BadRunId(id.to_string()))
    }
}

/// The file prefix of a run's iceoryx2 resources (in /dev/shm and iceoryx2's directory).
pub fn file_prefix(run_id: &str) -> String {
    format!("iox2_hamnet_{run_id}_")
}

/// The iceoryx2 configuration of a run.
pub fn run_config(run_id: &str) -> Config {
    let mut config = Config::default();
    config.global.prefix = FileName::new(file_prefix(run_id).as_bytes())
        .expect("a validated run id makes a file name");
    config
}

/// Names of the services of a run.
#[derive(Debug, Clone)]
pub struct Names {
    run_id: String,
}

impl Names {
    pub fn new(run_id: &str) -> Self {
        Self {
            run_id: run_id.to_string(),
        }
    }
    fn name(&self, leaf: &str) -> String {
        format!("hamnet/{}/{leaf}", self.run_id)
    }
    pub fn hello(&self) -> String {
        self.name("hello")
    }
    pub fn control(&self) -> String {
        self.name("control")
    }
    pub fn samples(&self) -> String {
        self.name("samples")
    }
    pub fn net(&self) -> String {
        self.name("net")
    }
    pub fn outputs(&self) -> String {
        self.name("outputs")
    }
    pub fn wake(&self, role: Role) -> String {
        self.name(&format!("wake/{}", role.name()))
    }
}

/// Removes the files a finished (or dead) run left in /dev/shm: iceoryx2 keeps a small
/// management segment per config prefix after the last node is gone. Only call this when
/// no process of the run is alive.
pub fn remove_run_files(run_id: &str) -> usize {
    crate::session::clean_stale_resources(run_id);
    let prefix = file_prefix(run_id);
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// Kills every process started with `--run <run_id>` (found in /proc) and removes the
/// run's files from /dev/shm: the last resort of a supervisor or a test after a failure.
pub fn kill_run(run_id: &str) {
    let needle = format!("\0--run\0{run_id}\0");
    let me = std::process::id();
    if let Ok(entries) = std::fs::read_dir("/proc") {
        for e in entries.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
                continue;
            };
            let cmd = format!("\0{}", String::from_utf8_lossy(&cmd));
            if pid != me && cmd.contains(&needle) {
                // SAFETY: SIGKILL to a process of this run.
                unsafe {
                    libc::kill(pid as libc::pid_t, libc::SIGKILL);
                }
            }
        }
    }
    std::thread::sleep(std::time::Duration::from_millis(20));
    remove_run_files(run_id);
}

/// Files of a run still in /dev/shm (tests assert this is empty after a run).
pub fn leftover_files(run_id: &str) -> Vec<String> {
    let prefix = file_prefix(run_id);
    std::fs::read_dir("/dev/shm")
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_restricted_to_file_name_characters() {
        assert!(validate_run_id("demo").is_ok());
        assert!(validate_run_id("t-1_x").is_ok());
        assert!(validate_run_id("").is_err());
        assert!(validate_run_id("a/b").is_err());
        assert!(validate_run_id(&"x".repeat(41)).is_err());
    }

    #[test]
    fn services_live_under_the_run_prefix() {
        let n = Names::new("r1");
        assert_eq!(n.samples(), "hamnet/r1/samples");
        assert_eq!(n.wake(Role::Plant), "hamnet/r1/wake/plant");
        assert!(run_config("r1")
            .global
            .prefix
            .as_str()
            .starts_with("iox2_hamnet_r1_"));
    }
}
