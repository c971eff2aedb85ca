//! Collecting a run in one streaming pass into its recording (`recording.mcap`), with the
//! network's packet log, and the metrics from the summaries. Lock-step: the reference's
//! rows recorded while the run goes on and the processes' row files checked against them
//! by digest ([`DigestingSink`], [`record_rows`], [`digest_row_files`], [`lockstep_rows`]).
//! Realtime and multi-loop, and a lock-step run whose digests differ: the plant's and the
//! controller's row files joined on the grid tick and compared row by row with the
//! reference ([`merge_rows`]). Memory does not grow with the run's length.

use super::reference_rows::{RowsIn, RowsOut};
use crate::CliError;
use hamnet::metrics::Metrics;
use hamnet::sim::{RowSink, TraceLayout};
use hamnet::{Scenario, SimResult};
use hamnet_io::recording::{PacketEntry, PacketFate, RecordingWriter, RECORDING_FILE};
use hamnet_io::row_digest::RowDigest;
use hamnet_io::rows::{RowReader, RowWriter};
use serde::Serialize;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use transport::summary::ProcessSummary;
use transport::Mode;

/// The reference's row file in the run directory (removed after collection).
pub const REFERENCE_ROWS: &str = "reference.rows";

/// Streams the reference simulation's rows into a row file or to the merge in memory
/// ([`RowsOut`]), keeping every `every`-th tick (and the last); stops when `cancel` is
/// set (the run it is the reference of ended without a result).
pub struct ReferenceSink<'a> {
    out: RowsOut,
    every: u64,
    last: u64,
    cancel: &'a AtomicBool,
    error: Option<String>,
}

impl<'a> ReferenceSink<'a> {
    /// A sink writing `path`.
    pub fn create(
        path: &Path,
        layout: &TraceLayout,
        s: &Scenario,
        every: u64,
        cancel: &'a AtomicBool,
    ) -> Result<Self, CliError> {
        let writer = RowWriter::create(path, &layout.merged())
            .map_err(|e| CliError::Failed(e.to_string()))?;
        Ok(Self::to(RowsOut::File(writer), s, every, cancel))
    }

    /// A sink handing its rows to `out`.
    pub fn to(out: RowsOut, s: &Scenario, every: u64, cancel: &'a AtomicBool) -> Self {
        Self {
            out,
            every: every.max(1),
            last: s.ticks(),
            cancel,
            error: None,
        }
    }

    /// Hands on the rows still held (flushes the file); the first error, if any.
    pub fn finish(mut self) -> Result<(), CliError> {
        if let Some(e) = self.error {
            return Err(CliError::Failed(e));
        }
        self.out.finish(self.cancel)
    }
}

impl RowSink for ReferenceSink<'_> {
    fn wants(&self, tick: u64) -> bool {
        tick % self.every == 0 || tick == self.last
    }
    fn row(&mut self, _tick: u64, row: &[f64]) -> std::ops::ControlFlow<()> {
        if self.cancel.load(Ordering::Relaxed) {
            return std::ops::ControlFlow::Break(());
        }
        if let Err(e) = self.out.row(row, self.cancel) {
            self.error = Some(e.to_string());
            return std::ops::ControlFlow::Break(());
        }
        std::ops::ControlFlow::Continue(())
    }
}

/// How a distributed run compares with the reference grid simulation.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Lock-step: every trace value and index equal to the last bit.
    pub bit_identical: bool,
    /// Largest |state − reference| over the recorded rows (∞ if the row counts differ).
    pub max_abs_state_difference: f64,
    /// |ISE − ISE_ref| / ISE_ref (absolute if ISE_ref = 0).
    pub ise_relative_difference: f64,
    /// |IAE − IAE_ref| / IAE_ref (absolute if IAE_ref = 0).
    pub iae_relative_difference: f64,
    /// |ITAE − ITAE_ref| / ITAE_ref (absolute if ITAE_ref = 0).
    pub itae_relative_difference: f64,
    /// Transmissions N of the run minus the reference's.
    pub transmissions_difference: i64,
    /// The stated tolerance for this mode and whether the run is within it.
    pub tolerance: String,
    /// The run is within `tolerance`.
    pub within_tolerance: bool,
    /// Realtime: the tolerance as a fraction (`--tolerance`); absent in lock-step.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tolerance_fraction: Option<f64>,
}

/// Timing of the three processes (realtime).
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// The plant's cycles, deadline misses and wake-up jitter.
    pub plant: Option<transport::stats::CycleStats>,
    /// The controller's cycles, deadline misses and wake-up jitter.
    pub controller: Option<transport::stats::CycleStats>,
    /// Realtime: actual − requested delivery time of the packets [µs].
    pub delivery_error: Option<transport::stats::Percentiles>,
    /// Realtime: packets due before the network had their sample (delivered at once).
    pub deliveries_due_before_reception: Option<u64>,
    /// Realtime: one-way IPC latency plant → network [µs].
    pub ipc_sample_latency: Option<transport::stats::Percentiles>,
    /// Realtime: one-way IPC latency network → controller [µs].
    pub ipc_delivery_latency: Option<transport::stats::Percentiles>,
}

/// What collection found.
pub struct Collected {
    /// Rows in the recording.
    pub rows: u64,
    /// Size of the recording (bytes).
    pub recording_bytes: u64,
    /// The run's metrics, from the processes' summaries.
    pub metrics: Metrics,
    /// The run against the reference grid simulation.
    pub comparison: Comparison,
    /// `plant.json`, `network.json`, `controller.json`, in that order.
    pub summaries: Vec<ProcessSummary>,
    /// The processes' timing (realtime figures `None` in lock-step).
    pub timing: Timing,
}

/// Default realtime tolerance: ISE/IAE/ITAE within 5 % of the grid reference. Why that much:
/// arrivals land on the first controller tick after the wall-clock delivery (≤ dt late,
/// plus IPC latency and scheduling jitter), and a late trigger decision can flip near
/// the threshold, which changes one held value for a sampling period. On a machine
/// busy with other work a short run can move further; `--tolerance` states another.
pub const REALTIME_TOLERANCE: f64 = 0.05;

/// A tolerance fraction as a percentage, to 4 significant digits without trailing noise:
/// 0.05 → "5", 0.025 → "2.5", 1e-6 → "0.0001".
pub fn percent(tolerance: f64) -> String {
    let p = tolerance * 100.0;
    let decimals = (3 - p.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{p:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn summary(dir: &Path, role: &str) -> Result<ProcessSummary, CliError> {
    let path = dir.join(format!("{role}.json"));
    let text = std::fs::read_to_string(&path)
        .map_err(|e| CliError::Failed(format!("cannot read `{}`: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| CliError::Failed(format!("`{}`: {e}", path.display())))
}

fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        (a - b).abs()
    } else {
        ((a - b) / b).abs()
    }
}

fn failed(e: impl std::fmt::Display) -> CliError {
    CliError::Failed(e.to_string())
}

/// How the rows of a run compare with the reference's, accumulated row by row.
#[derive(Debug, Default)]
struct RowComparison {
    rows: u64,
    reference_rows: u64,
    identical: bool,
    max_abs_state: f64,
}

/// The row files the processes and the reference write into the run directory.
pub const ROW_FILES: [&str; 3] = ["plant.rows", "controller.rows", REFERENCE_ROWS];

/// The rows of a run merged into its recording, which is not finished yet (the packets
/// and the final metadata come once the processes have exited).
pub struct MergedRows {
    rec: RecordingWriter,
    path: std::path::PathBuf,
    cmp: RowComparison,
}

impl MergedRows {
    /// The run did not complete: the recording is removed, the row files stay.
    pub fn abandon(self) {
        self.rec.abandon();
    }
}

/// Starts the recording of a launch in `dir` (its metadata: kind, scenario, decimation,
/// mode).
fn launch_recording(
    dir: &Path,
    s: &Scenario,
    layout: &TraceLayout,
    mode: Mode,
    every: u64,
) -> Result<(RecordingWriter, std::path::PathBuf), CliError> {
    let mut meta = crate::recording_io::metadata("launch", s, every);
    meta.insert("mode".to_string(), mode.name().to_string());
    let path = dir.join(RECORDING_FILE);
    let rec = RecordingWriter::create(&path, &layout.merged(), meta).map_err(failed)?;
    Ok((rec, path))
}

/// Lock-step: the reference's rows handed to the recorder ([`record_rows`], on a thread of
/// its own) as they are made, with the digests of the row files the plant (`tick, t,
/// x1…, u1…, H1`) and the controller (`tick, t, x2…, u2…`) write when they reproduce the
/// reference bit for bit. Why: the processes' rows then need no decoding, merging and
/// comparing row by row — [`digest_row_files`] hashes the files in bulk and
/// [`lockstep_rows`] compares; a run that is not bit-identical is merged from its files
/// as before. The recording is written on a thread of its own so that neither the
/// reference nor the recording takes longer than the processes' run.
pub struct DigestingSink<'a> {
    /// Hands the rows on (and keeps the decimation and the cancelling).
    rows: ReferenceSink<'a>,
    n1: usize,
    n2: usize,
    m: usize,
    digests: ReferenceDigests,
}

/// The digests the processes' row files must have, and the rows the reference made.
#[derive(Debug, Clone, Copy)]
pub struct ReferenceDigests {
    plant: RowDigest,
    controller: RowDigest,
    rows: u64,
}

impl<'a> DigestingSink<'a> {
    /// A sink handing its rows to `out`, keeping every `every`-th tick (and the last) as
    /// the processes do.
    pub fn to(
        out: RowsOut,
        layout: &TraceLayout,
        s: &Scenario,
        every: u64,
        cancel: &'a AtomicBool,
    ) -> Self {
        Self {
            rows: ReferenceSink::to(out, s, every, cancel),
            n1: layout.n1(),
            n2: layout.n2(),
            m: layout.m(),
            digests: ReferenceDigests {
                plant: RowDigest::new(),
                controller: RowDigest::new(),
                rows: 0,
            },
        }
    }

    /// Hands on the rows still held; the digests, or the first error.
    pub fn finish(self) -> Result<ReferenceDigests, CliError> {
        self.rows.finish()?;
        Ok(self.digests)
    }
}

impl RowSink for DigestingSink<'_> {
    fn wants(&self, tick: u64) -> bool {
        self.rows.wants(tick)
    }
    fn row(&mut self, tick: u64, row: &[f64]) -> std::ops::ControlFlow<()> {
        let (n1, n2, m) = (self.n1, self.n2, self.m);
        // The merged row is t, x1, x2, u1, u2, H1.
        let (t, x1, x2) = (row[0], &row[1..1 + n1], &row[1 + n1..1 + n1 + n2]);
        let (u1, u2) = (
            &row[1 + n1 + n2..1 + n1 + n2 + m],
            &row[1 + n1 + n2 + m..1 + n1 + n2 + 2 * m],
        );
        let k = tick as f64;
        let d = &mut self.digests;
        d.plant.value(k);
        d.plant.value(t);
        d.plant.values(x1);
        d.plant.values(u1);
        d.plant.value(row[1 + n1 + n2 + 2 * m]);
        d.controller.value(k);
        d.controller.value(t);
        d.controller.values(x2);
        d.controller.values(u2);
        d.rows += 1;
        self.rows.row(tick, row)
    }
}

/// The recording of the reference's rows (not finished: the packets come after the run).
pub struct Recorded {
    rec: RecordingWriter,
    path: std::path::PathBuf,
    rows: u64,
}

impl Recorded {
    /// The run did not complete: the recording is removed.
    pub fn abandon(self) {
        self.rec.abandon();
    }
}

/// Writes the rows of `rows` into `dir`'s recording until they end.
pub fn record_rows(
    dir: &Path,
    s: &Scenario,
    layout: &TraceLayout,
    mode: Mode,
    every: u64,
    mut rows: RowsIn,
) -> Result<Recorded, CliError> {
    let (mut rec, path) = launch_recording(dir, s, layout, mode, every)?;
    let mut n = 0;
    let written = rows.each_row(|row| {
        n += 1;
        rec.row(row).map_err(failed)
    });
    match written {
        Ok(()) => Ok(Recorded { rec, path, rows: n }),
        Err(e) => {
            rec.abandon();
            Err(e)
        }
    }
}

/// The digests of a lock-step run's row files.
pub struct FileDigests {
    plant: RowDigest,
    controller: RowDigest,
    /// Neither file ends in a partial row.
    whole: bool,
}

/// Follows `plant.rows` and `controller.rows` until `writers_done` is set and their data
/// ends, checking their columns against the layout, and digests their values in bulk.
pub fn digest_row_files(
    dir: &Path,
    layout: &TraceLayout,
    writers_done: std::sync::Arc<AtomicBool>,
) -> Result<FileDigests, CliError> {
    let digest = |name: &str, expected: Vec<String>| -> Result<(RowDigest, bool), CliError> {
        let mut r = RowReader::follow(&dir.join(name), writers_done.clone()).map_err(failed)?;
        if r.columns() != expected.as_slice() {
            return Err(CliError::Failed(format!(
                "{name} has the columns {:?}, this scenario's layout is {expected:?}",
                r.columns()
            )));
        }
        let d = r.digest_to_end().map_err(failed)?;
        Ok((d, !r.truncated()))
    };
    // Side by side: a file digested only after the other would be read after the run.
    let ((plant, plant_whole), (controller, controller_whole)) = std::thread::scope(|scope| {
        let controller = scope.spawn(|| digest("controller.rows", layout.controller_columns()));
        let plant = digest("plant.rows", layout.plant_columns());
        let controller = controller.join().unwrap_or_else(|_| {
            Err(CliError::Failed(
                "digesting controller.rows panicked".into(),
            ))
        });
        Ok::<_, CliError>((plant?, controller?))
    })?;
    Ok(FileDigests {
        plant,
        controller,
        whole: plant_whole && controller_whole,
    })
}

/// Lock-step, once the run has completed: the reference's recording is the run's when
/// both row files hold the reference's values bit for bit (their digests and lengths are
/// the reference's). Otherwise (or when `files` could not be digested) it is removed and the files are merged row by row against
/// the reference, run again ([`merge_rows`]), so that the recording holds what the
/// processes did and the comparison says how far off it is.
pub fn lockstep_rows(
    dir: &Path,
    s: &Scenario,
    layout: &TraceLayout,
    every: u64,
    reference: ReferenceDigests,
    recorded: Recorded,
    files: Option<FileDigests>,
) -> Result<MergedRows, CliError> {
    if files.is_some_and(|f| {
        f.whole && f.plant == reference.plant && f.controller == reference.controller
    }) && recorded.rows == reference.rows
    {
        let rows = reference.rows;
        return Ok(MergedRows {
            rec: recorded.rec,
            path: recorded.path,
            cmp: RowComparison {
                rows,
                reference_rows: rows,
                identical: true,
                max_abs_state: 0.0,
            },
        });
    }
    recorded.abandon();
    merge_with_reference_again(dir, s, layout, Mode::Lockstep, every)
}

/// Merges the (complete) row files of `dir` against a new run of the reference,
/// streamed to the merge in memory.
fn merge_with_reference_again(
    dir: &Path,
    s: &Scenario,
    layout: &TraceLayout,
    mode: Mode,
    every: u64,
) -> Result<MergedRows, CliError> {
    let (out, inp) = super::reference_rows::in_memory(layout.merged().len());
    let cancel = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let reference = scope.spawn(|| {
            let mut sink = ReferenceSink::to(out, s, every, &cancel);
            let r = hamnet::sim::run_grid_into(s, &mut sink)
                .map_err(|e| CliError::Failed(format!("reference simulation: {e}")));
            let finished = sink.finish();
            r.and(finished)
        });
        let files_done = std::sync::Arc::new(AtomicBool::new(true));
        let merged = merge_rows(dir, s, layout, mode, every, files_done, Some(inp));
        if merged.is_err() {
            cancel.store(true, Ordering::Relaxed);
        }
        let reference = reference
            .join()
            .unwrap_or_else(|_| Err(CliError::Failed("the reference simulation panicked".into())));
        match (merged, reference) {
            (Ok(m), Err(e)) => {
                m.abandon();
                Err(e)
            }
            (merged, _) => merged,
        }
    })
}

/// Joins `plant.rows` and `controller.rows` on the tick, compares each row with the
/// reference's (`reference`, or `reference.rows` when it is None) and writes the rows
/// into the recording. The files are followed until `writers_done` is set (the processes
/// have exited), so a merge could run beside the run; the launches merge after it
/// (realtime, multi-loop, and lock-step when the digests differ), with the flag set.
#[allow(clippy::too_many_arguments)]
pub fn merge_rows(
    dir: &Path,
    s: &Scenario,
    layout: &TraceLayout,
    mode: Mode,
    every: u64,
    writers_done: std::sync::Arc<AtomicBool>,
    reference: Option<RowsIn>,
) -> Result<MergedRows, CliError> {
    let open =
        |name: &str| RowReader::follow(&dir.join(name), writers_done.clone()).map_err(failed);
    let mut plant = open("plant.rows")?;
    let mut ctrl = open("controller.rows")?;
    let mut refr = match reference {
        Some(rows) => rows,
        None => RowsIn::File(open(REFERENCE_ROWS)?),
    };
    let merged_columns = layout.merged();
    for (file, header, expected) in [
        ("plant.rows", plant.columns(), layout.plant_columns()),
        (
            "controller.rows",
            ctrl.columns(),
            layout.controller_columns(),
        ),
        (
            REFERENCE_ROWS,
            refr.columns().unwrap_or(&merged_columns),
            merged_columns.clone(),
        ),
    ] {
        if header != expected.as_slice() {
            return Err(CliError::Failed(format!(
                "{file} has the columns {header:?}, this scenario's layout is {expected:?}"
            )));
        }
    }
    let (mut rec, path) = launch_recording(dir, s, layout, mode, every)?;
    let states = layout.merged_state_range();
    let mut cmp = RowComparison {
        identical: true,
        ..Default::default()
    };
    let (mut p, mut c, mut r, mut merged) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let written = (|| -> Result<(), CliError> {
        loop {
            let (has_p, has_c) = (
                plant.next_row(&mut p).map_err(failed)?,
                ctrl.next_row(&mut c).map_err(failed)?,
            );
            if has_p != has_c {
                return Err(CliError::Failed(format!(
                    "plant.rows and controller.rows end at different ticks (after {} rows)",
                    cmp.rows
                )));
            }
            if !has_p {
                break;
            }
            if p[0] != c[0] {
                return Err(CliError::Failed(format!(
                    "tick mismatch: plant {} vs controller {}",
                    p[0], c[0]
                )));
            }
            layout.merge_file_rows(&mut merged, &p, &c);
            if refr.next_row(&mut r)? {
                cmp.reference_rows += 1;
                cmp.identical &= merged.len() == r.len()
                    && merged
                        .iter()
                        .zip(&r)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                for i in states.clone() {
                    cmp.max_abs_state = cmp.max_abs_state.max((merged[i] - r[i]).abs());
                }
            } else {
                cmp.identical = false;
                cmp.max_abs_state = f64::INFINITY;
            }
            rec.row(&merged).map_err(failed)?;
            cmp.rows += 1;
        }
        while refr.next_row(&mut r)? {
            cmp.reference_rows += 1;
            cmp.identical = false;
            cmp.max_abs_state = f64::INFINITY;
        }
        Ok(())
    })();
    match written {
        Ok(()) => Ok(MergedRows { rec, path, cmp }),
        Err(e) => {
            rec.abandon();
            Err(e)
        }
    }
}

/// Finishes collecting a completed run: the packets of `network.csv` (and
/// `actuation.csv`) into the recording after its rows, the metrics from the summaries,
/// the comparison with the reference; removes the row files once the recording is
/// complete.
pub fn collect(
    dir: &Path,
    s: &Scenario,
    reference: &SimResult,
    mode: Mode,
    tolerance: f64,
    merged: MergedRows,
) -> Result<Collected, CliError> {
    let MergedRows { mut rec, path, cmp } = merged;
    let packets = (|| -> Result<(), CliError> {
        for packet in network_packets(&dir.join("network.csv"), s.experiment.dt)? {
            rec.packet(&packet).map_err(failed)?;
        }
        if s.actuation.is_some() {
            for packet in network_packets(&dir.join("actuation.csv"), s.experiment.dt)? {
                rec.actuation_packet(&packet).map_err(failed)?;
            }
        }
        Ok(())
    })();
    if let Err(e) = packets {
        rec.abandon();
        return Err(e);
    }
    rec.finish().map_err(failed)?;
    for f in ROW_FILES {
        let _ = std::fs::remove_file(dir.join(f));
    }
    let recording_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let plant_s = summary(dir, "plant")?;
    let net_s = summary(dir, "network")?;
    let ctrl_s = summary(dir, "controller")?;
    let pf = plant_s
        .plant
        .clone()
        .ok_or_else(|| CliError::Failed("plant.json has no figures".into()))?;
    let nf = net_s
        .network
        .clone()
        .ok_or_else(|| CliError::Failed("network.json has no figures".into()))?;
    let cf = ctrl_s
        .controller
        .clone()
        .ok_or_else(|| CliError::Failed("controller.json has no figures".into()))?;
    let mut final_state = pf.final_x1.clone();
    final_state.extend_from_slice(&cf.final_x2);
    let t = s.experiment.duration;
    let metrics = Metrics {
        metric: s.experiment.metric.clone(),
        integrator: format!("distributed-{}", mode.name()),
        duration: t,
        ise: pf.ise,
        iae: pf.iae,
        itae: pf.itae,
        transmissions: nf.link.transmissions,
        inter_event_time: t / nf.link.transmissions.max(1) as f64,
        samples: nf.link.samples,
        delivered: nf.link.delivered,
        dropped: nf.link.dropped_stale,
        lost: nf.link.lost,
        longest_loss_burst: nf.link.longest_loss_burst,
        actuation: nf.actuation,
        final_state,
        final_h1: pf.final_h1,
    };
    let r = &reference.metrics;
    let bits = |a: f64, b: f64| a.to_bits() == b.to_bits();
    let bit_identical = cmp.identical
        && cmp.rows == cmp.reference_rows
        && bits(metrics.ise, r.ise)
        && bits(metrics.iae, r.iae)
        && bits(metrics.itae, r.itae)
        && metrics.transmissions == r.transmissions
        && metrics.delivered == r.delivered
        && metrics.dropped == r.dropped
        && metrics.lost == r.lost
        && metrics.actuation == r.actuation;
    let (ise_d, iae_d, itae_d) = (
        rel(metrics.ise, r.ise),
        rel(metrics.iae, r.iae),
        rel(metrics.itae, r.itae),
    );
    let tolerance_fraction = tolerance;
    let (tolerance, within) = match mode {
        Mode::Lockstep => (
            "bit-identical to `hamnet sim --integrator grid`".to_string(),
            bit_identical,
        ),
        Mode::Realtime => (
            format!(
                "ISE, IAE and ITAE within {} % of the grid reference",
                percent(tolerance)
            ),
            ise_d <= tolerance && iae_d <= tolerance && itae_d <= tolerance,
        ),
    };
    let comparison = Comparison {
        bit_identical,
        max_abs_state_difference: cmp.max_abs_state,
        ise_relative_difference: ise_d,
        iae_relative_difference: iae_d,
        itae_relative_difference: itae_d,
        transmissions_difference: metrics.transmissions as i64 - r.transmissions as i64,
        tolerance,
        within_tolerance: within,
        tolerance_fraction: (mode == Mode::Realtime).then_some(tolerance_fraction),
    };
    let timing = Timing {
        plant: plant_s.timing.clone(),
        controller: ctrl_s.timing.clone(),
        delivery_error: (mode == Mode::Realtime).then_some(nf.delivery_error),
        deliveries_due_before_reception: (mode == Mode::Realtime)
            .then_some(nf.due_before_reception),
        ipc_sample_latency: (mode == Mode::Realtime).then_some(nf.ipc_sample_latency),
        ipc_delivery_latency: (mode == Mode::Realtime).then_some(cf.ipc_delivery_latency),
    };
    Ok(Collected {
        rows: cmp.rows,
        recording_bytes,
        metrics,
        comparison,
        summaries: vec![plant_s, net_s, ctrl_s],
        timing,
    })
}

/// The packets of a `network.csv`, as recorded.
fn network_packets(path: &Path, dt: f64) -> Result<Vec<PacketEntry>, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Failed(format!("cannot read `{}`: {e}", path.display())))?;
    let bad = |line: usize, what: &str| {
        CliError::Failed(format!("`{}` line {line}: {what}", path.display()))
    };
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != 8 {
            return Err(bad(i + 1, "not 8 fields"));
        }
        let num = |k: usize| f[k].parse::<f64>().map_err(|_| bad(i + 1, "not a number"));
        let int = |k: usize| {
            f[k].parse::<u64>()
                .map_err(|_| bad(i + 1, "not an integer"))
        };
        let fate = PacketFate::from_word(f[6]).ok_or_else(|| bad(i + 1, "unknown fate"))?;
        let (t_sample, delay, apply_tick) = (num(2)?, num(3)?, int(5)?);
        out.push(PacketEntry {
            seq: int(0)?,
            sample_index: int(1)?,
            t_sample,
            delay,
            t_arrival: num(4)?,
            apply_tick: Some(apply_tick),
            t_applied: (fate == PacketFate::Applied).then_some(apply_tick as f64 * dt),
            fate,
            delivery_error_us: if f[7].is_empty() { None } else { Some(num(7)?) },
            y: Vec::new(),
        });
    }
    Ok(out)
}

/// The human-readable report of a launch.
pub fn text(m: &super::Manifest, c: &Collected) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let g = &m.certificate;
    let _ = writeln!(
        s,
        "run {} ({} mode{}) — {}",
        m.run_id,
        m.mode.name(),
        if m.mode == Mode::Realtime {
            format!(", speed {}", m.speed)
        } else {
            String::new()
        },
        if g.uncertified_launch {
            "UNCERTIFIED launch".to_string()
        } else {
            format!(
                "certified ({} condition, {} form: {})",
                g.condition.name(),
                g.form.name(),
                g.proves
            )
        }
    );
    s.push_str(&crate::table_view::metrics_text(&m.metrics));
    let cmp = &c.comparison;
    let _ = writeln!(
        s,
        "reference (grid)  ISE {}  IAE {}  ITAE {}  N {}",
        crate::table_view::readable(m.reference.ise),
        crate::table_view::readable(m.reference.iae),
        crate::table_view::readable(m.reference.itae),
        m.reference.transmissions
    );
    let _ = writeln!(
        s,
        "difference        ISE {:.2e}  IAE {:.2e}  ITAE {:.2e} (relative), max |state| {:.2e}, bit-identical: {}",
        cmp.ise_relative_difference, cmp.iae_relative_difference, cmp.itae_relative_difference, cmp.max_abs_state_difference, cmp.bit_identical
    );
    let _ = writeln!(
        s,
        "tolerance         {}: {}",
        cmp.tolerance,
        if cmp.within_tolerance {
            "met"
        } else {
            "NOT met"
        }
    );
    for (l, channel) in [(&m.loss, "loss"), (&m.actuation_loss, "actuation loss")] {
        let Some(l) = l else { continue };
        let verdict = match (l.assumed_max_consecutive_losses, l.within_certificate_assumption) {
            (Some(d), Some(true)) => format!("within the certificate's assumption (≤ {d})"),
            (Some(d), _) => format!(
                "OUTSIDE the certificate's assumption (≤ {d}): the certificate says nothing about this run"
            ),
            (None, _) => "no certificate assumption".to_string(),
        };
        let _ = writeln!(
            s,
            "{channel:<18}{} lost, longest burst {}: {verdict}",
            l.lost, l.longest_burst
        );
    }
    if let Some(p) = &c.timing.plant {
        let _ = writeln!(s, "plant timing      {} cycles, {} deadline misses, jitter p50 {:.1} µs p99 {:.1} µs max {:.1} µs", p.cycles, p.deadline_misses, p.jitter.p50_us, p.jitter.p99_us, p.jitter.max_us);
    }
    if let Some(p) = &c.timing.controller {
        let _ = writeln!(s, "controller timing {} cycles, {} deadline misses, jitter p50 {:.1} µs p99 {:.1} µs max {:.1} µs", p.cycles, p.deadline_misses, p.jitter.p50_us, p.jitter.p99_us, p.jitter.max_us);
    }
    if let Some(d) = &c.timing.delivery_error {
        let _ = writeln!(
            s,
            "delivery error    p50 {:.1} µs p99 {:.1} µs max {:.1} µs ({} packets; {} more were due before their sample reached the network)",
            d.p50_us,
            d.p99_us,
            d.max_us,
            d.count,
            c.timing.deliveries_due_before_reception.unwrap_or(0)
        );
    }
    let latency: Vec<String> = c
        .summaries
        .iter()
        .map(|p| format!("{} {}", p.role, cpu_latency_word(p.cpu_latency)))
        .collect();
    let _ = writeln!(
        s,
        "CPU wake-up       0 µs latency request: {}",
        latency.join(", ")
    );
    if let Some(d) = &c.timing.ipc_sample_latency {
        let _ = writeln!(
            s,
            "IPC plant→network p50 {:.1} µs p99 {:.1} µs max {:.1} µs",
            d.p50_us, d.p99_us, d.max_us
        );
    }
    let _ = writeln!(
        s,
        "recording         {} ({} rows{}, {:.1} MB)",
        m.recording.file,
        m.recording.rows,
        if m.recording.every > 1 {
            format!(", every {} ticks", m.recording.every)
        } else {
            String::new()
        },
        m.recording.bytes as f64 / 1e6
    );
    let _ = writeln!(
        s,
        "peak memory       launcher {:.0} MB, processes {}",
        m.peak_rss_kb.unwrap_or(0) as f64 / 1024.0,
        c.summaries
            .iter()
            .map(|p| format!(
                "{} {:.0} MB",
                p.role,
                p.peak_rss_kb.unwrap_or(0) as f64 / 1024.0
            ))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "wall time         {:.3} s for the whole command ({:.0}× real time); the processes ran {:.3} s ({:.0}×)",
        m.wall_time_s,
        m.simulated_per_wall,
        m.processes_wall_time_s,
        m.duration / m.processes_wall_time_s.max(1e-9)
    );
    let p = &m.phases;
    let _ = writeln!(
        s,
        "  by phase        certify {:.3} s, prepare {:.3} s, processes {:.3} s, reference wait {:.3} s, collect {:.3} s",
        p.certify_s, p.prepare_s, p.processes_s, p.reference_wait_s, p.collect_s
    );
    s
}

fn cpu_latency_word(state: transport::cpu_latency::CpuLatencyState) -> &'static str {
    use transport::cpu_latency::CpuLatencyState::*;
    match state {
        Held => "held",
        Declined => "declined (--allow-cpu-idle)",
        Unavailable => "refused (see its log)",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// Writes the row files of a lock-step run of `s` into `dir` as the plant and the
    /// controller write them, from the reference's rows, with `delta` added to x1[0] of
    /// the plant's row `at` when given.
    struct ProcessFiles {
        plant: RowWriter,
        controller: RowWriter,
        n1: usize,
        n2: usize,
        m: usize,
        rows: u64,
        change: Option<(u64, f64)>,
    }

    impl RowSink for ProcessFiles {
        fn row(&mut self, tick: u64, row: &[f64]) -> std::ops::ControlFlow<()> {
            let (n1, n2, m) = (self.n1, self.n2, self.m);
            let mut x1 = row[1..1 + n1].to_vec();
            if let Some((_, delta)) = self.change.filter(|&(at, _)| at == self.rows) {
                x1[0] += delta;
            }
            let k = tick as f64;
            let mut p = vec![k, row[0]];
            p.extend_from_slice(&x1);
            p.extend_from_slice(&row[1 + n1 + n2..1 + n1 + n2 + m]);
            p.push(row[row.len() - 1]);
            let mut c = vec![k, row[0]];
            c.extend_from_slice(&row[1 + n1..1 + n1 + n2]);
            c.extend_from_slice(&row[1 + n1 + n2 + m..1 + n1 + n2 + 2 * m]);
            self.plant.rows(&p).unwrap();
            self.controller.rows(&c).unwrap();
            self.rows += 1;
            std::ops::ControlFlow::Continue(())
        }
    }

    fn lockstep_rows_of_files_with(change: Option<(u64, f64)>) -> RowComparison {
        let dir = std::env::temp_dir().join(format!(
            "hamnet-lockstep-rows-{}-{}",
            std::process::id(),
            change.is_some()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let s = Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &["experiment.duration=2".into()])
            .unwrap();
        let layout = TraceLayout::new(&s.build_plant().unwrap(), &s.build_controller().unwrap());
        let mut files = ProcessFiles {
            plant: RowWriter::create(&dir.join("plant.rows"), &layout.plant_columns()).unwrap(),
            controller: RowWriter::create(
                &dir.join("controller.rows"),
                &layout.controller_columns(),
            )
            .unwrap(),
            n1: layout.n1(),
            n2: layout.n2(),
            m: layout.m(),
            rows: 0,
            change,
        };
        hamnet::sim::run_grid_into(&s, &mut files).unwrap();
        files.plant.flush().unwrap();
        files.controller.flush().unwrap();
        let cancel = AtomicBool::new(false);
        let (out, inp) = super::super::reference_rows::in_memory(layout.merged().len());
        let (reference, recorded) = std::thread::scope(|scope| {
            let recorder =
                scope.spawn(|| record_rows(&dir, &s, &layout, Mode::Lockstep, 1, inp).unwrap());
            let mut sink = DigestingSink::to(out, &layout, &s, 1, &cancel);
            hamnet::sim::run_grid_into(&s, &mut sink).unwrap();
            (sink.finish().unwrap(), recorder.join().unwrap())
        });
        let digests = digest_row_files(&dir, &layout, Arc::new(AtomicBool::new(true))).unwrap();
        let merged =
            lockstep_rows(&dir, &s, &layout, 1, reference, recorded, Some(digests)).unwrap();
        let MergedRows { rec, cmp, .. } = merged;
        rec.abandon();
        std::fs::remove_dir_all(&dir).unwrap();
        cmp
    }

    #[test]
    fn row_files_holding_the_references_values_are_taken_as_bit_identical_by_their_digests() {
        let cmp = lockstep_rows_of_files_with(None);
        assert!(cmp.identical);
        assert_eq!((cmp.rows, cmp.reference_rows), (2001, 2001));
        assert_eq!(cmp.max_abs_state, 0.0);
    }

    #[test]
    fn row_files_one_value_off_are_merged_row_by_row_and_say_by_how_much() {
        let cmp = lockstep_rows_of_files_with(Some((700, 1e-9)));
        assert!(!cmp.identical);
        assert_eq!((cmp.rows, cmp.reference_rows), (2001, 2001));
        assert!(
            (cmp.max_abs_state - 1e-9).abs() < 1e-15,
            "max |Δstate| {}",
            cmp.max_abs_state
        );
    }

    #[test]
    fn a_tolerance_prints_as_the_percentage_it_is_even_when_tiny() {
        assert_eq!(percent(0.05), "5");
        assert_eq!(percent(0.25), "25");
        assert_eq!(percent(0.025), "2.5");
        assert_eq!(percent(1e-6), "0.0001");
        assert_eq!(percent(0.123456), "12.35");
    }
}
