//! Reading a run directory (from `hamnet sim --out` or `hamnet launch`): the trace, the
//! packet log and the metrics, whichever of the two wrote it.

use crate::CliError;
use hamnet::sim::{Trace, TraceLayout};
use std::path::Path;

/// One transmitted packet, as either writer logs it.
#[derive(Debug, Clone, PartialEq)]
pub struct PacketRow {
    pub t_sample: f64,
    pub delay: f64,
    pub t_arrival: f64,
    pub applied: bool,
}

pub struct RunDir {
    pub trace: Trace,
    /// The trace layout of the run's loop (from its `scenario.toml`).
    pub layout: TraceLayout,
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

fn read_packets(path: &Path) -> Result<Vec<PacketRow>, CliError> {
    let text = read(path)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        header.iter().position(|h| *h == name).ok_or_else(|| {
            CliError::BadInput(format!("`{}` has no `{name}` column", path.display()))
        })
    };
    let (ts, d, ta) = (col("t_sample")?, col("delay")?, col("t_arrival")?);
    let fate = header.iter().position(|h| *h == "fate");
    let applied_at = header.iter().position(|h| *h == "t_applied");
    let num = |s: &str| {
        s.parse::<f64>()
            .map_err(|e| CliError::BadInput(format!("`{}`: `{s}`: {e}", path.display())))
    };
    lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let applied = match (fate, applied_at) {
                (Some(i), _) => f.get(i) == Some(&"applied"),
                (None, Some(i)) => f.get(i).is_some_and(|v| *v != "dropped" && !v.is_empty()),
                _ => true,
            };
            Ok(PacketRow {
                t_sample: num(f.get(ts).copied().unwrap_or(""))?,
                delay: num(f.get(d).copied().unwrap_or(""))?,
                t_arrival: num(f.get(ta).copied().unwrap_or(""))?,
                applied,
            })
        })
        .collect()
}

impl RunDir {
    pub fn open(dir: &Path) -> Result<Self, CliError> {
        if !dir.is_dir() {
            return Err(CliError::BadInput(format!(
                "`{}` is not a run directory",
                dir.display()
            )));
        }
        let scenario_path = dir.join("scenario.toml");
        let scenario = hamnet::Scenario::from_toml_str(&read(&scenario_path)?, &[])
            .map_err(|e| CliError::BadInput(format!("`{}`: {e}", scenario_path.display())))?;
        let layout = TraceLayout::new(&scenario.build_plant()?, &scenario.build_controller()?);
        let trace = read_trace(&dir.join("trace.csv"))?;
        if trace.columns != layout.merged() {
            return Err(CliError::BadInput(format!(
                "`{}/trace.csv` has the columns {:?}, its scenario's layout is {:?}",
                dir.display(),
                trace.columns,
                layout.merged()
            )));
        }
        let packets = if dir.join("network.csv").exists() {
            read_packets(&dir.join("network.csv"))?
        } else if dir.join("packets.csv").exists() {
            read_packets(&dir.join("packets.csv"))?
        } else {
            Vec::new()
        };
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
            trace,
            layout,
            packets,
            metrics,
            manifest,
        })
    }
}
