//! Cleaning up after a run: iceoryx2 resources of dead nodes, the run's files in
//! /dev/shm, and processes — always by the pids that were started, never by searching
//! command lines.

use crate::names::{file_prefix, run_config};
use crate::run_id::RunId;
use iceoryx2::prelude::*;
use std::time::Duration;

type Ipc = ipc::Service;

/// How long a sweep waits for another process (or thread) that is removing the same
/// dead node: a joining process must not create its ports beside a half-removed node.
const STALE_CLEANUP_PATIENCE: Duration = Duration::from_millis(500);

/// Removes the iceoryx2 resources of dead nodes of this run (a previous run that was
/// killed), waiting up to [`STALE_CLEANUP_PATIENCE`] for one that someone else is
/// removing. Returns how many dead nodes are gone afterwards. (iceoryx2's own sweeps on
/// node creation, service open and node drop are off: `names::run_config`.)
pub fn clean_stale_resources(run: &RunId) -> usize {
    let config = run_config(run);
    let mut cleaned = 0;
    let _ = Node::<Ipc>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            if view
                .blocking_remove_stale_resources(STALE_CLEANUP_PATIENCE)
                .is_ok()
            {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Removes the files a finished (or dead) run left in /dev/shm: iceoryx2 keeps a small
/// management segment per config prefix after the last node is gone, and the run's
/// iceoryx2 root ([`crate::names::run_root`]) keeps its (empty) directories. Only call
/// this when no process of the run is alive.
pub fn remove_run_files(run: &RunId) -> usize {
    remove_files_but(run, |_| false)
}

/// Cleans the run's stale resources, then removes its files in /dev/shm except those
/// `keep` names. Returns how many were removed.
fn remove_files_but(run: &RunId, keep: impl Fn(&std::path::Path) -> bool) -> usize {
    clean_stale_resources(run);
    let prefix = file_prefix(run);
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .filter(|e| !keep(&e.path()))
        .filter(|e| {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                remove_empty_tree(&e.path())
            } else {
                std::fs::remove_file(e.path()).is_ok()
            }
        })
        .count()
}

/// Removes `dir` and the directories in it, bottom up, if no file is left in any of
/// them; true when `dir` is gone. Only `rmdir`, never a file: a process of the run that
/// went on without the /dev/shm lock (after [`SHM_LOCK_PATIENCE`]) and is creating its
/// node's files meanwhile keeps them, and its directory (rmdir refuses a directory that
/// is not empty).
fn remove_empty_tree(dir: &std::path::Path) -> bool {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                remove_empty_tree(&e.path());
            }
        }
    }
    std::fs::remove_dir(dir).is_ok()
}

/// An exclusive advisory lock (flock) on /dev/shm itself, held while a process creates its
/// node and while a leaving process decides whether it was the run's last: a process that
/// joins a run at the moment the last one leaves either registers its node first (and the
/// leaver sees it) or finds the run's files gone and creates them afresh. Taken without
/// blocking, retried until [`SHM_LOCK_PATIENCE`]: a lock someone else holds for ever costs
/// a node creation that long and makes a leaver keep the run's files, never a hang.
pub(crate) struct ShmLock {
    /// Held open while locked; closing it releases the lock.
    dir: Option<std::fs::File>,
}

/// How long a process tries for the /dev/shm lock before going on without it.
pub const SHM_LOCK_PATIENCE: Duration = Duration::from_secs(1);

impl ShmLock {
    /// Tries for the lock until [`SHM_LOCK_PATIENCE`]; [`ShmLock::held`] says whether it got it.
    pub(crate) fn acquire() -> Self {
        use std::os::fd::AsRawFd;
        let Ok(file) = std::fs::File::open("/dev/shm") else {
            return Self { dir: None };
        };
        let started = std::time::Instant::now();
        loop {
            // SAFETY: flock on a descriptor this value owns; released when it is closed.
            let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
            if rc == 0 {
                return Self { dir: Some(file) };
            }
            let busy = std::io::Error::last_os_error().raw_os_error() == Some(libc::EWOULDBLOCK);
            if !busy || started.elapsed() >= SHM_LOCK_PATIENCE {
                return Self { dir: None };
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Whether the lock is held.
    pub(crate) fn held(&self) -> bool {
        self.dir.is_some()
    }
}

/// Called by a process after its node is gone: when no other node of the run is alive,
/// removes the run's files (iceoryx2's management segment, which outlives the last node),
/// so that a run started by hand leaves /dev/shm as it found it. A refusal's tombstone
/// younger than its window is kept (late joiners read it). Removes nothing when the lock
/// or the node listing is not to be had. Returns the files removed.
pub fn leave_run(run: &RunId) -> usize {
    let lock = ShmLock::acquire();
    if !lock.held() {
        return 0;
    }
    let config = run_config(run);
    let mut others = 0;
    let listed = Node::<Ipc>::list(&config, |state| {
        // Alive, inaccessible or undefined: not ours to remove.
        if !matches!(state, NodeState::Dead(_)) {
            others += 1;
        }
        CallbackProgression::Continue
    });
    if listed.is_err() || others > 0 {
        return 0;
    }
    let tombstone = crate::session::tombstone_path(run);
    let fresh_tombstone = std::fs::metadata(&tombstone)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|age| age < crate::session::TOMBSTONE_WINDOW);
    remove_files_but(run, |path| fresh_tombstone && path == tombstone)
}

/// Files of a run still in /dev/shm (tests assert this is empty after a run).
pub fn leftover_files(run: &RunId) -> Vec<String> {
    let prefix = file_prefix(run);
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

/// Whether a process with this pid exists (a zombie counts until reaped).
pub fn pid_alive(pid: u32) -> bool {
    // SAFETY: kill with signal 0 only checks whether the process exists.
    let rc = unsafe { libc::kill(pid as libc::pid_t, 0) };
    rc == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// Sends SIGKILL to each of `pids` (processes this caller started), waits until they are
/// gone (at most `within`), then removes the run's files. The last resort of a
/// supervisor or a test after a failure.
pub fn kill_and_clean(run: &RunId, pids: &[u32], within: Duration) {
    for &pid in pids {
        if pid > 1 {
            // SAFETY: SIGKILL to a process the caller started.
            unsafe {
                libc::kill(pid as libc::pid_t, libc::SIGKILL);
            }
        }
    }
    let started = std::time::Instant::now();
    while pids.iter().any(|p| pid_alive(*p)) && started.elapsed() < within {
        std::thread::sleep(Duration::from_millis(5));
    }
    remove_run_files(run);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_finished_runs_cleanup_removes_its_iceoryx2_root_with_the_directories_in_it() {
        let run = RunId::new(&format!("cleanup-root-{}", std::process::id())).unwrap();
        let root = crate::names::run_root(&run);
        std::fs::create_dir_all(root.join("services")).unwrap();
        std::fs::create_dir_all(root.join("nodes/0123")).unwrap();
        assert_eq!(leftover_files(&run).len(), 1);
        assert_eq!(remove_run_files(&run), 1);
        assert!(!root.exists());
        assert!(leftover_files(&run).is_empty());
    }

    #[test]
    fn a_root_that_still_holds_a_file_is_kept_with_the_file() {
        let run = RunId::new(&format!("cleanup-kept-{}", std::process::id())).unwrap();
        let root = crate::names::run_root(&run);
        std::fs::create_dir_all(root.join("nodes/4567")).unwrap();
        std::fs::create_dir_all(root.join("services")).unwrap();
        let live = root.join("nodes/4567/details");
        std::fs::write(&live, "a live node's").unwrap();
        assert_eq!(remove_run_files(&run), 0);
        assert!(live.exists(), "a file under the root was removed");
        assert!(!root.join("services").exists(), "an empty directory stayed");
        std::fs::remove_dir_all(&root).unwrap();
        assert!(leftover_files(&run).is_empty());
    }
}
