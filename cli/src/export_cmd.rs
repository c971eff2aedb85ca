//! `hamnet export DIR --csv`: the CSV files of a run from its recording, on demand —
//! `trace.csv` (t, x1…, x2…, u1…, u2…, H1), and for a launch `plant.csv`,
//! `controller.csv` and `network.csv`, for a simulation `packets.csv`: the columns the
//! run directory used to hold, every float in shortest round-trip form (it parses back
//! to the identical f64). Streamed: memory does not grow with the run. Each file is
//! written under a temporary name and renamed when complete.

use crate::CliError;
use hamnet_io::recording::{Entry, PacketEntry, NETWORK_CSV_COLUMNS, SIM_PACKET_CSV_COLUMNS};
use std::io::{BufWriter, Write};
use std::path::PathBuf;

/// `hamnet export`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// Run directory (from `hamnet sim --out` or `hamnet launch`).
    pub dir: PathBuf,
    /// Write the CSV files (the only format so far; required).
    #[arg(long)]
    pub csv: bool,
    /// Keep every N-th recorded row (packets are always all kept).
    #[arg(long, default_value_t = 1)]
    pub every: u64,
    /// Keep rows and packets from this simulated time on [s].
    #[arg(long)]
    pub from: Option<f64>,
    /// Keep rows and packets up to this simulated time [s].
    #[arg(long)]
    pub to: Option<f64>,
    /// Write into this directory instead of DIR.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// A CSV file being written under a temporary name.
struct CsvFile {
    out: BufWriter<std::fs::File>,
    tmp: PathBuf,
    path: PathBuf,
}

impl CsvFile {
    fn create(path: PathBuf, header: &[String]) -> Result<Self, CliError> {
        let tmp = path.with_extension("csv.partial");
        let f = std::fs::File::create(&tmp)
            .map_err(|e| CliError::Failed(format!("cannot create `{}`: {e}", tmp.display())))?;
        let mut me = Self {
            out: BufWriter::with_capacity(1 << 16, f),
            tmp,
            path,
        };
        me.line(&header.join(","))?;
        Ok(me)
    }

    fn line(&mut self, text: &str) -> Result<(), CliError> {
        writeln!(self.out, "{text}").map_err(|e| self.err(e))
    }

    fn numbers(&mut self, values: &[f64], integer_columns: usize) -> Result<(), CliError> {
        let mut buf = ryu::Buffer::new();
        let mut line = String::with_capacity(24 * values.len());
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            if i < integer_columns {
                line.push_str(&format!("{}", *v as u64));
            } else {
                line.push_str(buf.format(*v));
            }
        }
        self.line(&line)
    }

    fn err(&self, e: std::io::Error) -> CliError {
        CliError::Failed(format!("cannot write `{}`: {e}", self.tmp.display()))
    }

    fn finish(mut self) -> Result<PathBuf, CliError> {
        self.out.flush().map_err(|e| self.err(e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| {
            CliError::Failed(format!("cannot rename to `{}`: {e}", self.path.display()))
        })?;
        Ok(self.path)
    }
}

fn fmt_f64(v: f64) -> String {
    ryu::Buffer::new().format(v).to_string()
}

/// The row of `network.csv` for a packet.
fn network_line(p: &PacketEntry) -> String {
    format!(
        "{},{},{},{},{},{},{},{}",
        p.seq,
        p.sample_index,
        fmt_f64(p.t_sample),
        fmt_f64(p.delay),
        fmt_f64(p.t_arrival),
        p.apply_tick.map_or(String::new(), |t| t.to_string()),
        p.fate.word(),
        p.delivery_error_us.map_or(String::new(), fmt_f64)
    )
}

/// The row of `packets.csv` (simulations) for a packet.
fn packets_line(p: &PacketEntry) -> String {
    let applied = p.t_applied.map_or("dropped".to_string(), fmt_f64);
    let y: Vec<String> = p.y.iter().map(|v| fmt_f64(*v)).collect();
    format!(
        "{},{},{},{},{},{},{}",
        p.seq,
        p.sample_index,
        fmt_f64(p.t_sample),
        fmt_f64(p.delay),
        fmt_f64(p.t_arrival),
        applied,
        y.join(";")
    )
}

/// Writes the CSV files; returns their paths.
pub fn export(args: &ExportArgs) -> Result<Vec<PathBuf>, CliError> {
    if !args.csv {
        return Err(CliError::BadInput("say which format: --csv".into()));
    }
    if args.every == 0 {
        return Err(CliError::BadInput("--every must be ≥ 1".into()));
    }
    for (name, v) in [("--from", args.from), ("--to", args.to)] {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(CliError::BadInput(format!("{name} must be a finite time")));
        }
    }
    let crate::recording_io::OpenRecording {
        reader: mut r,
        scenario,
        layout,
        metadata: meta,
        ..
    } = crate::recording_io::open_recording(&args.dir)?;
    let bad = crate::recording_io::bad_recording;
    let launch = meta.get("kind").map(String::as_str) == Some("launch");
    let out_dir = args.out.clone().unwrap_or_else(|| args.dir.clone());
    std::fs::create_dir_all(&out_dir)
        .map_err(|e| CliError::Failed(format!("cannot create `{}`: {e}", out_dir.display())))?;
    let at = |name: &str| out_dir.join(name);
    let mut trace = CsvFile::create(at("trace.csv"), &layout.merged())?;
    let mut sides = if launch {
        Some((
            CsvFile::create(at("plant.csv"), &layout.plant_columns())?,
            CsvFile::create(at("controller.csv"), &layout.controller_columns())?,
        ))
    } else {
        None
    };
    let names = |cols: &[&str]| cols.iter().map(|c| c.to_string()).collect::<Vec<_>>();
    let mut packets = if launch {
        CsvFile::create(at("network.csv"), &names(&NETWORK_CSV_COLUMNS))?
    } else {
        CsvFile::create(at("packets.csv"), &names(&SIM_PACKET_CSV_COLUMNS))?
    };
    // The actuation channel's packets, when it is networked: actuation.csv (launch) or
    // actuation-packets.csv (sim), the same columns as the sensor channel's file.
    let mut actuation = match (&scenario.actuation, launch) {
        (None, _) => None,
        (Some(_), true) => Some(CsvFile::create(
            at("actuation.csv"),
            &names(&NETWORK_CSV_COLUMNS),
        )?),
        (Some(_), false) => Some(CsvFile::create(
            at("actuation-packets.csv"),
            &names(&SIM_PACKET_CSV_COLUMNS),
        )?),
    };
    let inside = |t: f64| args.from.is_none_or(|f| t >= f) && args.to.is_none_or(|u| t <= u);
    let (n1, n2, m) = (layout.n1(), layout.n2(), layout.m());
    let dt = scenario.experiment.dt;
    let mut n = 0u64;
    let mut side = Vec::new();
    while let Some(e) = r.next_entry().map_err(bad)? {
        match e {
            Entry::Row(row) => {
                let keep = inside(row[0]) && n % args.every == 0;
                n += 1;
                if !keep {
                    continue;
                }
                trace.numbers(&row, 0)?;
                if let Some((plant, ctrl)) = sides.as_mut() {
                    // merged: t, x1 (n1), x2 (n2), u1 (m), u2 (m), H1
                    let tick = (row[0] / dt).round();
                    side.clear();
                    side.extend([tick, row[0]]);
                    side.extend_from_slice(&row[1..1 + n1]);
                    side.extend_from_slice(&row[1 + n1 + n2..1 + n1 + n2 + m]);
                    side.push(row[1 + n1 + n2 + 2 * m]);
                    plant.numbers(&side, 1)?;
                    side.clear();
                    side.extend([tick, row[0]]);
                    side.extend_from_slice(&row[1 + n1..1 + n1 + n2]);
                    side.extend_from_slice(&row[1 + n1 + n2 + m..1 + n1 + n2 + 2 * m]);
                    ctrl.numbers(&side, 1)?;
                }
            }
            Entry::Packet(p) => {
                if inside(p.t_sample) {
                    let line = if launch {
                        network_line(&p)
                    } else {
                        packets_line(&p)
                    };
                    packets.line(&line)?;
                }
            }
            Entry::ActuationPacket(p) => {
                if let Some(file) = actuation.as_mut().filter(|_| inside(p.t_sample)) {
                    let line = if launch {
                        network_line(&p)
                    } else {
                        packets_line(&p)
                    };
                    file.line(&line)?;
                }
            }
        }
    }
    let mut written = vec![trace.finish()?];
    if let Some((plant, ctrl)) = sides {
        written.push(plant.finish()?);
        written.push(ctrl.finish()?);
    }
    written.push(packets.finish()?);
    if let Some(file) = actuation {
        written.push(file.finish()?);
    }
    Ok(written)
}

/// Runs `hamnet export`, printing the files written.
pub fn run_export(args: &ExportArgs, out: &mut dyn Write) -> Result<(), CliError> {
    for f in export(args)? {
        writeln!(out, "wrote {}", f.display()).map_err(|e| CliError::Failed(e.to_string()))?;
    }
    Ok(())
}
