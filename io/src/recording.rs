//! The run recording: one MCAP file (`recording.mcap`) per run, the primary trace of both
//! `hamnet sim --out` and `hamnet launch`. MCAP because it is the standard container for
//! timestamped messages on channels (the ROS 2 bag default): Foxglove and PlotJuggler open
//! it as it is, it is written and read as a stream (bounded memory for runs of any
//! length), and its chunks are zstd-compressed.
//!
//! Channels (log time = simulated time):
//! - `/rows`: every recorded row (t, x1…, x2…, u1…, u2…, H1; the column names in the
//!   channel's `columns` metadata), lossless, in blocks of up to
//!   [`row_blocks::BLOCK_ROWS`] rows (fewer for rows of more than 1024 values), each block the bytes of a ROS 2 `uint8[] block`
//!   message in the codec of [`row_blocks`] (named in the channel's `codec` metadata):
//!   about 6 bytes per row of 7 values instead of 38 as one message per row. This is what
//!   `export`, `report` and `collect` read.
//! - `/view`: the same rows for viewers, at most one per [`VIEW_PERIOD`] of simulated
//!   time (the first row of each 20 ms, and the last row) — ROS 2 `ros2msg`, CDR-encoded,
//!   field names are the column names in lower case — so that Foxglove and PlotJuggler
//!   plot it as it is. Readers skip it.
//! - `/loop` (only in recordings written before `/rows` existed): every row, one message
//!   each, in the `/view` schema; read as the rows of such a recording.
//! - `/packets`: one message per transmitted packet (`ros2msg`/CDR): seq, sampling instant,
//!   requested delay, arrival, apply tick / time, fate, delivery error, the sample y.
//!
//! A `hamnet` metadata record carries the run's kind (`sim` or `launch`), its scenario
//! (canonical TOML) and the recording's decimation. The file is written under a temporary
//! name and renamed when complete, so a file named `recording.mcap` is never cut short.

use crate::row_blocks;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};

/// The topic of every row in recordings written before `/rows` existed (read, never written).
pub const LOOP_TOPIC: &str = "/loop";
/// The topic of the viewers' rows (at most one per [`VIEW_PERIOD`]); readers skip it.
pub const VIEW_TOPIC: &str = "/view";
/// The topic of every row, lossless, in blocks.
pub const ROWS_TOPIC: &str = "/rows";
/// The schema of [`ROWS_TOPIC`]: a ROS 2 message holding one block of [`row_blocks`] as
/// bytes, so that ROS 2 tools (whose profile wants every channel in ros2msg/CDR) accept
/// the file; only hamnet reads the bytes.
pub const ROWS_SCHEMA: &str = "hamnet_msgs/msg/RowBlock";
/// Simulated time between two `/view` rows: 50 Hz resolves a loop sampled every h ≥ 20 ms
/// in a plot (single samples and deliveries are in `/packets`), and keeps the viewers'
/// copy — one MCAP message and one index entry per row — a small part of the file.
pub const VIEW_PERIOD: f64 = 0.02;
/// The topic of packets.
pub const PACKET_TOPIC: &str = "/packets";
/// Topic of the actuation channel's packets (same schema; present when it is networked).
pub const ACTUATION_TOPIC: &str = "/actuation";
/// The file name of a run's recording.
pub const RECORDING_FILE: &str = "recording.mcap";

/// The columns of `network.csv` (the network process's packet log, and its export).
pub const NETWORK_CSV_COLUMNS: [&str; 8] = [
    "seq",
    "sample_index",
    "t_sample",
    "delay",
    "t_arrival",
    "apply_tick",
    "fate",
    "delivery_error_us",
];

/// The columns of `packets.csv` (a simulation's packet log, exported).
pub const SIM_PACKET_CSV_COLUMNS: [&str; 7] = [
    "seq",
    "sample_index",
    "t_sample",
    "delay",
    "t_arrival",
    "t_applied",
    "y",
];

/// A problem with a recording, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// Writing or reading failed (e.g. no space left on the device).
    #[error("`{path}`: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The MCAP layer failed or the file is not a hamnet recording.
    #[error("`{path}`: {problem}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
}

/// What became of a packet, as recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PacketFate {
    /// The controller applied it.
    Applied,
    /// Dropped as stale (overtaken).
    Dropped,
    /// Still in flight when the run ended.
    InFlight,
    /// Lost in the channel.
    Lost,
}

impl PacketFate {
    fn code(self) -> u64 {
        match self {
            PacketFate::Applied => 0,
            PacketFate::Dropped => 1,
            PacketFate::InFlight => 2,
            PacketFate::Lost => 3,
        }
    }

    fn from_code(c: u64) -> Option<Self> {
        match c {
            0 => Some(PacketFate::Applied),
            1 => Some(PacketFate::Dropped),
            2 => Some(PacketFate::InFlight),
            3 => Some(PacketFate::Lost),
            _ => None,
        }
    }

    /// The word of `network.csv` (`applied`, `dropped`, `in-flight-at-end`, `lost`).
    pub fn word(self) -> &'static str {
        match self {
            PacketFate::Applied => "applied",
            PacketFate::Dropped => "dropped",
            PacketFate::InFlight => "in-flight-at-end",
            PacketFate::Lost => "lost",
        }
    }

    /// From a word of `network.csv`.
    pub fn from_word(w: &str) -> Option<Self> {
        [
            PacketFate::Applied,
            PacketFate::Dropped,
            PacketFate::InFlight,
            PacketFate::Lost,
        ]
        .into_iter()
        .find(|f| f.word() == w)
    }
}

/// One packet of the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct PacketEntry {
    /// Transmission index.
    pub seq: u64,
    /// Index ℓ of the sampling instant.
    pub sample_index: u64,
    /// ℓh (s).
    pub t_sample: f64,
    /// Requested delay τ (s).
    pub delay: f64,
    /// t_sample + τ (s).
    pub t_arrival: f64,
    /// Grid tick of application (distributed runs and `grid`), if known.
    pub apply_tick: Option<u64>,
    /// When the controller applied it (s), if it did.
    pub t_applied: Option<f64>,
    /// What became of it.
    pub fate: PacketFate,
    /// Realtime: actual − requested delivery time (µs), when measured.
    pub delivery_error_us: Option<f64>,
    /// The sample y1.
    pub y: Vec<f64>,
}

/// One entry of a recording, in file order.
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// A per-tick row (t first), in the recording's column order.
    Row(Vec<f64>),
    /// A packet of the sensor channel.
    Packet(PacketEntry),
    /// A packet of the actuation channel.
    ActuationPacket(PacketEntry),
}

const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
const NONE_U64: u64 = u64::MAX;

fn field_name(column: &str) -> String {
    column.to_ascii_lowercase()
}

/// Writes a recording.
pub struct RecordingWriter {
    mcap: mcap::Writer<BufWriter<File>>,
    rows_channel: u16,
    view_channel: u16,
    packet_channel: u16,
    actuation_channel: u16,
    width: usize,
    sequence: u32,
    buf: Vec<u8>,
    encoded: Vec<u8>,
    /// The block being filled, column by column, and the time of its first row.
    block: Vec<Vec<f64>>,
    block_t0: f64,
    work: Vec<u64>,
    /// The VIEW_PERIOD bucket of the last `/view` row, and the last row if it was not one.
    view_bucket: Option<i64>,
    unviewed: Option<Vec<f64>>,
    tmp: PathBuf,
    path: PathBuf,
    /// Complete: dropping the writer then leaves the file.
    finished: bool,
}

impl Drop for RecordingWriter {
    /// A recording dropped before [`RecordingWriter::finish`] completed (abandoned, failed,
    /// or its writer panicked) leaves no `.partial` file behind.
    fn drop(&mut self) {
        if !self.finished {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

impl std::fmt::Debug for RecordingWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

fn seconds_to_ns(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

impl RecordingWriter {
    /// Starts `path` (written as `path.partial` until [`RecordingWriter::finish`]) with
    /// the per-tick `columns` (t first) and `metadata` (kind, scenario, …).
    pub fn create(
        path: &Path,
        columns: &[String],
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, RecordingError> {
        if columns.is_empty() || columns.len() > usize::from(u16::MAX) {
            return Err(RecordingError::Format {
                path: path.to_path_buf(),
                problem: format!("{} columns (1 to 65535 can be recorded)", columns.len()),
            });
        }
        let tmp = path.with_extension("mcap.partial");
        let fmt = |e: mcap::McapError| RecordingError::Format {
            path: path.to_path_buf(),
            problem: e.to_string(),
        };
        let f = File::create(&tmp).map_err(|source| RecordingError::Io {
            path: tmp.clone(),
            source,
        })?;
        let mut mcap = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            // Single-threaded: the multithreaded encoder takes a lock on every message
            // written (18 % of a collection's time, measured), and a multi-loop launch
            // already compresses its loops' recordings side by side.
            .compression_threads(0)
            .profile("ros2")
            .library(concat!("hamnet ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::with_capacity(1 << 16, f))
            .map_err(fmt)?;
        mcap.write_metadata(&mcap::records::Metadata {
            name: "hamnet".into(),
            metadata,
        })
        .map_err(fmt)?;
        let loop_schema: String = columns
            .iter()
            .map(|c| format!("float64 {}\n", field_name(c)))
            .collect();
        let loop_schema_id = mcap
            .add_schema(
                "hamnet_msgs/msg/LoopState",
                "ros2msg",
                loop_schema.as_bytes(),
            )
            .map_err(fmt)?;
        let mut meta = BTreeMap::new();
        meta.insert("columns".to_string(), columns.join(","));
        meta.insert("codec".to_string(), row_blocks::CODEC.to_string());
        let rows_schema_id = mcap
            .add_schema(
                ROWS_SCHEMA,
                "ros2msg",
                b"# One block of rows in hamnet's lossless codec (io/src/row_blocks.rs); `hamnet export` decodes it\nuint8[] block\n",
            )
            .map_err(fmt)?;
        let rows_channel = mcap
            .add_channel(rows_schema_id, ROWS_TOPIC, "cdr", &meta)
            .map_err(fmt)?;
        meta.remove("codec");
        meta.insert("period".to_string(), VIEW_PERIOD.to_string());
        let view_channel = mcap
            .add_channel(loop_schema_id, VIEW_TOPIC, "cdr", &meta)
            .map_err(fmt)?;
        let packet_schema = "uint64 seq\nuint64 sample_index\nfloat64 t_sample\nfloat64 delay\n\
            float64 t_arrival\nuint64 apply_tick\nfloat64 t_applied\nuint64 fate\n\
            float64 delivery_error_us\nfloat64[] y\n\
            # apply_tick = 2^64-1 and NaN times mean unknown; fate: 0 applied, 1 dropped, 2 in flight at the end, 3 lost\n";
        let packet_schema_id = mcap
            .add_schema(
                "hamnet_msgs/msg/Packet",
                "ros2msg",
                packet_schema.as_bytes(),
            )
            .map_err(fmt)?;
        let packet_channel = mcap
            .add_channel(packet_schema_id, PACKET_TOPIC, "cdr", &BTreeMap::new())
            .map_err(fmt)?;
        let actuation_channel = mcap
            .add_channel(packet_schema_id, ACTUATION_TOPIC, "cdr", &BTreeMap::new())
            .map_err(fmt)?;
        Ok(Self {
            mcap,
            rows_channel,
            view_channel,
            packet_channel,
            actuation_channel,
            width: columns.len(),
            sequence: 0,
            buf: Vec::with_capacity(4 + 8 * columns.len()),
            encoded: Vec::new(),
            block: (0..columns.len())
                .map(|_| Vec::with_capacity(row_blocks::block_rows(columns.len())))
                .collect(),
            block_t0: 0.0,
            work: Vec::with_capacity(row_blocks::block_rows(columns.len())),
            view_bucket: None,
            unviewed: None,
            tmp,
            path: path.to_path_buf(),
            finished: false,
        })
    }

    fn fmt_err(&self, e: mcap::McapError) -> RecordingError {
        match e {
            mcap::McapError::Io(source) => RecordingError::Io {
                path: self.tmp.clone(),
                source,
            },
            e => RecordingError::Format {
                path: self.path.clone(),
                problem: e.to_string(),
            },
        }
    }

    fn write(&mut self, channel: u16, t: f64) -> Result<(), RecordingError> {
        let time = seconds_to_ns(t);
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        let r = self.mcap.write_to_known_channel(&header, &self.buf);
        r.map_err(|e| self.fmt_err(e))
    }

    /// Records one per-tick row (t first, the recording's columns).
    pub fn row(&mut self, row: &[f64]) -> Result<(), RecordingError> {
        if row.len() != self.width {
            return Err(RecordingError::Format {
                path: self.path.clone(),
                problem: format!("a row of {} values for {} columns", row.len(), self.width),
            });
        }
        if self.block[0].is_empty() {
            self.block_t0 = row[0];
        }
        for (col, &v) in self.block.iter_mut().zip(row) {
            col.push(v);
        }
        if self.block[0].len() == row_blocks::block_rows(self.width) {
            self.write_block()?;
        }
        // The viewers' copy: the first row of each VIEW_PERIOD (non-finite t: every row).
        let bucket = (row[0] / VIEW_PERIOD + 1e-6).floor();
        let bucket = bucket.is_finite().then_some(bucket as i64);
        if bucket.is_none() || bucket != self.view_bucket {
            self.view_bucket = bucket;
            self.unviewed = None;
            self.view_row(row)
        } else {
            match &mut self.unviewed {
                Some(last) => last.copy_from_slice(row),
                None => self.unviewed = Some(row.to_vec()),
            }
            Ok(())
        }
    }

    fn view_row(&mut self, row: &[f64]) -> Result<(), RecordingError> {
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_LE);
        for v in row {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
        self.write(self.view_channel, row[0])
    }

    /// Writes the block so far as one `/rows` message.
    fn write_block(&mut self) -> Result<(), RecordingError> {
        if self.block[0].is_empty() {
            return Ok(());
        }
        row_blocks::encode(&self.block, &mut self.work, &mut self.encoded);
        for col in &mut self.block {
            col.clear();
        }
        // CDR of `uint8[] block`: the encapsulation header, a u32 length, the bytes.
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_LE);
        self.buf
            .extend_from_slice(&(self.encoded.len() as u32).to_le_bytes());
        self.buf.extend_from_slice(&self.encoded);
        self.write(self.rows_channel, self.block_t0)
    }

    /// Records one packet (logged at its sampling instant).
    fn packet_to(&mut self, channel: u16, p: &PacketEntry) -> Result<(), RecordingError> {
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_LE);
        let b = &mut self.buf;
        b.extend_from_slice(&p.seq.to_le_bytes());
        b.extend_from_slice(&p.sample_index.to_le_bytes());
        b.extend_from_slice(&p.t_sample.to_le_bytes());
        b.extend_from_slice(&p.delay.to_le_bytes());
        b.extend_from_slice(&p.t_arrival.to_le_bytes());
        b.extend_from_slice(&p.apply_tick.unwrap_or(NONE_U64).to_le_bytes());
        b.extend_from_slice(&p.t_applied.unwrap_or(f64::NAN).to_le_bytes());
        b.extend_from_slice(&p.fate.code().to_le_bytes());
        b.extend_from_slice(&p.delivery_error_us.unwrap_or(f64::NAN).to_le_bytes());
        // A CDR sequence: u32 length (at a 4-aligned offset), then 8-aligned f64s.
        b.extend_from_slice(&(p.y.len() as u32).to_le_bytes());
        b.extend_from_slice(&[0u8; 4]);
        for v in &p.y {
            b.extend_from_slice(&v.to_le_bytes());
        }
        self.write(channel, p.t_sample)
    }

    /// Appends a packet of the sensor channel.
    pub fn packet(&mut self, p: &PacketEntry) -> Result<(), RecordingError> {
        self.packet_to(self.packet_channel, p)
    }

    /// Appends a packet of the actuation channel.
    pub fn actuation_packet(&mut self, p: &PacketEntry) -> Result<(), RecordingError> {
        self.packet_to(self.actuation_channel, p)
    }

    /// Completes the file (the last block and view row, summary, footer) and gives it its
    /// final name.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.write_block()?;
        if let Some(last) = self.unviewed.take() {
            self.view_row(&last)?;
        }
        let r = self.mcap.finish();
        r.map_err(|e| self.fmt_err(e))?;
        // Complete: kept (under its temporary name) even if the rename fails.
        self.finished = true;
        std::fs::rename(&self.tmp, &self.path).map_err(|source| RecordingError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Abandons the file (removes the partial one).
    pub fn abandon(self) {
        drop(self);
    }
}

/// How a recording holds its rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RowChannel {
    /// `/rows`: blocks of [`row_blocks`].
    Blocks(u16),
    /// `/loop` (recordings from before `/rows`): one CDR message per row.
    PerRow(u16),
}

impl RowChannel {
    fn id(self) -> u16 {
        match self {
            RowChannel::Blocks(id) | RowChannel::PerRow(id) => id,
        }
    }
}

/// Reads a recording from the start, entry by entry, in bounded memory.
pub struct RecordingReader {
    file: File,
    reader: mcap::sans_io::linear_reader::LinearReader,
    path: PathBuf,
    rows_channel: Option<RowChannel>,
    packet_channel: Option<u16>,
    actuation_channel: Option<u16>,
    columns: Vec<String>,
    metadata: BTreeMap<String, String>,
    /// Entries read ahead while looking for the channels and the metadata.
    ahead: std::collections::VecDeque<Entry>,
    /// The `/rows` block being handed out, and the next row of it.
    block: Vec<Vec<f64>>,
    block_next: usize,
}

impl std::fmt::Debug for RecordingReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingReader")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

fn u64_at(d: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(d[at..at + 8].try_into().expect("8 bytes"))
}

fn f64_at(d: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(d[at..at + 8].try_into().expect("8 bytes"))
}

impl RecordingReader {
    /// Opens `path` and reads up to its first entry (metadata and channels come first).
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let file = File::open(path).map_err(|source| RecordingError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut r = Self {
            file,
            reader: mcap::sans_io::linear_reader::LinearReader::new(),
            path: path.to_path_buf(),
            rows_channel: None,
            packet_channel: None,
            actuation_channel: None,
            columns: Vec::new(),
            metadata: BTreeMap::new(),
            ahead: Default::default(),
            block: Vec::new(),
            block_next: 0,
        };
        while r.rows_channel.is_none() || r.packet_channel.is_none() || r.metadata.is_empty() {
            match r.read_entry()? {
                Some(e) => r.ahead.push_back(e),
                None => break,
            }
        }
        if r.rows_channel.is_none() || r.metadata.is_empty() {
            return Err(
                r.bad("not a hamnet recording (no /rows or /loop channel, or no hamnet metadata)")
            );
        }
        Ok(r)
    }

    fn bad(&self, problem: &str) -> RecordingError {
        RecordingError::Format {
            path: self.path.clone(),
            problem: problem.to_string(),
        }
    }

    /// The per-tick columns (t first).
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// The `hamnet` metadata (kind, scenario, every).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// The next entry, or None at the end.
    pub fn next_entry(&mut self) -> Result<Option<Entry>, RecordingError> {
        if let Some(e) = self.ahead.pop_front() {
            return Ok(Some(e));
        }
        self.read_entry()
    }

    fn read_entry(&mut self) -> Result<Option<Entry>, RecordingError> {
        use mcap::sans_io::linear_reader::LinearReadEvent;
        loop {
            if let Some(first) = self.block.first() {
                if self.block_next < first.len() {
                    let i = self.block_next;
                    self.block_next += 1;
                    return Ok(Some(Entry::Row(self.block.iter().map(|c| c[i]).collect())));
                }
            }
            let Some(event) = self.reader.next_event() else {
                return Ok(None);
            };
            let event = event.map_err(|e| RecordingError::Format {
                path: self.path.clone(),
                problem: e.to_string(),
            })?;
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    let n = self.file.read(buf).map_err(|source| RecordingError::Io {
                        path: self.path.clone(),
                        source,
                    })?;
                    self.reader.notify_read(n);
                }
                LinearReadEvent::Record { opcode, data } => {
                    let rec =
                        mcap::parse_record(opcode, data).map_err(|e| RecordingError::Format {
                            path: self.path.clone(),
                            problem: e.to_string(),
                        })?;
                    match rec {
                        mcap::records::Record::Channel(c) => {
                            let columns = || -> Vec<String> {
                                c.metadata
                                    .get("columns")
                                    .map(|s| s.split(',').map(str::to_string).collect())
                                    .unwrap_or_default()
                            };
                            if c.topic == ROWS_TOPIC || c.topic == LOOP_TOPIC {
                                // The summary section repeats the channels: same id.
                                if self.rows_channel.is_some_and(|r| r.id() != c.id) {
                                    return Err(self.bad(
                                        "two channels of rows (/rows and /loop, or one twice)",
                                    ));
                                }
                                if c.topic == ROWS_TOPIC {
                                    let codec = c.metadata.get("codec").map(String::as_str);
                                    if !codec.is_some_and(|c| row_blocks::CODECS_READ.contains(&c))
                                    {
                                        return Err(self.bad(&format!(
                                            "its /rows channel is in the codec {codec:?}, this hamnet reads {:?}",
                                            row_blocks::CODECS_READ
                                        )));
                                    }
                                    self.rows_channel = Some(RowChannel::Blocks(c.id));
                                } else {
                                    self.rows_channel = Some(RowChannel::PerRow(c.id));
                                }
                                self.columns = columns();
                            } else if c.topic == PACKET_TOPIC {
                                self.packet_channel = Some(c.id);
                            } else if c.topic == ACTUATION_TOPIC {
                                self.actuation_channel = Some(c.id);
                            }
                        }
                        mcap::records::Record::Metadata(m) if m.name == "hamnet" => {
                            self.metadata = m.metadata;
                        }
                        mcap::records::Record::Message { header, data } => {
                            let d = &data[..];
                            if self.rows_channel == Some(RowChannel::Blocks(header.channel_id)) {
                                let bad = |problem: String| RecordingError::Format {
                                    path: self.path.clone(),
                                    problem,
                                };
                                // A failed block hands out nothing more.
                                self.block.clear();
                                let body = d
                                    .get(8..)
                                    .filter(|b| {
                                        d[..4] == CDR_LE
                                            && u32::from_le_bytes(
                                                d[4..8].try_into().expect("4 bytes"),
                                            )
                                                as usize
                                                == b.len()
                                    })
                                    .ok_or_else(|| {
                                        bad("a /rows message that is not one CDR byte array".into())
                                    })?;
                                row_blocks::decode(body, &mut self.block)
                                    .map_err(|e| bad(e.to_string()))?;
                                if self.block.len() != self.columns.len() {
                                    self.block.clear();
                                    return Err(bad(
                                        "a /rows block with the wrong number of columns".into(),
                                    ));
                                }
                                self.block_next = 0;
                                continue;
                            }
                            if self.rows_channel == Some(RowChannel::PerRow(header.channel_id)) {
                                let n = self.columns.len();
                                if d.len() != 4 + 8 * n {
                                    return Err(RecordingError::Format {
                                        path: self.path.clone(),
                                        problem: "a /loop message of the wrong size".into(),
                                    });
                                }
                                return Ok(Some(Entry::Row(
                                    (0..n).map(|i| f64_at(d, 4 + 8 * i)).collect(),
                                )));
                            }
                            if Some(header.channel_id) == self.actuation_channel {
                                return decode_packet(d)
                                    .map(|p| Some(Entry::ActuationPacket(p)))
                                    .map_err(|problem| RecordingError::Format {
                                        path: self.path.clone(),
                                        problem: problem.into(),
                                    });
                            }
                            if Some(header.channel_id) == self.packet_channel {
                                return decode_packet(d).map(|p| Some(Entry::Packet(p))).map_err(
                                    |problem| RecordingError::Format {
                                        path: self.path.clone(),
                                        problem: problem.into(),
                                    },
                                );
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
}

/// Decodes a `/packets` message (CDR, see the schema written by the writer).
fn decode_packet(d: &[u8]) -> Result<PacketEntry, &'static str> {
    let fixed = 4 + 9 * 8 + 8;
    if d.len() < fixed {
        return Err("a /packets message too short");
    }
    let n = u32::from_le_bytes(d[4 + 72..4 + 76].try_into().expect("4 bytes")) as usize;
    if d.len() != fixed + 8 * n {
        return Err("a /packets message of the wrong size");
    }
    let opt_f = |v: f64| (!v.is_nan()).then_some(v);
    let apply = u64_at(d, 4 + 40);
    Ok(PacketEntry {
        seq: u64_at(d, 4),
        sample_index: u64_at(d, 12),
        t_sample: f64_at(d, 20),
        delay: f64_at(d, 28),
        t_arrival: f64_at(d, 36),
        apply_tick: (apply != NONE_U64).then_some(apply),
        t_applied: opt_f(f64_at(d, 52)),
        fate: PacketFate::from_code(u64_at(d, 60)).ok_or("a packet with an unknown fate")?,
        delivery_error_us: opt_f(f64_at(d, 68)),
        y: (0..n).map(|i| f64_at(d, fixed + 8 * i)).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn messages_per_topic(path: &Path) -> BTreeMap<String, usize> {
        let bytes = std::fs::read(path).unwrap();
        let mut n = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            *n.entry(m.unwrap().channel.topic.clone()).or_insert(0) += 1;
        }
        n
    }

    #[test]
    fn viewers_get_one_row_per_view_period_and_the_last_while_rows_holds_every_row() {
        let path = std::env::temp_dir().join(format!("hamnet-view-{}.mcap", std::process::id()));
        let cols: Vec<String> = ["t", "q"].iter().map(|s| s.to_string()).collect();
        let mut meta = BTreeMap::new();
        meta.insert("kind".to_string(), "sim".to_string());
        let mut w = RecordingWriter::create(&path, &cols, meta).unwrap();
        // 1 ms rows over 10.0005 s: 10 s / VIEW_PERIOD + 1 buckets, and a last row inside one.
        for k in 0..=10_000u32 {
            w.row(&[f64::from(k) * 1e-3, 0.5]).unwrap();
        }
        w.row(&[10.0005, 0.25]).unwrap();
        w.finish().unwrap();
        let n = messages_per_topic(&path);
        let buckets = (10.0 / VIEW_PERIOD).round() as usize + 1;
        assert_eq!(n[VIEW_TOPIC], buckets + 1);
        assert!(
            !n.contains_key(LOOP_TOPIC),
            "/loop is the old recordings' topic"
        );
        assert_eq!(n[ROWS_TOPIC], 10_002usize.div_ceil(row_blocks::BLOCK_ROWS));
        let mut r = RecordingReader::open(&path).unwrap();
        let mut rows = 0;
        let mut last = Vec::new();
        while let Some(Entry::Row(row)) = r.next_entry().unwrap() {
            rows += 1;
            last = row;
        }
        assert_eq!(
            rows, 10_002,
            "readers see every row once, not the viewers' copy too"
        );
        assert_eq!(last, vec![10.0005, 0.25]);
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn a_recording_from_before_rows_existed_reads_its_rows_from_loop() {
        let path = std::env::temp_dir().join(format!("hamnet-old-{}.mcap", std::process::id()));
        let mut w = mcap::WriteOptions::new()
            .create(BufWriter::new(File::create(&path).unwrap()))
            .unwrap();
        let mut meta = BTreeMap::new();
        meta.insert("kind".to_string(), "sim".to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "hamnet".into(),
            metadata: meta,
        })
        .unwrap();
        let schema = w
            .add_schema(
                "hamnet_msgs/msg/LoopState",
                "ros2msg",
                b"float64 t\nfloat64 q\n",
            )
            .unwrap();
        let mut cm = BTreeMap::new();
        cm.insert("columns".to_string(), "t,q".to_string());
        let ch = w.add_channel(schema, LOOP_TOPIC, "cdr", &cm).unwrap();
        w.add_channel(schema, PACKET_TOPIC, "cdr", &BTreeMap::new())
            .unwrap();
        for k in 0..3u32 {
            let mut d = CDR_LE.to_vec();
            d.extend_from_slice(&(f64::from(k) * 1e-3).to_le_bytes());
            d.extend_from_slice(&f64::from(k).to_le_bytes());
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k,
                log_time: u64::from(k) * 1_000_000,
                publish_time: u64::from(k) * 1_000_000,
            };
            w.write_to_known_channel(&header, &d).unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let mut r = RecordingReader::open(&path).unwrap();
        assert_eq!(r.columns(), ["t".to_string(), "q".to_string()]);
        let mut got = Vec::new();
        while let Some(Entry::Row(row)) = r.next_entry().unwrap() {
            got.push(row);
        }
        assert_eq!(got, vec![vec![0.0, 0.0], vec![1e-3, 1.0], vec![2e-3, 2.0]]);
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn a_recording_reads_back_its_rows_and_packets_bit_for_bit() {
        let path = std::env::temp_dir().join(format!("hamnet-rec-{}.mcap", std::process::id()));
        let cols: Vec<String> = ["t", "q", "p", "H1"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let mut meta = BTreeMap::new();
        meta.insert("kind".to_string(), "sim".to_string());
        let mut w = RecordingWriter::create(&path, &cols, meta).unwrap();
        let rows: Vec<Vec<f64>> = (0..5000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                vec![t, t.sin(), t.cos() * 1e-300, f64::MIN_POSITIVE * k as f64]
            })
            .collect();
        for r in &rows {
            w.row(r).unwrap();
        }
        let p = PacketEntry {
            seq: 3,
            sample_index: 7,
            t_sample: 1.4,
            delay: 0.05,
            t_arrival: 1.45,
            apply_tick: Some(1450),
            t_applied: None,
            fate: PacketFate::Dropped,
            delivery_error_us: Some(-3.5),
            y: vec![0.25, -1.0],
        };
        w.packet(&p).unwrap();
        let act = PacketEntry {
            seq: 0,
            fate: PacketFate::Lost,
            ..p.clone()
        };
        w.actuation_packet(&act).unwrap();
        assert!(!path.exists(), "the final name appears only when complete");
        w.finish().unwrap();
        let mut r = RecordingReader::open(&path).unwrap();
        assert_eq!(r.columns(), cols.as_slice());
        assert_eq!(r.metadata()["kind"], "sim");
        let mut got = Vec::new();
        let mut packets = Vec::new();
        let mut actuation = Vec::new();
        while let Some(e) = r.next_entry().unwrap() {
            match e {
                Entry::Row(row) => got.push(row),
                Entry::Packet(p) => packets.push(p),
                Entry::ActuationPacket(p) => actuation.push(p),
            }
        }
        assert_eq!(actuation, vec![act]);
        assert_eq!(got.len(), rows.len());
        for (a, b) in got.iter().zip(&rows) {
            assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        assert_eq!(packets, vec![p]);
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn a_recording_dropped_unfinished_leaves_no_partial_file() {
        let path =
            std::env::temp_dir().join(format!("hamnet-rec-dropped-{}.mcap", std::process::id()));
        let cols = vec!["t".to_string(), "q".to_string()];
        let mut w = RecordingWriter::create(&path, &cols, BTreeMap::new()).unwrap();
        w.row(&[0.0, 1.0]).unwrap();
        let partial = path.with_extension("mcap.partial");
        assert!(partial.exists());
        drop(w);
        assert!(!partial.exists() && !path.exists());
    }

    #[test]
    fn rows_of_thousands_of_values_are_recorded_in_smaller_blocks_and_read_back() {
        let path =
            std::env::temp_dir().join(format!("hamnet-rec-wide-{}.mcap", std::process::id()));
        let width = 3000;
        assert!(row_blocks::block_rows(width) * width <= row_blocks::MAX_VALUES);
        let cols: Vec<String> = (0..width).map(|i| format!("c{i}")).collect();
        let meta = BTreeMap::from([("kind".to_string(), "sim".to_string())]);
        let mut w = RecordingWriter::create(&path, &cols, meta).unwrap();
        let rows = 2 * row_blocks::block_rows(width) + 5;
        let value = |k: usize, i: usize| (k as f64 * 1e-3).sin() * i as f64;
        for k in 0..rows {
            let row: Vec<f64> = (0..width).map(|i| value(k, i)).collect();
            w.row(&row).unwrap();
        }
        w.finish().unwrap();
        let mut r = RecordingReader::open(&path).unwrap();
        let mut k = 0;
        while let Some(e) = r.next_entry().unwrap() {
            if let Entry::Row(row) = e {
                assert!(row
                    .iter()
                    .enumerate()
                    .all(|(i, v)| v.to_bits() == value(k, i).to_bits()));
                k += 1;
            }
        }
        assert_eq!(k, rows);
        std::fs::remove_file(path).unwrap();
    }
}
