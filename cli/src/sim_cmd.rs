//! `hamnet sim`: one run of the reference simulator, or the paper's Tables II and III.

use crate::table_view;
use crate::CliError;
use hamnet::sim::{simulate, Integrator, SimOptions};
use hamnet::{tables, Scenario};
use hamnet_io::load_scenario;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// Scenario file (TOML). Defaults to the embedded paper scenario for --table.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Override a scenario key: --set trigger.sigma=0.5 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// exact (piecewise Dormand–Prince, tol 1e-10), rk4 (piecewise RK4, step ≤ h/100) or
    /// grid (fixed dt, the distributed emulator's semantics).
    #[arg(long, default_value = "exact")]
    pub integrator: Integrator,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Reproduce the paper's Table 2 or 3 instead of one run.
    #[arg(long, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub table: Option<u8>,
    /// Seeds per column of Table 3 (seeds 1..=N).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// Write the run (metrics.json, trace.csv, packets.csv, scenario.toml) to this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn scenario_text(args: &SimArgs) -> Result<String, CliError> {
    match &args.scenario {
        Some(p) => std::fs::read_to_string(p).map_err(|e| {
            CliError::BadInput(format!("cannot read scenario `{}`: {e}", p.display()))
        }),
        None => Ok(hamnet::PAPER_SCENARIO.to_string()),
    }
}

pub fn run_sim(args: &SimArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let opts = SimOptions {
        trace: args.out.is_some(),
        ..SimOptions::with(args.integrator)
    };
    let io = |e: std::io::Error| CliError::Failed(format!("cannot write output: {e}"));
    match args.table {
        Some(2) => {
            let base = scenario_text(args)?;
            let cols = tables::table2(&base, opts).map_err(table_error)?;
            if args.json {
                crate::print_json(out, &cols).map_err(io)?;
            } else {
                write!(out, "{}", table_view::table2_text(&cols, args.integrator)).map_err(io)?;
            }
            Ok(())
        }
        Some(3) => {
            let base = scenario_text(args)?;
            let cols = tables::table3(&base, opts, args.seeds).map_err(table_error)?;
            if args.json {
                crate::print_json(out, &cols).map_err(io)?;
            } else {
                write!(out, "{}", table_view::table3_text(&cols, args.integrator)).map_err(io)?;
            }
            Ok(())
        }
        _ => {
            let Some(path) = &args.scenario else {
                return Err(CliError::BadInput(
                    "--scenario FILE is required (or --table 2|3)".into(),
                ));
            };
            let scenario = load_scenario(path, &args.set)?;
            let result = simulate(&scenario, opts).map_err(|e| CliError::Failed(e.to_string()))?;
            if let Some(dir) = &args.out {
                write_run_dir(dir, &scenario, &result).map_err(io)?;
            }
            if args.json {
                let mut v = serde_json::to_value(&result.metrics).expect("json");
                v["scenario_hash"] = scenario.hash().to_string().into();
                crate::print_json(out, &v).map_err(io)?;
            } else {
                write!(out, "{}", table_view::metrics_text(&result.metrics)).map_err(io)?;
            }
            Ok(())
        }
    }
}

fn table_error(e: tables::TableError) -> CliError {
    match e {
        tables::TableError::Scenario(s) => s.into(),
        other => CliError::Failed(other.to_string()),
    }
}

/// A run directory: what `hamnet report` (and a person) reads.
fn write_run_dir(
    dir: &std::path::Path,
    scenario: &Scenario,
    r: &hamnet::SimResult,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("scenario.toml"), scenario.to_canonical_toml())?;
    std::fs::write(
        dir.join("metrics.json"),
        serde_json::to_string_pretty(&r.metrics).expect("json"),
    )?;
    if let Some(tr) = &r.trace {
        std::fs::write(dir.join("trace.csv"), tr.to_csv())?;
    }
    let mut packets = String::from("seq,sample_index,t_sample,delay,t_arrival,t_applied,y\n");
    for p in &r.packets {
        let applied = p
            .t_applied
            .map_or("dropped".to_string(), |t| format!("{t:e}"));
        let y: Vec<String> = p.y.iter().map(|v| format!("{v:e}")).collect();
        packets.push_str(&format!(
            "{},{},{:e},{:e},{:e},{},{}\n",
            p.seq,
            p.sample_index,
            p.t_sample,
            p.delay,
            p.t_arrival,
            applied,
            y.join(";")
        ));
    }
    std::fs::write(dir.join("packets.csv"), packets)
}
