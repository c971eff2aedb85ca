//! Reading a run directory (from `hamnet sim --out` or `hamnet launch`): the trace, the
//! packet log and the metrics, whichever of the two wrote it.

use crate::CliError;
use hamnet::sim::{Trace, TraceLayout};
use hamnet_io::recording::{Entry, PacketEntry, PacketFate};
use std::path::Path;

/// One transmitted packet, as either writer logs it.
#[derive(Debug, Clone, PartialEq)]
pub struct PacketRow {
    /// Sampling instant t_k = ℓh of the transmitted sample [s].
    pub t_sample: f64,
    /// Requested network delay τ_k [s].
    pub delay: f64,
    /// t_sample + τ_k [s].
    pub t_arrival: f64,
    /// The controller applied it (otherwise lost, dropped as stale or in flight at the end).
    pub applied: bool,
    /// Lost in the channel.
    pub lost: bool,
}

/// A run directory read back for `report`: trace, packets, metrics and manifest.
pub struct RunDir {
    /// The rows of `recording.mcap`, thinned to at most [`MAX_FIGURE_ROWS`].
    pub trace: Trace,
    /// The trace layout of the run's loop (from its `scenario.toml`).
    pub layout: TraceLayout,
    /// Every transmitted packet (applied, dropped or in flight).
    pub packets: Vec<PacketRow>,
    /// metrics.json (sim) or the `metrics` of run.json (launch).
    pub metrics: serde_json::Value,
    /// run.json of a launch.
    pub manifest: Option<serde_json::Value>,
}

fn read(path: &Path) -> Result<String, CliError> {
    std::fs::read_to_string(path)
        .map_err(|e| CliError::BadInput(format!("cannot read `{}`: {e}", path.display())))
}

/// Parses a numeric CSV with a header line.
pub fn read_trace(path: &Path) -> Result<Trace, CliError> {
    let text = read(path)?;
    let mut lines = text.lines();
    let columns: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let row = l
            .split(',')
            .map(str::parse::<f64>)
            .collect::<Result<Vec<f64>, _>>()
            .map_err(|e| CliError::BadInput(format!("`{}` line {}: {e}", path.display(), i + 2)))?;
        if row.len() != columns.len() {
            return Err(CliError::BadInput(format!(
                "`{}` line {}: {} fields, the header has {}",
                path.display(),
                i + 2,
                row.len(),
                columns.len()
            )));
        }
        rows.push(row);
    }
    Ok(Trace { columns, rows })
}

/// At most this many rows of a recording are kept for figures (a longer run is read
/// with a stride: figures of a run of any length take bounded memory).
pub const MAX_FIGURE_ROWS: u64 = 50_000;

impl RunDir {
    /// Reads a run directory (`recording.mcap`, and `run.json` or `metrics.json`).
    pub fn open(dir: &Path) -> Result<Self, CliError> {
        if !dir.is_dir() {
            return Err(CliError::BadInput(format!(
                "`{}` is not a run directory",
                dir.display()
            )));
        }
        let rec = Recording::read(dir, MAX_FIGURE_ROWS)?;
        let manifest = if dir.join("run.json").exists() {
            Some(
                serde_json::from_str::<serde_json::Value>(&read(&dir.join("run.json"))?)
                    .map_err(|e| CliError::BadInput(format!("run.json: {e}")))?,
            )
        } else {
            None
        };
        let metrics = match &manifest {
            Some(m) => m["metrics"].clone(),
            None => serde_json::from_str(&read(&dir.join("metrics.json"))?)
                .map_err(|e| CliError::BadInput(format!("metrics.json: {e}")))?,
        };
        Ok(Self {
            trace: rec.trace,
            layout: rec.layout,
            packets: rec
                .packets
                .iter()
                .map(|p| PacketRow {
                    t_sample: p.t_sample,
                    delay: p.delay,
                    t_arrival: p.t_arrival,
                    applied: p.fate == PacketFate::Applied,
                    lost: p.fate == PacketFate::Lost,
                })
                .collect(),
            metrics,
            manifest,
        })
    }
}

/// A recording read into memory, its rows thinned to a bounded number.
pub struct Recording {
    /// The rows kept (every `stride`-th, and the last).
    pub trace: Trace,
    /// The loop's layout (from the recorded scenario).
    pub layout: TraceLayout,
    /// The recorded scenario.
    pub scenario: hamnet::Scenario,
    /// Every packet.
    pub packets: Vec<PacketEntry>,
    /// `sim` or `launch`.
    pub kind: String,
}

impl Recording {
    /// Reads `dir/recording.mcap`, keeping at most about `max_rows` rows.
    pub fn read(dir: &Path, max_rows: u64) -> Result<Self, CliError> {
        let crate::recording_io::OpenRecording {
            reader: mut r,
            scenario,
            layout,
            metadata: meta,
            ..
        } = crate::recording_io::open_recording(dir)?;
        let bad = crate::recording_io::bad_recording;
        let every: u64 = meta.get("every").and_then(|e| e.parse().ok()).unwrap_or(1);
        let expected_rows = scenario.ticks() / every.max(1) + 1;
        let stride = expected_rows.div_ceil(max_rows.max(1)).max(1);
        let mut trace = Trace {
            columns: layout.merged(),
            rows: Vec::new(),
        };
        let mut packets = Vec::new();
        let mut n = 0u64;
        let mut last: Option<Vec<f64>> = None;
        while let Some(e) = r.next_entry().map_err(bad)? {
            match e {
                Entry::Row(row) => {
                    if n % stride == 0 {
                        trace.rows.push(row);
                        last = None;
                    } else {
                        last = Some(row);
                    }
                    n += 1;
                }
                Entry::Packet(p) => packets.push(p),
                Entry::ActuationPacket(_) => {}
            }
        }
        trace.rows.extend(last);
        Ok(Self {
            trace,
            layout,
            scenario,
            packets,
            kind: meta.get("kind").cloned().unwrap_or_default(),
        })
    }
}
