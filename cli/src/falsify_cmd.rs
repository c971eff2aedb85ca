//! `hamnet falsify`: a seeded, budgeted search for a trajectory that does not converge
//! (initial states over energy levels, worst-case delay sequences within [τm, τM], the
//! first packet's phase), next to what `certify` proves. Exit 5 when one is found.

use crate::CliError;
use hamnet::falsify::{falsify, Budget, FalsifyError};
use std::io::Write;
use std::path::PathBuf;

/// `hamnet falsify`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct FalsifyArgs {
    /// Scenario file (TOML).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Override a scenario key: --set trigger.sigma=0.5 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Candidate runs.
    #[arg(long, default_value_t = Budget::default().runs)]
    pub runs: usize,
    /// Seed of the search.
    #[arg(long, default_value_t = Budget::default().seed)]
    pub seed: u64,
    /// Horizon of each run [s].
    #[arg(long, default_value_t = Budget::default().horizon, allow_negative_numbers = true)]
    pub horizon: f64,
    /// Largest initial plant energy H1 tried.
    #[arg(long, default_value_t = Budget::default().max_energy, allow_negative_numbers = true)]
    pub max_energy: f64,
    /// "Does not converge" means ‖∇H(ξ(T))‖ above this.
    #[arg(long, default_value_t = Budget::default().tolerance, allow_negative_numbers = true)]
    pub tolerance: f64,
    /// Write the scenario of the worst candidate here (TOML).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `hamnet falsify`; a counterexample found is [`CliError::Falsified`] (exit 5).
pub fn run_falsify(args: &FalsifyArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let s = hamnet_io::load_scenario(&args.scenario, &args.set)?;
    let budget = Budget {
        runs: args.runs,
        seed: args.seed,
        horizon: args.horizon,
        max_energy: args.max_energy,
        tolerance: args.tolerance,
    };
    let f = falsify(&s, budget).map_err(|e| match e {
        FalsifyError::Simulation { .. } => CliError::Failed(e.to_string()),
        e => CliError::BadInput(e.to_string()),
    })?;
    if let Some(path) = &args.out {
        std::fs::write(path, &f.worst_scenario)
            .map_err(|e| CliError::Failed(format!("cannot write `{}`: {e}", path.display())))?;
    }
    let io = |e: std::io::Error| CliError::Failed(e.to_string());
    if args.json {
        crate::print_json(out, &f).map_err(io)?;
    } else {
        let w = &f.worst;
        writeln!(
            out,
            "{} of {} candidates did not converge (‖∇H(T)‖ > {:e} at T = {} s; seed {})",
            f.counterexamples, f.runs, args.tolerance, args.horizon, args.seed
        )
        .map_err(io)?;
        writeln!(
            out,
            "worst: candidate {} from x0 = {:?} (H1 = {:.4}), delays {:?}, first packet {}: ‖∇H(T)‖ = {:.3e}, H1(T) = {:.3e}",
            w.index,
            w.x0,
            w.initial_energy,
            w.pattern,
            if w.first_packet_undelayed { "undelayed" } else { "delayed" },
            w.final_gradient,
            w.final_h1
        )
        .map_err(io)?;
        if let Some(path) = &args.out {
            writeln!(out, "its scenario: {}", path.display()).map_err(io)?;
        }
    }
    if f.counterexamples > 0 {
        return Err(CliError::Falsified(format!(
            "{} of {} candidates did not converge",
            f.counterexamples, f.runs
        )));
    }
    Ok(())
}
