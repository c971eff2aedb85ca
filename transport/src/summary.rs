//! What each process leaves in the run directory: a CSV trace (written as it goes, flushed
//! every sampling period and on every exit path) and a JSON summary at the end.
//!
//! Files (documented in README): `plant.csv` (tick,t,q/x1…,u1,H1), `controller.csv`
//! (tick,t,x2…,u2…), `network.csv` (one row per transmitted packet), and
//! `<role>.json` ([`ProcessSummary`]). Floats are written with Rust's shortest
//! round-trip formatting, so a CSV value parses back to the identical f64.

use crate::cpu_latency::CpuLatencyState;
use crate::error::RunError;
use crate::role::{Mode, Role};
use crate::stats::{CycleStats, Percentiles};
use hamnet::link::LinkStats;
use serde::{Deserialize, Serialize};
use std::io::{BufWriter, Write};
use std::path::Path;

/// Rows per batch handed to the writer thread.
pub const BATCH_ROWS: usize = 256;

/// Messages (batches, flushes) that may wait for the writer thread.
pub const WRITER_BACKLOG: usize = 4;

/// Where the writer thread puts rows.
enum Sink {
    Csv(BufWriter<std::fs::File>),
    Rows(hamnet_io::rows::RowWriter),
}

/// What the realtime loop hands to the writer thread.
enum WriterMsg {
    /// Rows of equal width, flattened.
    Rows(Vec<f64>, usize),
    Raw(String),
    Flush,
    /// Flush, then say so on the channel (a caller that waits for the rows on disk).
    FlushAck(std::sync::mpsc::SyncSender<()>),
    /// Replace a small side file (e.g. the plant's live status).
    SideFile(std::path::PathBuf, String),
    /// From now on run under SCHED_IDLE (a realtime loop's writer).
    Background,
}

/// A CSV file written row by row. Formatting and file IO happen on a writer thread, so a
/// realtime loop only hands over its numbers (measured: synchronous flushes at every
/// sampling instant stalled the plant for ~1 ms, several periods at speed 4). The file
/// is complete once [`CsvWriter::close`] returns (or the writer is dropped).
pub struct CsvWriter {
    /// Rows collected here and handed over in batches: one wake-up of the writer thread
    /// per batch, not per tick.
    pending: Vec<f64>,
    width: usize,
    tx: Option<std::sync::mpsc::SyncSender<WriterMsg>>,
    thread: Option<std::thread::JoinHandle<Result<(), RunError>>>,
    path: std::path::PathBuf,
    /// Realtime: never wait for the writer; what it cannot take yet waits here (it grows
    /// only while the writer is starved of CPU, by the rows of that time).
    never_block: bool,
    backlog: std::collections::VecDeque<WriterMsg>,
}

/// A realtime loop's writer thread must never take a core from the loop: it runs under
/// SCHED_IDLE (also when the process itself runs under SCHED_FIFO, which threads inherit).
/// A lock-step loop's writer keeps the normal policy: the loop waits for its rows every
/// sampling period, and under SCHED_IDLE that wait lasted as long as any other thread of
/// the machine (the launcher's reference, the peer processes) kept both cores busy.
fn background_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: changes the scheduling policy of the calling thread only (pid 0).
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_IDLE, &param);
    }
}

fn write_row(out: &mut BufWriter<std::fs::File>, values: &[f64]) -> std::io::Result<()> {
    let mut buf = ryu::Buffer::new();
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        out.write_all(buf.format(*v).as_bytes())?;
    }
    out.write_all(b"\n")
}

impl CsvWriter {
    /// A CSV file with this header (numbers in shortest round-trip form).
    pub fn create(path: &Path, header: &[String]) -> Result<Self, RunError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|e| RunError::Io(format!("cannot create `{}`: {e}", dir.display())))?;
        }
        let f = std::fs::File::create(path)
            .map_err(|e| RunError::Io(format!("cannot create `{}`: {e}", path.display())))?;
        let mut out = BufWriter::with_capacity(1 << 16, f);
        writeln!(out, "{}", header.join(","))
            .map_err(|e| RunError::Io(format!("{}: {e}", path.display())))?;
        Self::start(path, header, Sink::Csv(out))
    }

    /// A row file (`hamnet_io::rows`: binary f64 rows, no formatting) with these columns:
    /// the per-tick traces, which the launcher merges into the run's recording.
    pub fn binary(path: &Path, header: &[String]) -> Result<Self, RunError> {
        let w = hamnet_io::rows::RowWriter::create(path, header)
            .map_err(|e| RunError::Io(e.to_string()))?;
        Self::start(path, header, Sink::Rows(w))
    }

    fn start(path: &Path, header: &[String], mut sink: Sink) -> Result<Self, RunError> {
        // Bounded: when the writer falls behind, the loop waits for it instead of piling
        // rows up in memory (a SIGKILL then loses at most this backlog and what the
        // writer holds, and memory stays flat for runs of any length).
        let (tx, rx) = std::sync::mpsc::sync_channel::<WriterMsg>(WRITER_BACKLOG);
        let p = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("trace-writer".into())
            .spawn(move || {
                let err = |e: std::io::Error| RunError::Io(format!("{}: {e}", p.display()));
                let rows_err = |e: hamnet_io::rows::RowFileError| RunError::Io(e.to_string());
                for msg in rx {
                    match (msg, &mut sink) {
                        (WriterMsg::Rows(v, width), Sink::Csv(out)) => {
                            for r in v.chunks(width.max(1)) {
                                write_row(out, r).map_err(err)?;
                            }
                        }
                        (WriterMsg::Rows(v, _), Sink::Rows(w)) => w.rows(&v).map_err(rows_err)?,
                        (WriterMsg::Raw(s), Sink::Csv(out)) => writeln!(out, "{s}").map_err(err)?,
                        (WriterMsg::Raw(_), Sink::Rows(_)) => {
                            return Err(RunError::Io(format!(
                                "{}: text rows in a binary row file",
                                p.display()
                            )))
                        }
                        (WriterMsg::Flush, Sink::Csv(out)) => out.flush().map_err(err)?,
                        (WriterMsg::Flush, Sink::Rows(w)) => w.flush().map_err(rows_err)?,
                        (WriterMsg::FlushAck(done), sink) => {
                            match sink {
                                Sink::Csv(out) => out.flush().map_err(err)?,
                                Sink::Rows(w) => w.flush().map_err(rows_err)?,
                            }
                            let _ = done.send(());
                        }
                        (WriterMsg::SideFile(path, text), _) => {
                            let _ = std::fs::write(path, text);
                        }
                        (WriterMsg::Background, _) => background_priority(),
                    }
                }
                match &mut sink {
                    Sink::Csv(out) => out.flush().map_err(err),
                    Sink::Rows(w) => w.flush().map_err(rows_err),
                }
            })
            .map_err(|e| RunError::Io(format!("cannot start the trace writer: {e}")))?;
        Ok(Self {
            pending: Vec::new(),
            width: header.len(),
            tx: Some(tx),
            thread: Some(thread),
            path: path.to_path_buf(),
            never_block: false,
            backlog: Default::default(),
        })
    }

    /// The writer policy of a run's mode: a realtime loop never waits for the writer
    /// ([`CsvWriter::never_block`]); a lock-step one does when the writer falls behind
    /// (bounded backlog).
    pub fn for_mode(self, mode: Mode) -> Self {
        match mode {
            Mode::Realtime => self.never_block(),
            Mode::Lockstep => self,
        }
    }

    /// Never make the caller wait for the writer thread (a realtime loop must not block
    /// on file IO): messages it cannot take yet are kept and handed over later.
    pub fn never_block(mut self) -> Self {
        self.never_block = true;
        // The first message of an empty channel: it cannot be full.
        if let Some(tx) = &self.tx {
            let _ = tx.try_send(WriterMsg::Background);
        }
        self
    }

    /// Hands a message to the writer thread; when the thread has stopped (a write
    /// failed, e.g. no space left on the device), its own error, naming the file.
    fn send(&mut self, m: WriterMsg) -> Result<(), RunError> {
        if self.never_block {
            use std::sync::mpsc::TrySendError;
            self.backlog.push_back(m);
            while let Some(next) = self.backlog.pop_front() {
                match self.tx.as_ref().map(|tx| tx.try_send(next)) {
                    Some(Ok(())) => {}
                    Some(Err(TrySendError::Full(back))) => {
                        self.backlog.push_front(back);
                        return Ok(());
                    }
                    _ => return self.stopped(),
                }
            }
            return Ok(());
        }
        if self.tx.as_ref().is_some_and(|tx| tx.send(m).is_ok()) {
            return Ok(());
        }
        self.stopped()
    }

    /// The writer thread has stopped: its own error, or that it stopped.
    fn stopped(&mut self) -> Result<(), RunError> {
        self.tx = None;
        let stopped = RunError::Io(format!("{}: the trace writer stopped", self.path.display()));
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => Err(e),
            _ => Err(stopped),
        }
    }

    /// Queues one row of numbers (shortest round-trip formatting); rows are handed to
    /// the writer thread in batches of [`BATCH_ROWS`].
    pub fn row(&mut self, values: &[f64]) -> Result<(), RunError> {
        if values.len() != self.width {
            return Err(RunError::Io(format!(
                "{}: a row of {} values for {} columns",
                self.path.display(),
                values.len(),
                self.width
            )));
        }
        self.pending.extend_from_slice(values);
        if self.pending.len() >= BATCH_ROWS * self.width {
            self.ship()?;
        }
        Ok(())
    }

    fn ship(&mut self) -> Result<(), RunError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let rows = std::mem::replace(
            &mut self.pending,
            Vec::with_capacity(BATCH_ROWS * self.width),
        );
        self.send(WriterMsg::Rows(rows, self.width))
    }

    /// Queues a row of already formatted fields.
    pub fn raw(&mut self, fields: &[String]) -> Result<(), RunError> {
        self.ship()?;
        self.send(WriterMsg::Raw(fields.join(",")))
    }

    /// Hands over what is pending and asks the writer thread to flush (does not wait).
    pub fn flush(&mut self) -> Result<(), RunError> {
        self.ship()?;
        self.send(WriterMsg::Flush)
    }

    /// Hands over what is pending and waits until the writer thread has written it to
    /// the OS: afterwards a SIGKILL loses none of it. For lock-step runs, where waiting
    /// costs no deadline (a round trip per sampling period).
    pub fn flush_and_wait(&mut self) -> Result<(), RunError> {
        self.ship()?;
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        self.send(WriterMsg::FlushAck(tx))?;
        rx.recv()
            .map_err(|_| RunError::Io(format!("{}: the trace writer stopped", self.path.display())))
    }

    /// Has the writer thread replace a small side file.
    pub fn side_file(&mut self, path: &Path, text: String) -> Result<(), RunError> {
        self.send(WriterMsg::SideFile(path.to_path_buf(), text))
    }

    /// Writes everything queued and closes the file.
    pub fn close(&mut self) -> Result<(), RunError> {
        if self.tx.is_some() {
            self.ship()?;
            self.never_block = false;
            while let Some(m) = self.backlog.pop_front() {
                self.send(m)?;
            }
        }
        self.tx = None;
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| {
                RunError::Io(format!(
                    "{}: the trace writer panicked",
                    self.path.display()
                ))
            })?,
            None => Ok(()),
        }
    }
}

impl Drop for CsvWriter {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

/// This process's peak resident memory (VmHWM of /proc/self/status, KiB).
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// The plant's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantFigures {
    /// ISE = ∫₀ᵀ s(t)² dt of the run's metric signal s.
    pub ise: f64,
    /// IAE = ∫₀ᵀ |s(t)| dt.
    pub iae: f64,
    /// ITAE = ∫₀ᵀ t·|s(t)| dt.
    pub itae: f64,
    /// Plant state x1 at the last tick.
    pub final_x1: Vec<f64>,
    /// Plant energy H1(x1) at the last tick.
    pub final_h1: f64,
}

/// The network's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkFigures {
    /// The link's counters: samples offered, transmissions, deliveries, stale drops.
    pub link: LinkStats,
    /// Realtime: actual − requested delivery time, over the packets whose requested time
    /// was after the network received their sample.
    pub delivery_error: Percentiles,
    /// Realtime: packets due before the network even had their sample (τ below the IPC
    /// latency, e.g. the undelayed first packet); delivered at once, not in the statistic.
    pub due_before_reception: u64,
    /// One-way IPC latency plant → network (publication to reception).
    pub ipc_sample_latency: Percentiles,
    /// The actuation channel's counters, when the actuation is networked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuation: Option<LinkStats>,
}

/// The controller's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerFigures {
    /// Controller state x2 at the last tick.
    pub final_x2: Vec<f64>,
    /// One-way IPC latency network → controller.
    pub ipc_delivery_latency: Percentiles,
    /// One-way latency plant → network → controller minus the injected delay.
    pub sample_to_controller_excess: Percentiles,
}

/// `<role>.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessSummary {
    /// The role's name (plant, network or controller).
    pub role: String,
    /// Pid of the process.
    pub pid: u32,
    /// The run id.
    pub run_id: crate::run_id::RunId,
    /// Lock-step or realtime.
    pub mode: Mode,
    /// SHA-256 of the canonical scenario.
    pub scenario_hash: hamnet::ScenarioHash,
    /// Whether the process reached the end of the run.
    pub completed: bool,
    /// Last grid tick reached.
    pub ticks: u64,
    /// Why the process stopped early, when it did.
    pub error: Option<String>,
    /// Realtime: timing of the periodic loop (plant and controller; None in lock-step).
    pub timing: Option<CycleStats>,
    /// Whether the CPU wake-up latency request was in force (see `cpu_latency`).
    pub cpu_latency: CpuLatencyState,
    /// Wall time from joining the run to the end of the role's loop, s.
    pub wall_time_s: f64,
    /// Peak resident memory of the process (VmHWM, KiB), when the OS tells.
    #[serde(default)]
    pub peak_rss_kb: Option<u64>,
    /// The plant's figures (plant only).
    pub plant: Option<PlantFigures>,
    /// The network's figures (network only).
    pub network: Option<NetworkFigures>,
    /// The controller's figures (controller only).
    pub controller: Option<ControllerFigures>,
}

impl ProcessSummary {
    /// An empty summary of `role` in the run `spec`: not completed, no figures yet.
    pub fn new(role: Role, spec: &crate::session::RunSpec) -> Self {
        Self {
            role: role.name().into(),
            pid: std::process::id(),
            run_id: spec.run_id.clone(),
            mode: spec.mode,
            scenario_hash: spec.scenario_hash,
            completed: false,
            ticks: 0,
            error: None,
            timing: None,
            cpu_latency: CpuLatencyState::Declined,
            wall_time_s: 0.0,
            peak_rss_kb: None,
            plant: None,
            network: None,
            controller: None,
        }
    }

    /// Writes `<role>.json` into `dir` (created if missing).
    pub fn write(&self, dir: &Path) -> Result<(), RunError> {
        std::fs::create_dir_all(dir).map_err(|e| RunError::Io(e.to_string()))?;
        let path = dir.join(format!("{}.json", self.role));
        std::fs::write(
            &path,
            serde_json::to_string_pretty(self).expect("summary serialises"),
        )
        .map_err(|e| RunError::Io(format!("cannot write `{}`: {e}", path.display())))
    }
}
