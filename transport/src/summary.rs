//! What each process leaves in the run directory: a CSV trace (written as it goes, flushed
//! every sampling period and on every exit path) and a JSON summary at the end.
//!
//! Files (documented in README): `plant.csv` (tick,t,q/x1…,u1,H1), `controller.csv`
//! (tick,t,x2…,u2…), `network.csv` (one row per transmitted packet), and
//! `<role>.json` ([`ProcessSummary`]). Floats are written with Rust's shortest
//! round-trip formatting, so a CSV value parses back to the identical f64.

use crate::error::RunError;
use crate::role::{Mode, Role};
use crate::stats::{CycleStats, Percentiles};
use hamnet::link::LinkStats;
use serde::{Deserialize, Serialize};
use std::io::{BufWriter, Write};
use std::path::Path;

/// A CSV file written row by row.
pub struct CsvWriter {
    out: BufWriter<std::fs::File>,
    path: std::path::PathBuf,
}

impl CsvWriter {
    pub fn create(path: &Path, header: &[String]) -> Result<Self, RunError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|e| RunError::Io(format!("cannot create `{}`: {e}", dir.display())))?;
        }
        let f = std::fs::File::create(path)
            .map_err(|e| RunError::Io(format!("cannot create `{}`: {e}", path.display())))?;
        let mut w = Self {
            out: BufWriter::with_capacity(1 << 16, f),
            path: path.to_path_buf(),
        };
        w.line(&header.join(","))?;
        Ok(w)
    }

    fn line(&mut self, s: &str) -> Result<(), RunError> {
        writeln!(self.out, "{s}").map_err(|e| RunError::Io(format!("{}: {e}", self.path.display())))
    }

    /// Writes one row of numbers (shortest round-trip formatting).
    pub fn row(&mut self, values: &[f64]) -> Result<(), RunError> {
        let mut buf = ryu::Buffer::new();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.out.write_all(b",")
            } else {
                Ok(())
            }
            .and_then(|_| self.out.write_all(buf.format(*v).as_bytes()))
            .map_err(|e| RunError::Io(format!("{}: {e}", self.path.display())))?;
        }
        self.line("")
    }

    /// Writes a row of already formatted fields.
    pub fn raw(&mut self, fields: &[String]) -> Result<(), RunError> {
        self.line(&fields.join(","))
    }

    pub fn flush(&mut self) -> Result<(), RunError> {
        self.out
            .flush()
            .map_err(|e| RunError::Io(format!("{}: {e}", self.path.display())))
    }
}

impl Drop for CsvWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// The plant's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantFigures {
    pub ise: f64,
    pub iae: f64,
    pub itae: f64,
    pub final_x1: Vec<f64>,
    pub final_h1: f64,
}

/// The network's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkFigures {
    pub link: LinkStats,
    /// Realtime: actual − requested delivery time, over the packets whose requested time
    /// was after the network received their sample.
    pub delivery_error: Percentiles,
    /// Realtime: packets due before the network even had their sample (τ below the IPC
    /// latency, e.g. the undelayed first packet); delivered at once, not in the statistic.
    pub due_before_reception: u64,
    /// One-way IPC latency plant → network (publication to reception).
    pub ipc_sample_latency: Percentiles,
}

/// The controller's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerFigures {
    pub final_x2: Vec<f64>,
    /// One-way IPC latency network → controller.
    pub ipc_delivery_latency: Percentiles,
    /// One-way latency plant → network → controller minus the injected delay.
    pub sample_to_controller_excess: Percentiles,
}

/// `<role>.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessSummary {
    pub role: String,
    pub pid: u32,
    pub run_id: String,
    pub mode: Mode,
    pub scenario_hash: String,
    pub completed: bool,
    /// Last grid tick reached.
    pub ticks: u64,
    pub error: Option<String>,
    pub timing: Option<CycleStats>,
    pub wall_time_s: f64,
    pub plant: Option<PlantFigures>,
    pub network: Option<NetworkFigures>,
    pub controller: Option<ControllerFigures>,
}

impl ProcessSummary {
    pub fn new(role: Role, spec: &crate::session::RunSpec) -> Self {
        Self {
            role: role.name().into(),
            pid: std::process::id(),
            run_id: spec.run_id.clone(),
            mode: spec.mode,
            scenario_hash: spec.scenario_hash.clone(),
            completed: false,
            ticks: 0,
            error: None,
            timing: None,
            wall_time_s: 0.0,
            plant: None,
            network: None,
            controller: None,
        }
    }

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
