//! `hamnet launch`: certify, then start plant, network and controller as three OS
//! processes with a fresh run id, supervise them, collect their traces and compare the
//! run with the in-process reference simulation.
//!
//! Exit status: 0 the run completed; 1 it failed (a process died, hung or refused its
//! peers); 2 bad input; 3 refused because the configuration is not certified.

mod collect;
mod multi;
mod reference_rows;
mod supervise;

use crate::CliError;
use certify::certificate::{check_scenario, Report};
use certify::{Form, Verdict};
use collect::{collect, Comparison};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use transport::{Mode, Role, RunId};

/// Certify, then run plant, network and controller as three processes over iceoryx2.
#[derive(Debug, Clone, clap::Args)]
pub struct LaunchArgs {
    /// Scenario file (TOML).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Override a scenario key: --set trigger.sigma=0.5 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// lockstep (virtual time, bit-identical to `sim --integrator grid`) or realtime.
    #[arg(long, value_enum, default_value = "lockstep")]
    pub mode: Mode,
    /// Realtime speed factor.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Realtime: the stated tolerance, as a fraction: ISE, IAE and ITAE within this
    /// relative difference of the grid reference (exit 4 outside it). Lock-step runs are
    /// held to bit-identity instead and refuse this option.
    #[arg(long, value_name = "FRACTION")]
    pub tolerance: Option<f64>,
    /// Run directory (default runs/<run-id>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run id (default: generated, unique per launch).
    #[arg(long)]
    pub run: Option<RunId>,
    /// Launch even if certify does not certify the configuration (recorded in run.json).
    #[arg(long)]
    pub uncertified: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// No live status line.
    #[arg(long)]
    pub quiet: bool,
    /// Realtime: run the three processes under SCHED_FIFO with this priority (1–99).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// Record every N-th tick's row (and the last); packets and events are always all
    /// recorded. 1 records every tick.
    #[arg(long, default_value_t = 1)]
    pub trace_every: u64,
    /// Let idle CPUs enter deep idle states during the run (saves power, slows
    /// wake-ups). By default each process requests a 0 µs CPU wake-up latency.
    #[arg(long)]
    pub allow_cpu_idle: bool,
    /// Directory of the plant/network/controller binaries (default: next to `hamnet`,
    /// or $HAMNET_BIN_DIR).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
}

/// The whole command's wall time by phase (s): what `wall_time_s` is made of, so a slow
/// launch says whether the certificate, the processes or the collection was slow.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Phases {
    /// Loading the scenario and the certificate gate (Clarabel and the re-check).
    pub certify_s: f64,
    /// Writing the run directory's scenario and preparing the launch.
    pub prepare_s: f64,
    /// Starting, running and stopping the three processes (the reference runs beside them
    /// in lock-step).
    pub processes_s: f64,
    /// After the processes ended: waiting for the reference and the merge of the traces
    /// (lock-step: they run beside the processes), or running them (realtime).
    pub reference_wait_s: f64,
    /// Finishing the recording (the packets), the metrics and the comparison.
    pub collect_s: f64,
}

/// Sets its flag when dropped (also while unwinding).
struct SetOnDrop<'a>(&'a std::sync::atomic::AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::Release);
    }
}

/// The gate's record in run.json.
#[derive(Debug, Clone, Serialize)]
pub struct Gate {
    /// The certificate's verdict: certified, infeasible, undecided or not-covered.
    pub verdict: Verdict,
    /// The stability condition checked: local (Hessian at the equilibrium) or global
    /// (every vertex of the Hessian polytope).
    pub condition: hamnet::Condition,
    /// What a certificate proves for this loop and condition.
    pub proves: String,
    /// The form that gave the verdict: `xi` (the Lyapunov–Krasovskii functional) or
    /// `lifted` (the exact sampled-data model; the gate tries it where Ξ does not certify).
    pub form: certify::Form,
    /// Worst re-verified eigenvalue margin of the LMI (dimensionless; positive when
    /// certified); absent when the solver returned no point.
    pub margin: Option<f64>,
    /// One sentence explaining the verdict.
    pub reason: String,
    /// The delay bound δ_M the LMI was posed at (s).
    pub delta_max: f64,
    /// With loss: the most consecutive lost transmissions the certificate assumes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_consecutive_losses: Option<u64>,
    /// With a networked actuation channel: its δ2M (s), as the two-channel LMI was posed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actuation_delta_max: Option<f64>,
    /// With actuation loss: the most consecutive lost actuation transmissions assumed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actuation_max_consecutive_losses: Option<u64>,
    /// Regional certificates: the level c of the certified region of attraction.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roa_level: Option<f64>,
    /// Regional certificates: whether x0 is inside it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub x0_inside: Option<bool>,
    /// The run was started with `--uncertified` although the verdict is not certified.
    pub uncertified_launch: bool,
}

/// What the channel lost, and whether the run stayed inside the certificate's assumption
/// (run.json `loss`, present when the scenario has a loss model).
#[derive(Debug, Clone, Serialize)]
pub struct LossRecord {
    /// Packets lost.
    pub lost: u64,
    /// Longest run of consecutive lost transmissions in the run.
    pub longest_burst: u64,
    /// The certificate's assumption on that run, when it has one.
    pub assumed_max_consecutive_losses: Option<u64>,
    /// Whether the run's longest burst stayed within the assumption (absent without one):
    /// when false, the certificate says nothing about this run.
    pub within_certificate_assumption: Option<bool>,
}

impl LossRecord {
    fn of(lost: u64, longest_burst: u64, assumed: Option<u64>) -> Self {
        Self {
            lost,
            longest_burst,
            assumed_max_consecutive_losses: assumed,
            within_certificate_assumption: assumed.map(|d| longest_burst <= d),
        }
    }
}

/// run.json.
#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    /// The run id (`--run`, or generated); it names the run's iceoryx2 services and files.
    pub run_id: RunId,
    /// `lockstep` (virtual time) or `realtime` (the wall clock scaled by `speed`).
    pub mode: Mode,
    /// Realtime speed factor: simulated seconds per wall second (`--speed`).
    pub speed: f64,
    /// SHA-256 of the scenario's canonical TOML (`scenario`).
    pub scenario_hash: hamnet::ScenarioHash,
    /// Seed of the network's delay stream (`network.seed`).
    pub seed: u64,
    /// The certificate gate's record.
    pub certificate: Gate,
    /// Performance indices of the distributed run, from the processes' traces.
    pub metrics: hamnet::metrics::Metrics,
    /// The same indices of the in-process reference grid simulation.
    pub reference: hamnet::metrics::Metrics,
    /// The run against the reference: bit-identical in lock-step, indices within
    /// `--tolerance` (5 %) in realtime.
    pub comparison: Comparison,
    /// Packet loss of the run (present when the scenario has a loss model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loss: Option<LossRecord>,
    /// Packet loss of the actuation channel (present when it has a loss model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actuation_loss: Option<LossRecord>,
    /// The summary each process wrote (`<role>.json`): plant, network and controller.
    pub processes: Vec<transport::summary::ProcessSummary>,
    /// The whole command: start-up, certify, run, collection, comparison (s).
    pub wall_time_s: f64,
    /// Simulated seconds per wall second of the whole command.
    pub simulated_per_wall: f64,
    /// From starting the three processes to the last one's exit (s).
    pub processes_wall_time_s: f64,
    /// Where the whole command's wall time went.
    pub phases: Phases,
    /// Simulated duration T (s).
    pub duration: f64,
    /// The recording written.
    pub recording: RecordingInfo,
    /// Peak resident memory of the launcher (KiB).
    pub peak_rss_kb: Option<u64>,
    /// Versions of hamnet and iceoryx2 the run was made with.
    pub versions: serde_json::Value,
    /// The scenario as run: canonical TOML, `--set` overrides applied.
    pub scenario: String,
}

/// The run's recording in run.json.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingInfo {
    /// File name in the run directory.
    pub file: String,
    /// Per-tick rows recorded.
    pub rows: u64,
    /// Every how many ticks a row was recorded.
    pub every: u64,
    /// Size (bytes).
    pub bytes: u64,
}

fn new_run_id() -> RunId {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    RunId::new(&format!("r{}-{:06}", std::process::id(), nanos / 1000))
        .expect("digits and a dash make a valid run id")
}

fn bin_dir(args: &LaunchArgs) -> Result<PathBuf, CliError> {
    let dir = match (&args.bin_dir, std::env::var_os("HAMNET_BIN_DIR")) {
        (Some(d), _) => d.clone(),
        (None, Some(d)) => PathBuf::from(d),
        (None, None) => std::env::current_exe()
            .map_err(|e| CliError::Failed(format!("cannot locate the hamnet binary: {e}")))?
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default(),
    };
    for r in Role::ALL {
        if !dir.join(r.name()).is_file() {
            return Err(CliError::BadInput(format!(
                "no `{}` binary in {} (build the workspace: cargo build --release)",
                r.name(),
                dir.display()
            )));
        }
    }
    Ok(dir)
}

/// Runs `hamnet launch`: certifies, starts and supervises the three processes, compares
/// the run with the reference grid simulation, writes run.json and recording.mcap into the
/// run directory and prints a summary (or JSON) to `out`.
pub fn run_launch(args: &LaunchArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let command_started = std::time::Instant::now();
    if let hamnet_io::AnyScenario::Multi(ms) =
        hamnet_io::load_any_scenario(&args.scenario, &args.set)?
    {
        return multi::run_multi_launch(args, &ms, out);
    }
    let scenario = hamnet_io::load_scenario(&args.scenario, &args.set)?;
    if args.trace_every == 0 {
        return Err(CliError::BadInput("--trace-every must be ≥ 1".into()));
    }
    transport::args::check_speed(args.speed).map_err(CliError::BadInput)?;
    check_tolerance(args)?;
    if args.mode == Mode::Realtime {
        transport::args::check_period(scenario.experiment.dt, args.speed)
            .map_err(CliError::BadInput)?;
    }
    let run_id = args.run.clone().unwrap_or_else(new_run_id);
    let bins = bin_dir(args)?;

    // The gate.
    let report =
        check_scenario(&scenario, scenario.certify.condition, Form::Auto).map_err(|e| match e {
            certify::CertifyError::Internal(bug) => CliError::Failed(bug.to_string()),
            e => CliError::BadInput(e.to_string()),
        })?;
    let gate = gate_of(&report, args.uncertified);
    let mut phases = Phases {
        certify_s: command_started.elapsed().as_secs_f64(),
        ..Phases::default()
    };
    // A regional certificate covers the run only when x0 is inside its region.
    if report.verdict == Verdict::Certified && !report.admits_run() {
        if !args.uncertified {
            return Err(CliError::Refused(format!(
                "refusing to launch: {}. Pass --uncertified to launch anyway.",
                report.reason
            )));
        }
        let _ = writeln!(
            std::io::stderr(),
            "hamnet: WARNING: launching from outside the certified region of attraction; stability is NOT guaranteed. This is recorded in run.json."
        );
    }
    if report.verdict != Verdict::Certified {
        if !args.uncertified {
            return Err(CliError::Refused(format!(
                "refusing to launch: the configuration is {} under the {} condition (sigma = {}, h = {}, tauM = {}): {}. Pass --uncertified to launch anyway.",
                report.verdict.name(),
                report.condition.name(),
                report.sigma,
                report.h,
                report.tau_max,
                report.reason
            )));
        }
        let _ = writeln!(
            std::io::stderr(),
            "hamnet: WARNING: launching an UNCERTIFIED configuration ({}: {}); stability is NOT guaranteed. This is recorded in run.json.",
            report.verdict.name(),
            report.reason
        );
    }

    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&run_id));
    std::fs::create_dir_all(&dir)
        .map_err(|e| CliError::Failed(format!("cannot create `{}`: {e}", dir.display())))?;
    let scenario_file = dir.join("scenario.toml");
    std::fs::write(&scenario_file, scenario.to_canonical_toml()).map_err(|e| {
        CliError::Failed(format!("cannot write `{}`: {e}", scenario_file.display()))
    })?;

    let plan = supervise::Plan {
        bin_dir: bins,
        scenario_file,
        run_id: run_id.clone(),
        mode: args.mode,
        speed: args.speed,
        dir: dir.clone(),
        rt_priority: args.rt_priority,
        allow_cpu_idle: args.allow_cpu_idle,
        trace_every: args.trace_every,
        status_line: args.mode == Mode::Realtime
            && !args.quiet
            && std::io::IsTerminal::is_terminal(&std::io::stderr()),
        timeout: match args.mode {
            Mode::Lockstep => {
                std::time::Duration::from_secs_f64(60.0 + scenario.experiment.duration / 10.0)
            }
            Mode::Realtime => {
                std::time::Duration::from_secs_f64(30.0 + scenario.experiment.duration / args.speed)
            }
        },
        processes: None,
    };
    // Lock-step, beside the processes: the reference hands its rows to a recorder thread
    // as it makes them, with the digests of the row files the processes must write, while
    // a follower digests those files. Realtime: the reference streams its rows through a
    // row file (never a whole run in memory) and the merge comes after the run, so that
    // neither can disturb the processes' deadlines. The reference is cancelled when the
    // run ends without a result.
    let layout =
        hamnet::sim::TraceLayout::new(&scenario.build_plant()?, &scenario.build_controller()?);
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let (reference_out, reference_in) = match args.mode {
        Mode::Lockstep => {
            let (out, inp) = reference_rows::in_memory(layout.merged().len());
            (Some(out), Some(inp))
        }
        Mode::Realtime => (None, None),
    };
    type ReferenceRun = (hamnet::SimResult, Option<collect::ReferenceDigests>);
    let reference_sim = || -> Result<ReferenceRun, CliError> {
        let run = |sink: &mut dyn hamnet::sim::RowSink| {
            hamnet::sim::run_grid_into(&scenario, sink)
                .map_err(|e| CliError::Failed(format!("reference simulation: {e}")))
        };
        match reference_out {
            Some(out) => {
                let mut sink =
                    collect::DigestingSink::to(out, &layout, &scenario, args.trace_every, &cancel);
                let r = run(&mut sink);
                // The sink's error first: a sink that broke cancelled the simulation.
                let digests = sink.finish()?;
                Ok((r?, Some(digests)))
            }
            None => {
                let mut sink = collect::ReferenceSink::create(
                    &dir.join(collect::REFERENCE_ROWS),
                    &layout,
                    &scenario,
                    args.trace_every,
                    &cancel,
                )?;
                let r = run(&mut sink);
                sink.finish()?;
                Ok((r?, None))
            }
        }
    };
    let cancel_reference = || cancel.store(true, std::sync::atomic::Ordering::Relaxed);
    // Row files of an earlier run in the same directory would be followed as this one's.
    for f in collect::ROW_FILES {
        let _ = std::fs::remove_file(dir.join(f));
    }
    let writers_done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let processes_started = std::time::Instant::now();
    phases.prepare_s = (processes_started - command_started).as_secs_f64() - phases.certify_s;
    let (outcome, processes_wall, reference, recorded, digests) = std::thread::scope(|scope| {
        // Set also when supervision (or spawning a thread below) panics: the scope then
        // joins the follower, which would otherwise follow the row files for ever.
        let done = SetOnDrop(&writers_done);
        let digesting = (args.mode == Mode::Lockstep).then(|| {
            scope.spawn(|| collect::digest_row_files(&dir, &layout, writers_done.clone()))
        });
        let recording = reference_in.map(|rows| {
            scope.spawn(|| {
                collect::record_rows(&dir, &scenario, &layout, args.mode, args.trace_every, rows)
            })
        });
        let (outcome, wall, reference) = supervise::run_with_reference(
            &plan,
            processes_started,
            reference_sim,
            &cancel_reference,
        );
        drop(done);
        fn joined<T>(
            what: &str,
            h: std::thread::ScopedJoinHandle<'_, Result<T, CliError>>,
        ) -> Result<T, CliError> {
            h.join()
                .unwrap_or_else(|_| Err(CliError::Failed(format!("{what} panicked"))))
        }
        let recorded = recording.map(|h| joined("recording the reference's rows", h));
        let digests = digesting.map(|h| joined("digesting the row files", h));
        (outcome, wall, reference, recorded, digests)
    });
    phases.processes_s = processes_wall;
    phases.reference_wait_s = processes_started.elapsed().as_secs_f64() - processes_wall;
    let reference = reference
        .unwrap_or_else(|| Ok(Err(CliError::Failed("not run".into()))))
        .unwrap_or_else(|_| Err(CliError::Failed("the reference simulation panicked".into())));
    transport::cleanup::remove_run_files(&run_id);
    let (recorded, recording_error) = match recorded {
        Some(Ok(r)) => (Some(r), None),
        Some(Err(e)) => (None, Some(e)),
        None => (None, None),
    };
    if let Err(e) = outcome {
        if let Some(r) = recorded {
            r.abandon();
        }
        let _ = std::fs::remove_file(dir.join(collect::REFERENCE_ROWS));
        // The manifest of a run that did not complete: why, and what each process said.
        let processes: Vec<serde_json::Value> = Role::ALL
            .iter()
            .filter_map(|r| std::fs::read_to_string(dir.join(format!("{}.json", r.name()))).ok())
            .filter_map(|t| serde_json::from_str(&t).ok())
            .collect();
        let manifest = serde_json::json!({
            "run_id": run_id.to_string(),
            "mode": args.mode.name(),
            "completed": false,
            "error": e.to_string(),
            "certificate": gate,
            "processes": processes,
            "wall_time_s": command_started.elapsed().as_secs_f64(),
            "scenario": scenario.to_canonical_toml(),
        });
        let _ = std::fs::write(
            dir.join("run.json"),
            serde_json::to_string_pretty(&manifest).expect("json"),
        );
        return Err(e);
    }
    // A recorder that failed (e.g. the disk is full) stops the reference, whose rows it no
    // longer takes: its error is then the cause.
    let (reference, reference_digests) = match (reference, recording_error) {
        (Ok(r), None) => r,
        (Ok(_), Some(e)) => {
            return Err(e);
        }
        (Err(e), recording_error) => {
            if let Some(r) = recorded {
                r.abandon();
            }
            return Err(recording_error.unwrap_or(e));
        }
    };
    let merged = match (reference_digests, recorded, digests) {
        // Files that could not be digested (the follower failed) are merged row by row,
        // which names what is wrong with them if anything is.
        (Some(reference_digests), Some(recorded), Some(digests)) => collect::lockstep_rows(
            &dir,
            &scenario,
            &layout,
            args.trace_every,
            reference_digests,
            recorded,
            digests.ok(),
        ),
        (_, recorded, _) => {
            if let Some(r) = recorded {
                r.abandon();
            }
            collect::merge_rows(
                &dir,
                &scenario,
                &layout,
                args.mode,
                args.trace_every,
                std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true)),
                None,
            )
        }
    };
    let collect_started = std::time::Instant::now();
    let collected = collect(
        &dir,
        &scenario,
        &reference,
        args.mode,
        args.realtime_tolerance(),
        merged?,
    )?;
    phases.collect_s = collect_started.elapsed().as_secs_f64();
    let wall = command_started.elapsed().as_secs_f64();
    let manifest = Manifest {
        run_id,
        mode: args.mode,
        speed: args.speed,
        scenario_hash: scenario.hash(),
        seed: scenario.network.seed,
        certificate: gate.clone(),
        metrics: collected.metrics.clone(),
        reference: reference.metrics.clone(),
        comparison: collected.comparison.clone(),
        loss: (!scenario.loss_model().is_none()).then(|| {
            let m = &collected.metrics;
            LossRecord::of(m.lost, m.longest_loss_burst, gate.max_consecutive_losses)
        }),
        actuation_loss: scenario
            .actuation
            .as_ref()
            .filter(|a| !a.loss.model().is_none())
            .and(collected.metrics.actuation)
            .map(|a| {
                LossRecord::of(
                    a.lost,
                    a.longest_loss_burst,
                    gate.actuation_max_consecutive_losses,
                )
            }),
        processes: collected.summaries.clone(),
        wall_time_s: wall,
        simulated_per_wall: scenario.experiment.duration / wall,
        processes_wall_time_s: processes_wall,
        phases,
        duration: scenario.experiment.duration,
        recording: RecordingInfo {
            file: hamnet_io::recording::RECORDING_FILE.into(),
            rows: collected.rows,
            every: args.trace_every,
            bytes: collected.recording_bytes,
        },
        peak_rss_kb: transport::summary::peak_rss_kb(),
        versions: serde_json::json!({
            "hamnet": env!("CARGO_PKG_VERSION"),
            "iceoryx2": "0.10",
        }),
        scenario: scenario.to_canonical_toml(),
    };
    std::fs::write(
        dir.join("run.json"),
        serde_json::to_string_pretty(&manifest).expect("manifest serialises"),
    )
    .map_err(|e| CliError::Failed(e.to_string()))?;
    let io = |e: std::io::Error| CliError::Failed(e.to_string());
    if args.json {
        let mut v = serde_json::to_value(&collected.metrics).expect("json");
        v["run_id"] = manifest.run_id.to_string().into();
        v["mode"] = args.mode.name().into();
        v["run_dir"] = dir.display().to_string().into();
        v["certificate"] = serde_json::to_value(&manifest.certificate).expect("json");
        v["comparison"] = serde_json::to_value(&manifest.comparison).expect("json");
        if let Some(loss) = &manifest.loss {
            v["loss"] = serde_json::to_value(loss).expect("json");
        }
        if let Some(loss) = &manifest.actuation_loss {
            v["actuation_loss"] = serde_json::to_value(loss).expect("json");
        }
        v["reference"] = serde_json::to_value(&manifest.reference).expect("json");
        v["timing"] = serde_json::to_value(&collected.timing).expect("json");
        v["cpu_latency"] = manifest
            .processes
            .iter()
            .map(|p| {
                (
                    p.role.clone(),
                    serde_json::to_value(p.cpu_latency).expect("json"),
                )
            })
            .collect::<serde_json::Map<_, _>>()
            .into();
        v["wall_time_s"] = wall.into();
        v["simulated_per_wall"] = manifest.simulated_per_wall.into();
        v["processes_wall_time_s"] = manifest.processes_wall_time_s.into();
        v["phases"] = serde_json::to_value(manifest.phases).expect("json");
        v["recording"] = serde_json::to_value(&manifest.recording).expect("json");
        v["peak_rss_kb"] = serde_json::to_value(manifest.peak_rss_kb).expect("json");
        crate::print_json(out, &v).map_err(io)?;
    } else {
        write!(out, "{}", collect::text(&manifest, &collected)).map_err(io)?;
    }
    if !manifest.comparison.within_tolerance {
        return Err(CliError::OutOfTolerance(format!(
            "the run completed but is outside its stated tolerance ({}); see the comparison above and run.json",
            manifest.comparison.tolerance
        )));
    }
    Ok(())
}

fn gate_of(r: &Report, uncertified: bool) -> Gate {
    Gate {
        verdict: r.verdict,
        condition: r.condition,
        proves: r.proves.clone(),
        form: r.form,
        margin: r.margin,
        reason: r.reason.clone(),
        delta_max: r.delta_max,
        max_consecutive_losses: r.max_consecutive_losses,
        actuation_delta_max: r.actuation.as_ref().map(|a| a.delta_max),
        actuation_max_consecutive_losses: r
            .actuation
            .as_ref()
            .and_then(|a| a.max_consecutive_losses),
        roa_level: r.roa_level,
        x0_inside: r.x0_inside,
        uncertified_launch: uncertified && !r.admits_run(),
    }
}

/// `--tolerance` is a positive finite fraction, and only realtime runs have one (a
/// lock-step run is held to bit-identity with its reference).
pub fn check_tolerance(args: &LaunchArgs) -> Result<(), CliError> {
    let Some(t) = args.tolerance else {
        return Ok(());
    };
    if !(t.is_finite() && t > 0.0) {
        return Err(CliError::BadInput(format!(
            "--tolerance {t}: must be a positive finite fraction (0.05 = 5 %)"
        )));
    }
    if args.mode == Mode::Lockstep {
        return Err(CliError::BadInput(
            "--tolerance applies to --mode realtime: a lock-step run is held to bit-identity with its reference".into(),
        ));
    }
    Ok(())
}

impl LaunchArgs {
    /// The realtime tolerance: `--tolerance`, or the default 5 %.
    pub fn realtime_tolerance(&self) -> f64 {
        self.tolerance.unwrap_or(collect::REALTIME_TOLERANCE)
    }
}
