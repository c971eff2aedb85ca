//! Between the simulator's and the launcher's results and the run recording
//! (`hamnet_io::recording`): writing a simulation's rows as they are made, its packets,
//! and reading a recording back for reports and exports.

use crate::CliError;
use hamnet::sim::{PacketRecord, RowSink, TraceLayout};
use hamnet::Scenario;
use hamnet_io::recording::{
    PacketEntry, PacketFate, RecordingError, RecordingReader, RecordingWriter, RECORDING_FILE,
};
use std::collections::BTreeMap;
use std::path::Path;

/// The recording's metadata for a run of `kind` (`sim` or `launch`).
pub fn metadata(kind: &str, s: &Scenario, every: u64) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("kind".to_string(), kind.to_string());
    m.insert("scenario".to_string(), s.to_canonical_toml());
    m.insert("every".to_string(), every.to_string());
    m
}

/// Streams rows into a recording (a [`RowSink`]); the first write error is kept.
pub struct RecordingSink {
    /// The recording being written.
    pub writer: RecordingWriter,
    /// The first error, if any (the sink then cancels the run).
    pub error: Option<String>,
}

impl RecordingSink {
    /// Starts `path` for the loop of `s`.
    pub fn create(path: &Path, s: &Scenario, kind: &str) -> Result<Self, CliError> {
        let layout = TraceLayout::new(&s.build_plant()?, &s.build_controller()?);
        let writer = RecordingWriter::create(path, &layout.merged(), metadata(kind, s, 1))
            .map_err(|e| CliError::Failed(e.to_string()))?;
        Ok(Self {
            writer,
            error: None,
        })
    }
}

impl RowSink for RecordingSink {
    fn row(&mut self, _tick: u64, row: &[f64]) -> std::ops::ControlFlow<()> {
        match self.writer.row(row) {
            Ok(()) => std::ops::ControlFlow::Continue(()),
            Err(e) => {
                self.error = Some(e.to_string());
                std::ops::ControlFlow::Break(())
            }
        }
    }
}

/// A simulated packet as recorded (one lost in the channel is lost; one not applied and
/// arriving after T was still in flight; otherwise it was dropped as stale).
pub fn packet_entry(p: &PacketRecord, t_end: f64) -> PacketEntry {
    let fate = match p.t_applied {
        _ if p.lost => PacketFate::Lost,
        Some(_) => PacketFate::Applied,
        None if p.t_arrival > t_end => PacketFate::InFlight,
        None => PacketFate::Dropped,
    };
    PacketEntry {
        seq: p.seq,
        sample_index: p.sample_index,
        t_sample: p.t_sample,
        delay: p.delay,
        t_arrival: p.t_arrival,
        apply_tick: None,
        t_applied: p.t_applied,
        fate,
        delivery_error_us: None,
        y: p.y.to_vec(),
    }
}

/// A recording opened for reading, with the scenario and layout it was recorded with.
pub struct OpenRecording {
    /// Reads the entries.
    pub reader: RecordingReader,
    /// The recorded scenario.
    pub scenario: Scenario,
    /// Its trace layout (checked against the recording's columns).
    pub layout: TraceLayout,
    /// The `hamnet` metadata (kind, every, …).
    pub metadata: BTreeMap<String, String>,
    /// The file.
    pub path: std::path::PathBuf,
}

/// A recording error is bad input to the command reading it.
pub fn bad_recording(e: RecordingError) -> CliError {
    CliError::BadInput(e.to_string())
}

/// Opens `dir/recording.mcap`.
pub fn open_recording(dir: &Path) -> Result<OpenRecording, CliError> {
    let path = dir.join(RECORDING_FILE);
    let reader = RecordingReader::open(&path).map_err(bad_recording)?;
    let metadata = reader.metadata().clone();
    let scenario = Scenario::from_toml_str(
        metadata.get("scenario").map(String::as_str).unwrap_or(""),
        &[],
    )
    .map_err(|e| CliError::BadInput(format!("`{}`: its scenario: {e}", path.display())))?;
    let layout = TraceLayout::new(&scenario.build_plant()?, &scenario.build_controller()?);
    if reader.columns() != layout.merged().as_slice() {
        return Err(CliError::BadInput(format!(
            "`{}` has the columns {:?}, its scenario's layout is {:?}",
            path.display(),
            reader.columns(),
            layout.merged()
        )));
    }
    Ok(OpenRecording {
        reader,
        scenario,
        layout,
        metadata,
        path,
    })
}
