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

/// Where rows end up.
enum Sink {
    Csv(BufWriter<std::fs::File>),
    Rows(hamnet_io::rows::RowWriter),
}

/// What the loop hands to the sink (directly in lock-step, through the writer thread in
/// realtime).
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

impl Sink {
    /// Does what one message asks.
    fn handle(&mut self, msg: WriterMsg, path: &Path) -> Result<(), RunError> {
        let err = |e: std::io::Error| RunError::Io(format!("{}: {e}", path.display()));
        match (msg, self) {
            (WriterMsg::Rows(v, width), sink) => sink.rows(&v, width, path)?,
            (WriterMsg::Raw(s), Sink::Csv(out)) => writeln!(out, "{s}").map_err(err)?,
            (WriterMsg::Raw(_), Sink::Rows(_)) => {
                return Err(RunError::Io(format!(
                    "{}: text rows in a binary row file",
                    path.display()
                )))
            }
            (WriterMsg::Flush, sink) => sink.flush(path)?,
            (WriterMsg::FlushAck(done), sink) => {
                sink.flush(path)?;
                let _ = done.send(());
            }
            (WriterMsg::SideFile(path, text), _) => {
                let _ = std::fs::write(path, text);
            }
            (WriterMsg::Background, _) => background_priority(),
        }
        Ok(())
    }

    /// Writes rows of `width` values (flattened).
    fn rows(&mut self, values: &[f64], width: usize, path: &Path) -> Result<(), RunError> {
        match self {
            Sink::Csv(out) => {
                for r in values.chunks(width.max(1)) {
                    write_row(out, r)
                        .map_err(|e| RunError::Io(format!("{}: {e}", path.display())))?;
                }
                Ok(())
            }
            Sink::Rows(w) => w.rows(values).map_err(|e| RunError::Io(e.to_string())),
        }
    }

    /// Hands what is buffered to the OS.
    fn flush(&mut self, path: &Path) -> Result<(), RunError> {
        match self {
            Sink::Csv(out) => out
                .flush()
                .map_err(|e| RunError::Io(format!("{}: {e}", path.display()))),
            Sink::Rows(w) => w.flush().map_err(|e| RunError::Io(e.to_string())),
        }
    }
}

/// Who writes: the loop itself, or a writer thread.
enum Target {
    /// Lock-step: the loop writes its rows itself. Waiting costs no deadline there, and
    /// handing rows to a thread cost two context switches per sampling period for each
    /// process (measured: the largest share of a lock-step run's kernel time).
    Inline(Sink),
    /// Realtime: a writer thread does the formatting and file IO.
    Thread {
        tx: Option<std::sync::mpsc::SyncSender<WriterMsg>>,
        thread: Option<std::thread::JoinHandle<Result<(), RunError>>>,
        /// Never wait for the writer; what it cannot take yet waits here (it grows only
        /// while the writer is starved of CPU, by the rows of that time).
        never_block: bool,
        backlog: std::collections::VecDeque<WriterMsg>,
    },
    /// Closed (or the sink failed).
    Closed,
}

/// A trace file written row by row: CSV text or a binary row file. In lock-step the
/// loop writes it itself; in realtime ([`CsvWriter::for_mode`]) formatting and file IO
/// happen on a writer thread, so a realtime loop only hands over its numbers (measured:
/// synchronous flushes at every sampling instant stalled the plant for ~1 ms, several
/// periods at speed 4). The file is complete once [`CsvWriter::close`] returns (or the
/// writer is dropped).
pub struct CsvWriter {
    /// Rows collected here and handed over in batches: one wake-up of the writer thread
    /// per batch, not per tick.
    pending: Vec<f64>,
    width: usize,
    target: Target,
    path: std::path::PathBuf,
}

/// A realtime loop's writer thread must never take a core from the loop: it runs under
/// SCHED_IDLE (also when the process itself runs under SCHED_FIFO, which threads inherit).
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
        Ok(Self::inline(path, header, Sink::Csv(out)))
    }

    /// A row file (`hamnet_io::rows`: binary f64 rows, no formatting) with these columns:
    /// the per-tick traces, which the launcher merges into the run's recording.
    pub fn binary(path: &Path, header: &[String]) -> Result<Self, RunError> {
        let w = hamnet_io::rows::RowWriter::create(path, header)
            .map_err(|e| RunError::Io(e.to_string()))?;
        Ok(Self::inline(path, header, Sink::Rows(w)))
    }

    fn inline(path: &Path, header: &[String], sink: Sink) -> Self {
        Self {
            pending: Vec::new(),
            width: header.len(),
            target: Target::Inline(sink),
            path: path.to_path_buf(),
        }
    }

    /// Moves the sink onto a writer thread. Bounded: when the writer falls behind, the
    /// loop waits for it (unless [`CsvWriter::never_block`]) instead of piling rows up
    /// in memory (a SIGKILL then loses at most this backlog and what the writer holds,
    /// and memory stays flat for runs of any length).
    fn on_writer_thread(mut self) -> Result<Self, RunError> {
        let Target::Inline(mut sink) = std::mem::replace(&mut self.target, Target::Closed) else {
            return Ok(self);
        };
        let (tx, rx) = std::sync::mpsc::sync_channel::<WriterMsg>(WRITER_BACKLOG);
        let p = self.path.clone();
        let thread = std::thread::Builder::new()
            .name("trace-writer".into())
            .spawn(move || {
                for msg in rx {
                    sink.handle(msg, &p)?;
                }
                sink.flush(&p)
            })
            .map_err(|e| RunError::Io(format!("cannot start the trace writer: {e}")))?;
        self.target = Target::Thread {
            tx: Some(tx),
            thread: Some(thread),
            never_block: false,
            backlog: Default::default(),
        };
        Ok(self)
    }

    /// The writer policy of a run's mode: a realtime loop hands its rows to a writer
    /// thread and never waits for it ([`CsvWriter::never_block`]); a lock-step one writes
    /// them itself.
    pub fn for_mode(self, mode: Mode) -> Result<Self, RunError> {
        match mode {
            Mode::Realtime => self.never_block(),
            Mode::Lockstep => Ok(self),
        }
    }

    /// Never make the caller wait for file IO (a realtime loop must not block on it):
    /// the rows go to a writer thread under SCHED_IDLE, and messages it cannot take yet
    /// are kept and handed over later.
    pub fn never_block(self) -> Result<Self, RunError> {
        let mut w = self.on_writer_thread()?;
        if let Target::Thread {
            tx, never_block, ..
        } = &mut w.target
        {
            *never_block = true;
            // The first message of an empty channel: it cannot be full.
            if let Some(tx) = tx {
                let _ = tx.try_send(WriterMsg::Background);
            }
        }
        Ok(w)
    }

    /// Hands a message to the sink (or the writer thread); when the sink or the thread
    /// has failed (e.g. no space left on the device), its own error, naming the file.
    fn send(&mut self, m: WriterMsg) -> Result<(), RunError> {
        match &mut self.target {
            Target::Inline(sink) => {
                let r = sink.handle(m, &self.path);
                if r.is_err() {
                    self.target = Target::Closed;
                }
                r
            }
            Target::Thread {
                tx,
                never_block: true,
                backlog,
                ..
            } => {
                use std::sync::mpsc::TrySendError;
                backlog.push_back(m);
                while let Some(next) = backlog.pop_front() {
                    match tx.as_ref().map(|tx| tx.try_send(next)) {
                        Some(Ok(())) => {}
                        Some(Err(TrySendError::Full(back))) => {
                            backlog.push_front(back);
                            return Ok(());
                        }
                        _ => return self.stopped(),
                    }
                }
                Ok(())
            }
            Target::Thread { tx, .. } => {
                if tx.as_ref().is_some_and(|tx| tx.send(m).is_ok()) {
                    return Ok(());
                }
                self.stopped()
            }
            Target::Closed => self.stopped(),
        }
    }

    /// The writer has stopped: the thread's own error, or that it stopped.
    fn stopped(&mut self) -> Result<(), RunError> {
        let stopped = RunError::Io(format!("{}: the trace writer stopped", self.path.display()));
        match std::mem::replace(&mut self.target, Target::Closed) {
            Target::Thread {
                thread: Some(t), ..
            } => match t.join() {
                Ok(Err(e)) => Err(e),
                _ => Err(stopped),
            },
            _ => Err(stopped),
        }
    }

    /// Queues one row of numbers (shortest round-trip formatting); rows are handed to
    /// the sink in batches of [`BATCH_ROWS`].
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
        if let Target::Inline(sink) = &mut self.target {
            // No hand-over: the batch buffer is reused.
            let r = sink.rows(&self.pending, self.width, &self.path);
            self.pending.clear();
            if r.is_err() {
                self.target = Target::Closed;
            }
            return r;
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

    /// Hands over what is pending and asks for it to be flushed to the OS (a writer
    /// thread is not waited for).
    pub fn flush(&mut self) -> Result<(), RunError> {
        self.ship()?;
        self.send(WriterMsg::Flush)
    }

    /// Hands over what is pending and waits until it has been written to the OS:
    /// afterwards a SIGKILL loses none of it. For lock-step runs, where waiting costs no
    /// deadline (there the loop writes itself, so this is one `write`).
    pub fn flush_and_wait(&mut self) -> Result<(), RunError> {
        self.ship()?;
        if matches!(self.target, Target::Inline(_)) {
            return self.send(WriterMsg::Flush);
        }
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        self.send(WriterMsg::FlushAck(tx))?;
        rx.recv()
            .map_err(|_| RunError::Io(format!("{}: the trace writer stopped", self.path.display())))
    }

    /// Has the writer replace a small side file.
    pub fn side_file(&mut self, path: &Path, text: String) -> Result<(), RunError> {
        self.send(WriterMsg::SideFile(path.to_path_buf(), text))
    }

    /// Writes everything queued and closes the file.
    pub fn close(&mut self) -> Result<(), RunError> {
        if !matches!(self.target, Target::Closed) {
            self.ship()?;
        }
        match std::mem::replace(&mut self.target, Target::Closed) {
            Target::Inline(mut sink) => sink.flush(&self.path),
            Target::Thread {
                tx,
                thread,
                backlog,
                ..
            } => {
                if let Some(tx) = tx {
                    for m in backlog {
                        if tx.send(m).is_err() {
                            break;
                        }
                    }
                }
                match thread {
                    Some(t) => t.join().map_err(|_| {
                        RunError::Io(format!(
                            "{}: the trace writer panicked",
                            self.path.display()
                        ))
                    })?,
                    None => Ok(()),
                }
            }
            Target::Closed => Ok(()),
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
