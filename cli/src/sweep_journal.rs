//! The journal of a sweep: one JSON line per finished run, appended and flushed as each
//! run ends, so a sweep of any size keeps its finished runs when it is interrupted
//! (Ctrl-C, SIGTERM) and `--resume` runs only the rest.
//!
//! Format (`runs.jsonl` in the output directory): a header line
//! `{"sweep": <fingerprint>, "jobs": <n>}` — the fingerprint is the SHA-256 over every
//! job's scenario hash and the integrator, so a journal is resumed only by the sweep that
//! wrote it — then one `{"job": j, "metrics": {...}}` per finished run. A line cut by a
//! kill is ignored on resume (that run is run again).

use crate::CliError;
use hamnet::metrics::Metrics;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// File name of the journal in the sweep's output directory.
pub const JOURNAL_FILE: &str = "runs.jsonl";

#[derive(Serialize, Deserialize)]
struct Header {
    sweep: String,
    jobs: usize,
}

#[derive(Serialize, Deserialize)]
struct Line {
    job: usize,
    metrics: Metrics,
}

/// An open journal that finished runs are appended to.
pub struct Journal {
    path: PathBuf,
    file: Mutex<std::fs::File>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> CliError + '_ {
    move |e| CliError::Failed(format!("journal `{}`: {e}", path.display()))
}

impl Journal {
    /// Starts a new journal in `dir` for `jobs` runs of the sweep `fingerprint`.
    pub fn create(dir: &Path, fingerprint: &str, jobs: usize) -> Result<Self, CliError> {
        let path = dir.join(JOURNAL_FILE);
        std::fs::create_dir_all(dir).map_err(io(&path))?;
        let mut file = std::fs::File::create(&path).map_err(io(&path))?;
        let header = Header {
            sweep: fingerprint.to_string(),
            jobs,
        };
        writeln!(file, "{}", serde_json::to_string(&header).expect("json")).map_err(io(&path))?;
        Ok(Self {
            path,
            file: Mutex::new(file),
        })
    }

    /// Reopens the journal in `dir` of the same sweep; returns it with the runs it holds.
    pub fn resume(
        dir: &Path,
        fingerprint: &str,
        jobs: usize,
    ) -> Result<(Self, Vec<(usize, Metrics)>), CliError> {
        let path = dir.join(JOURNAL_FILE);
        let text = std::fs::File::open(&path).map_err(|e| {
            CliError::BadInput(format!(
                "--resume: cannot read `{}` ({e}); run the sweep without --resume first",
                path.display()
            ))
        })?;
        let mut lines = std::io::BufReader::new(text).lines();
        let header: Header = lines
            .next()
            .transpose()
            .map_err(io(&path))?
            .and_then(|l| serde_json::from_str(&l).ok())
            .ok_or_else(|| {
                CliError::BadInput(format!(
                    "--resume: `{}` has no sweep header",
                    path.display()
                ))
            })?;
        if header.sweep != fingerprint || header.jobs != jobs {
            return Err(CliError::BadInput(format!(
                "--resume: `{}` is the journal of another sweep (different scenario, values, \
                 seeds or integrator); resume with the command that wrote it",
                path.display()
            )));
        }
        let mut done = Vec::new();
        for l in lines {
            let l = l.map_err(io(&path))?;
            // A line cut by a kill does not parse: that run is run again.
            if let Ok(line) = serde_json::from_str::<Line>(&l) {
                if line.job < jobs {
                    done.push((line.job, line.metrics));
                }
            }
        }
        // Append after the last complete line (a cut one is overwritten by the next).
        let mut file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(io(&path))?;
        writeln!(file).map_err(io(&path))?;
        Ok((
            Self {
                path,
                file: Mutex::new(file),
            },
            done,
        ))
    }

    /// Appends a finished run and flushes it to the OS.
    pub fn record(&self, job: usize, metrics: &Metrics) -> Result<(), CliError> {
        let line = serde_json::to_string(&Line {
            job,
            metrics: metrics.clone(),
        })
        .expect("json");
        let mut f = self.file.lock().expect("lock");
        writeln!(f, "{line}").map_err(io(&self.path))
    }

    /// Where the journal is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Set by SIGINT/SIGTERM while a sweep runs: the workers take no new run.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);
/// The signal that interrupted the sweep.
static SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Async-signal-safe: two atomic stores.
    SIGNAL.store(sig, Ordering::SeqCst);
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Catches SIGINT and SIGTERM for the rest of the sweep (the process ends with it).
pub fn catch_interrupts() {
    INTERRUPTED.store(false, Ordering::SeqCst);
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: installs a handler that only stores to atomics (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
}

/// The signal that interrupted the sweep, if one did.
pub fn interrupted() -> Option<i32> {
    INTERRUPTED
        .load(Ordering::SeqCst)
        .then(|| SIGNAL.load(Ordering::SeqCst))
}
