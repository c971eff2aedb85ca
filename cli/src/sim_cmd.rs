//! `hamnet sim`: one run of the reference simulator, or the paper's Tables II and III.

use crate::table_view;
use crate::CliError;
use hamnet::sim::{simulate, Integrator, SimOptions};
use hamnet::{tables, Scenario};
use hamnet_io::{load_any_scenario, AnyScenario};
use std::io::Write;
use std::path::PathBuf;

/// `hamnet sim`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// Scenario file (TOML). Defaults to the embedded paper scenario for --table.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Override a scenario key: --set trigger.sigma=0.5 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// exact (piecewise Taylor series, tol 1e-10), dop853 (piecewise DOP853, the same
    /// tolerance), rk4 (piecewise RK4, step ≤ h/100) or
    /// grid (fixed dt, the distributed emulator's semantics). Default exact; a
    /// multi-loop scenario runs on the grid (its shared medium lives there).
    #[arg(long)]
    pub integrator: Option<Integrator>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Reproduce the paper's Table 2 or 3 instead of one run.
    #[arg(long, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub table: Option<u8>,
    /// Seeds per column of Table 3 (seeds 1..=N).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// Write the run (recording.mcap, metrics.json, scenario.toml) to this directory.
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

/// Runs `hamnet sim`: one run (metrics as text or JSON, the run directory with
/// `--out`) or, with `--table`, Table II or III.
pub fn run_sim(args: &SimArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let integrator = args.integrator.unwrap_or(Integrator::Exact);
    let opts = SimOptions {
        trace: args.out.is_some(),
        ..SimOptions::with(integrator)
    };
    let io = |e: std::io::Error| CliError::Failed(format!("cannot write output: {e}"));
    match args.table {
        Some(2) => {
            let base = scenario_text(args)?;
            let cols = tables::table2(&base, opts).map_err(table_error)?;
            if args.json {
                crate::print_json(out, &cols).map_err(io)?;
            } else {
                write!(out, "{}", table_view::table2_text(&cols, integrator)).map_err(io)?;
            }
            Ok(())
        }
        Some(3) => {
            let base = scenario_text(args)?;
            let cols = tables::table3(&base, opts, args.seeds).map_err(table_error)?;
            if args.json {
                crate::print_json(out, &cols).map_err(io)?;
            } else {
                write!(out, "{}", table_view::table3_text(&cols, integrator)).map_err(io)?;
            }
            Ok(())
        }
        _ => {
            let Some(path) = &args.scenario else {
                return Err(CliError::BadInput(
                    "--scenario FILE is required (or --table 2|3)".into(),
                ));
            };
            let scenario = match load_any_scenario(path, &args.set)? {
                AnyScenario::Single(s) => *s,
                AnyScenario::Multi(ms) => {
                    return crate::multi_sim_cmd::run_multi_sim(&ms, args, out)
                }
            };
            let result = match &args.out {
                Some(dir) => write_run_dir(dir, &scenario, opts)?,
                None => simulate(&scenario, opts).map_err(|e| CliError::Failed(e.to_string()))?,
            };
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

/// Runs the scenario into a run directory: `recording.mcap` (rows streamed as they are
/// made for `grid`; kept until the end for the piecewise integrators, whose rows are
/// interpolated per piece), `metrics.json`, `scenario.toml`.
fn write_run_dir(
    dir: &std::path::Path,
    scenario: &Scenario,
    opts: SimOptions,
) -> Result<hamnet::SimResult, CliError> {
    let io = |e: std::io::Error| CliError::Failed(format!("`{}`: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    std::fs::write(dir.join("scenario.toml"), scenario.to_canonical_toml()).map_err(io)?;
    let path = dir.join(hamnet_io::recording::RECORDING_FILE);
    let mut sink = crate::recording_io::RecordingSink::create(&path, scenario, "sim")?;
    let result = if opts.integrator == Integrator::Grid {
        hamnet::sim::run_grid_into(scenario, &mut sink)
    } else {
        simulate(
            scenario,
            SimOptions {
                trace: true,
                ..opts
            },
        )
        .map(|mut r| {
            if let Some(tr) = r.trace.take() {
                for (k, row) in tr.rows.iter().enumerate() {
                    if hamnet::sim::RowSink::row(&mut sink, k as u64, row).is_break() {
                        break;
                    }
                }
            }
            r
        })
    };
    let result = match (result, sink.error.take()) {
        (_, Some(e)) => Err(CliError::Failed(e)),
        (Err(e), None) => Err(CliError::Failed(e.to_string())),
        (Ok(r), None) => Ok(r),
    };
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            sink.writer.abandon();
            return Err(e);
        }
    };
    let t_end = scenario.experiment.duration;
    for p in &result.packets {
        sink.writer
            .packet(&crate::recording_io::packet_entry(p, t_end))
            .map_err(|e| CliError::Failed(e.to_string()))?;
    }
    for p in &result.actuation_packets {
        sink.writer
            .actuation_packet(&crate::recording_io::packet_entry(p, t_end))
            .map_err(|e| CliError::Failed(e.to_string()))?;
    }
    sink.writer
        .finish()
        .map_err(|e| CliError::Failed(e.to_string()))?;
    std::fs::write(
        dir.join("metrics.json"),
        serde_json::to_string_pretty(&result.metrics).expect("json"),
    )
    .map_err(io)?;
    Ok(result)
}
