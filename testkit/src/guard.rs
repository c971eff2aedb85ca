//! Cleans up after a test even when it fails: kills the processes the test started (and
//! those a launcher it started recorded in its `pids.json`), then removes the run's files
//! from /dev/shm. By pid only: nothing is found by matching command lines.

use std::path::{Path, PathBuf};
use std::time::Duration;
use transport::RunId;

/// Kills what a test started, by pid, and removes its run's files, on drop.
#[derive(Debug)]
pub struct RunGuard {
    run: RunId,
    pids: std::sync::Mutex<Vec<u32>>,
    pid_files: Vec<PathBuf>,
}

impl RunGuard {
    /// A guard for the run `run` (panics on an invalid id: tests make their own ids).
    pub fn new(run: &str) -> Self {
        Self {
            run: RunId::new(run).expect("a valid test run id"),
            pids: std::sync::Mutex::new(Vec::new()),
            pid_files: Vec::new(),
        }
    }

    /// The guarded run's id.
    pub fn run(&self) -> &RunId {
        &self.run
    }

    /// Also kill this process (one the test started).
    pub fn track(&self, pid: u32) {
        self.pids.lock().expect("not poisoned").push(pid);
    }

    /// Also kill the processes listed in this run directory's `pids.json` (written by
    /// `hamnet launch` once it has started them).
    pub fn with_launch_dir(mut self, dir: &Path) -> Self {
        self.pid_files.push(dir.join("pids.json"));
        self
    }

    fn launched_pids(&self) -> Vec<u32> {
        self.pid_files
            .iter()
            .filter_map(|f| std::fs::read_to_string(f).ok())
            .filter_map(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .flat_map(|v| {
                v.as_object()
                    .map(|o| o.values().filter_map(|p| p.as_u64()).collect::<Vec<_>>())
                    .unwrap_or_default()
            })
            .map(|p| p as u32)
            .collect()
    }
}

impl Drop for RunGuard {
    fn drop(&mut self) {
        let mut pids = std::mem::take(&mut *self.pids.lock().unwrap_or_else(|e| e.into_inner()));
        pids.extend(self.launched_pids());
        transport::cleanup::kill_and_clean(&self.run, &pids, Duration::from_secs(2));
    }
}
