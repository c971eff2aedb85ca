//! `hamnet launch` on a multi-loop scenario: certify every loop at its medium's bound,
//! start one `network` process for all loops and a plant and a controller per loop, and
//! hold each loop to the in-process multi-loop run (lock-step: the same indices, final
//! state, counters and packets, bit for bit).
//!
//! Layout: the run directory holds `scenario.toml` (the multi-loop file as given; the
//! network gets the same `--set`), `run.json` and the network's log; `<dir>/<loop>/`
//! holds each loop's view scenario, its plant/controller traces and summaries, and the
//! network's `network.csv` / `network.json` of that loop. Loop `a` of run `R` runs as
//! `R-a`.

use super::collect::{self, ReferenceSink, REFERENCE_ROWS};
use super::supervise::{self, Proc};
use super::{bin_dir, new_run_id, LaunchArgs};
use crate::CliError;
use certify::multi_loop::check_multi;
use certify::Form;
use hamnet::link::Fate;
use hamnet::scenario::MultiScenario;
use hamnet::sim::{simulate_multi_into, LoopResult, RowSink};
use serde::Serialize;
use std::io::Write;
use std::path::Path;
use transport::summary::ProcessSummary;
use transport::{Mode, Role, RunId};

/// One loop's line of `run.json`.
#[derive(Debug, Clone, Serialize)]
pub struct LoopOutcome {
    /// The loop.
    pub name: String,
    /// The loop's certificate verdict at its bound.
    pub verdict: String,
    /// Lock-step: whether indices, final state, counters and every packet equal the
    /// reference. Realtime: whether ISE, IAE and ITAE are within `--tolerance` (5 %) of it.
    pub identical: bool,
    /// Realtime: the 99th percentile of the delivery error (actual − due), µs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delivery_error_p99_us: Option<f64>,
    /// Realtime: deadline misses of the loop's plant and controller.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_misses: Option<[u64; 2]>,
    /// The first difference, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub difference: Option<String>,
    /// Transmissions of the loop.
    pub transmissions: u64,
    /// ISE of the loop.
    pub ise: f64,
    /// Largest delay of a frame (s).
    pub max_delay: f64,
    /// The delay bound (s).
    pub delay_bound: Option<f64>,
}

/// `run.json` of a multi-loop launch.
#[derive(Debug, Clone, Serialize)]
pub struct MultiManifest {
    /// The run id (loop `a` runs as `<run_id>-a`).
    pub run_id: String,
    /// lockstep.
    pub mode: Mode,
    /// The medium.
    pub medium: String,
    /// SHA-256 of the resolved multi-loop scenario.
    pub scenario_hash: String,
    /// Launched although a loop is not certified.
    pub uncertified: bool,
    /// Per loop.
    pub loops: Vec<LoopOutcome>,
    /// The whole command (s).
    pub wall_time_s: f64,
    /// Simulated seconds per wall second of the whole command (all loops run at once).
    pub simulated_per_wall: f64,
    /// The processes' part (s).
    pub processes_wall_time_s: f64,
}

fn read_summary(path: &Path) -> Result<ProcessSummary, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("`{}`: {e}", path.display()))
}

fn same(what: &str, a: f64, b: f64) -> Result<(), String> {
    if a.to_bits() == b.to_bits() {
        Ok(())
    } else {
        Err(format!("{what}: run {a:?}, reference {b:?}"))
    }
}

/// The packets of `network.csv`: (seq, fate, apply tick, delay bits).
fn logged_packets(path: &Path) -> Result<Vec<(u64, String, u64, u64)>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || format!("`{}`: bad row `{line}`", path.display());
        if f.len() < 7 {
            return Err(bad());
        }
        let delay: f64 = f[3].parse().map_err(|_| bad())?;
        out.push((
            f[0].parse().map_err(|_| bad())?,
            f[6].to_string(),
            f[5].parse().map_err(|_| bad())?,
            delay.to_bits(),
        ));
    }
    out.sort_by_key(|p| p.0);
    Ok(out)
}

fn reference_packets(r: &LoopResult, dt: f64) -> Vec<(u64, String, u64, u64)> {
    r.packets
        .iter()
        .zip(&r.fates)
        .map(|(p, fate)| {
            let apply = p.t_applied.map_or(0, |t| (t / dt).round() as u64);
            (p.seq, fate.to_string(), apply, p.delay.to_bits())
        })
        .collect()
}

/// Compares one loop's processes with its reference.
fn compare_loop(dir: &Path, n1: usize, r: &LoopResult, dt: f64) -> Result<(), String> {
    let plant = read_summary(&dir.join("plant.json"))?;
    let controller = read_summary(&dir.join("controller.json"))?;
    let network = read_summary(&dir.join("network.json"))?;
    let p = plant.plant.ok_or("plant.json has no figures")?;
    let m = &r.metrics;
    same("ISE", p.ise, m.ise)?;
    same("IAE", p.iae, m.iae)?;
    same("ITAE", p.itae, m.itae)?;
    same("H1(T)", p.final_h1, m.final_h1)?;
    for (i, (a, b)) in p.final_x1.iter().zip(&m.final_state[..n1]).enumerate() {
        same(&format!("x1[{i}](T)"), *a, *b)?;
    }
    let c = controller
        .controller
        .ok_or("controller.json has no figures")?;
    for (i, (a, b)) in c.final_x2.iter().zip(&m.final_state[n1..]).enumerate() {
        same(&format!("x2[{i}](T)"), *a, *b)?;
    }
    let link = network.network.ok_or("network.json has no figures")?.link;
    let counted = (
        link.transmissions,
        link.delivered,
        link.dropped_stale,
        link.lost,
    );
    let expected = (m.transmissions, m.delivered, m.dropped, m.lost);
    if counted != expected {
        return Err(format!(
            "packet counters (sent, delivered, stale, lost): run {counted:?}, reference {expected:?}"
        ));
    }
    let logged = logged_packets(&dir.join("network.csv"))?;
    let reference = reference_packets(r, dt);
    if logged.len() != reference.len() {
        return Err(format!(
            "{} packets logged, {} in the reference",
            logged.len(),
            reference.len()
        ));
    }
    for (a, b) in logged.iter().zip(&reference) {
        // The apply tick is the run's for an applied packet; others log their due tick.
        let applied_ok = b.1 != Fate::Applied.name() || a.2 == b.2;
        if a.0 != b.0 || a.3 != b.3 || a.1 != b.1 || !applied_ok {
            return Err(format!("packet {}: run {a:?}, reference {b:?}", a.0));
        }
    }
    Ok(())
}

/// Realtime: the loop's ISE, IAE and ITAE within `tolerance` of the reference.
fn within_tolerance(dir: &Path, r: &LoopResult, tolerance: f64) -> Result<(), String> {
    let plant = read_summary(&dir.join("plant.json"))?;
    let p = plant.plant.ok_or("plant.json has no figures")?;
    let m = &r.metrics;
    for (what, a, b) in [
        ("ISE", p.ise, m.ise),
        ("IAE", p.iae, m.iae),
        ("ITAE", p.itae, m.itae),
    ] {
        let rel = (a - b).abs() / b.abs().max(1e-12);
        if rel.is_nan() || rel > tolerance {
            return Err(format!(
                "{what} {a:.6e} is {:.1} % off the reference {b:.6e} (tolerance {} %)",
                rel * 100.0,
                collect::percent(tolerance)
            ));
        }
    }
    Ok(())
}

/// How each loop's run is collected and judged.
#[derive(Debug, Clone, Copy)]
struct Collection {
    mode: Mode,
    /// Realtime: the `--tolerance` fraction.
    tolerance: f64,
    /// `--trace-every`.
    every: u64,
    dt: f64,
}

/// One loop after its run: its comparison with the reference (packets and summaries, then
/// row by row in the single-loop collection, which also writes its recording) and its line
/// of `run.json`.
fn outcome_of(
    l: &hamnet::scenario::LoopEntry,
    r: &LoopResult,
    verdict: &str,
    loop_dir: &Path,
    how: Collection,
) -> Result<LoopOutcome, CliError> {
    let Collection {
        mode,
        tolerance,
        every,
        dt,
    } = how;
    let n1 = hamnet::ph::PortHamiltonian::state_dim(&l.scenario.build_plant()?);
    let mut diff = match mode {
        Mode::Lockstep => compare_loop(loop_dir, n1, r, dt),
        Mode::Realtime => within_tolerance(loop_dir, r, tolerance),
    }
    .err();
    // The loop's rows against its reference's, row by row, into its recording (the
    // single-loop collection: `hamnet report <dir>/<loop>` and `export` read it).
    let reference_run = hamnet::SimResult {
        metrics: r.metrics.clone(),
        packets: r.packets.clone(),
        actuation_packets: Vec::new(),
        trace: None,
        steps: hamnet::sim::StepCounts::default(),
    };
    // The loop's files are complete: writers done.
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let layout =
        hamnet::sim::TraceLayout::new(&l.scenario.build_plant()?, &l.scenario.build_controller()?);
    let merged = collect::merge_rows(loop_dir, &l.scenario, &layout, mode, every, done, None)?;
    let collected = collect::collect(
        loop_dir,
        &l.scenario,
        &reference_run,
        mode,
        tolerance,
        merged,
    )?;
    let _ = std::fs::remove_file(loop_dir.join(REFERENCE_ROWS));
    // What `hamnet report <dir>/<loop>` reads next to the recording.
    let metrics_path = loop_dir.join("metrics.json");
    std::fs::write(
        &metrics_path,
        serde_json::to_string_pretty(&collected.metrics).expect("json"),
    )
    .map_err(|e| CliError::Failed(format!("`{}`: {e}", metrics_path.display())))?;
    let rows_ok = match mode {
        Mode::Lockstep => collected.comparison.bit_identical,
        Mode::Realtime => collected.comparison.within_tolerance,
    };
    if diff.is_none() && !rows_ok {
        diff = Some(format!(
            "trace rows: largest state difference {:e} ({} rows)",
            collected.comparison.max_abs_state_difference, collected.rows
        ));
    }
    let realtime = mode == Mode::Realtime;
    Ok(LoopOutcome {
        name: l.name.clone(),
        verdict: verdict.to_string(),
        identical: diff.is_none(),
        difference: diff,
        delivery_error_p99_us: realtime
            .then(|| read_summary(&loop_dir.join("network.json")).ok())
            .flatten()
            .and_then(|s| s.network)
            .map(|n| n.delivery_error.p99_us),
        deadline_misses: realtime.then(|| {
            [Role::Plant, Role::Controller].map(|r| {
                read_summary(&loop_dir.join(format!("{}.json", r.name())))
                    .ok()
                    .and_then(|s| s.timing)
                    .map_or(0, |t| t.deadline_misses)
            })
        }),
        transmissions: r.metrics.transmissions,
        ise: r.metrics.ise,
        max_delay: r.delays.max,
        delay_bound: r.delay_bound,
    })
}

/// Runs `hamnet launch` on a multi-loop scenario.
pub fn run_multi_launch(
    args: &LaunchArgs,
    ms: &MultiScenario,
    out: &mut dyn Write,
) -> Result<(), CliError> {
    let started = std::time::Instant::now();
    transport::args::check_speed(args.speed).map_err(CliError::BadInput)?;
    super::check_tolerance(args)?;
    if args.mode == Mode::Realtime {
        transport::args::check_period(ms.experiment.dt, args.speed).map_err(CliError::BadInput)?;
    }
    if args.trace_every == 0 {
        return Err(CliError::BadInput("--trace-every must be ≥ 1".into()));
    }
    let run_id = args.run.clone().unwrap_or_else(new_run_id);
    let mut loop_ids = Vec::with_capacity(ms.loops.len());
    for l in &ms.loops {
        loop_ids.push(RunId::new(&format!("{run_id}-{}", l.name)).map_err(|e| {
            CliError::BadInput(format!(
                "loop {}: run id {e}: run id and loop name together must be at most 40 characters",
                l.name
            ))
        })?);
    }
    let bins = bin_dir(args)?;

    let report = check_multi(ms, None, Form::Auto).map_err(|e| match e {
        certify::CertifyError::Internal(bug) => CliError::Failed(bug.to_string()),
        e => CliError::BadInput(e.to_string()),
    })?;
    if let Some(l) = report.first_refused() {
        let why = l
            .report
            .as_ref()
            .map(|r| r.reason.clone())
            .or_else(|| l.not_certifiable.clone())
            .unwrap_or_default();
        if !args.uncertified {
            return Err(CliError::Refused(format!(
                "refusing to launch: loop {} is {} ({why}). Pass --uncertified to launch anyway.",
                l.name,
                l.name()
            )));
        }
        let _ = writeln!(
            std::io::stderr(),
            "hamnet: WARNING: launching with loop {} {} ({why}); its stability is NOT guaranteed. This is recorded in run.json.",
            l.name,
            l.name()
        );
    }

    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| std::path::PathBuf::from("runs").join(&run_id));
    let io = |p: &Path, e: std::io::Error| CliError::Failed(format!("`{}`: {e}", p.display()));
    std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
    let file = dir.join("scenario.toml");
    let text = std::fs::read_to_string(&args.scenario).map_err(|e| io(&args.scenario, e))?;
    std::fs::write(&file, text).map_err(|e| io(&file, e))?;
    let mut procs = vec![Proc {
        role: Role::Network,
        name: "network".into(),
        scenario_file: file,
        set: args.set.clone(),
        run_id: run_id.clone(),
        dir: dir.clone(),
    }];
    for (l, id) in ms.loops.iter().zip(&loop_ids) {
        let d = dir.join(&l.name);
        std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
        let view = d.join("scenario.toml");
        std::fs::write(&view, l.scenario.to_canonical_toml()).map_err(|e| io(&view, e))?;
        for role in [Role::Plant, Role::Controller] {
            procs.push(Proc {
                role,
                name: format!("{} of loop {}", role.name(), l.name),
                scenario_file: view.clone(),
                set: Vec::new(),
                run_id: id.clone(),
                dir: d.clone(),
            });
        }
    }
    let t = ms.experiment.duration;
    let plan = supervise::Plan {
        bin_dir: bins,
        scenario_file: dir.join("scenario.toml"),
        run_id: run_id.clone(),
        mode: args.mode,
        speed: args.speed,
        dir: dir.clone(),
        rt_priority: args.rt_priority,
        allow_cpu_idle: args.allow_cpu_idle,
        trace_every: args.trace_every,
        status_line: false,
        timeout: std::time::Duration::from_secs_f64(match args.mode {
            Mode::Lockstep => 60.0 + ms.loops.len() as f64 * t / 10.0,
            Mode::Realtime => 30.0 + t / args.speed,
        }),
        processes: Some(procs),
    };
    let processes_started = std::time::Instant::now();
    let cancel = std::sync::atomic::AtomicBool::new(false);
    // Each loop's reference rows stream into `<loop>/reference.rows`, to be compared row
    // by row with the processes' rows and recorded (never a whole run in memory).
    let mut sinks = Vec::with_capacity(ms.loops.len());
    for l in &ms.loops {
        let s = &l.scenario;
        let layout = hamnet::sim::TraceLayout::new(&s.build_plant()?, &s.build_controller()?);
        sinks.push(ReferenceSink::create(
            &dir.join(&l.name).join(REFERENCE_ROWS),
            &layout,
            s,
            args.trace_every,
            &cancel,
        )?);
    }
    let reference_run = || {
        let mut refs: Vec<&mut dyn RowSink> =
            sinks.iter_mut().map(|s| s as &mut dyn RowSink).collect();
        simulate_multi_into(ms, &mut refs, &|| {
            cancel.load(std::sync::atomic::Ordering::Relaxed)
        })
    };
    let cancel_reference = || cancel.store(true, std::sync::atomic::Ordering::Relaxed);
    let (outcome, processes_wall, reference) =
        supervise::run_with_reference(&plan, processes_started, reference_run, &cancel_reference);
    for id in &loop_ids {
        transport::cleanup::remove_run_files(id);
    }
    if let Err(e) = outcome {
        for l in &ms.loops {
            let _ = std::fs::remove_file(dir.join(&l.name).join(REFERENCE_ROWS));
        }
        return Err(e);
    }
    let reference = reference
        .ok_or_else(|| CliError::Failed("the reference simulation was not run".into()))?
        .map_err(|_| CliError::Failed("the reference simulation panicked".into()))?
        .map_err(|e| CliError::Failed(format!("reference simulation: {e}")))?;
    for s in sinks {
        s.finish()?;
    }

    // Each loop is collected on its own thread (they share nothing; the machine's cores
    // compress the recordings side by side).
    let how = Collection {
        mode: args.mode,
        tolerance: args.realtime_tolerance(),
        every: args.trace_every,
        dt: ms.experiment.dt,
    };
    let outcomes: Vec<Result<LoopOutcome, CliError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = ms
            .loops
            .iter()
            .zip(&reference.loops)
            .zip(&report.loops)
            .map(|((l, r), v)| {
                let loop_dir = dir.join(&l.name);
                scope.spawn(move || outcome_of(l, r, v.name(), &loop_dir, how))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(CliError::Failed("a loop's collection panicked".into()))
                })
            })
            .collect()
    });
    let loops = outcomes.into_iter().collect::<Result<Vec<_>, _>>()?;
    let wall = started.elapsed().as_secs_f64();
    let manifest = MultiManifest {
        run_id: run_id.to_string(),
        mode: args.mode,
        medium: ms.medium.kind.name().to_string(),
        scenario_hash: ms.hash().to_string(),
        uncertified: !report.admits_run(),
        loops,
        wall_time_s: wall,
        simulated_per_wall: t / wall,
        processes_wall_time_s: processes_wall,
    };
    let path = dir.join("run.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&manifest).expect("json"),
    )
    .map_err(|e| io(&path, e))?;
    let w = |e: std::io::Error| CliError::Failed(format!("cannot write output: {e}"));
    if args.json {
        crate::print_json(out, &manifest).map_err(w)?;
    } else {
        writeln!(
            out,
            "run {} ({} loops on {}, {}): {}",
            run_id,
            manifest.loops.len(),
            manifest.medium,
            args.mode.name(),
            dir.display()
        )
        .map_err(w)?;
        for l in &manifest.loops {
            writeln!(
                out,
                "  loop {:<10} {:<14} sent {:>5}  max τ {:>7.1} ms (bound {})  ISE {:.6e}  {}",
                l.name,
                l.verdict,
                l.transmissions,
                l.max_delay * 1e3,
                l.delay_bound
                    .map_or("none".into(), |b| format!("{:.1} ms", b * 1e3)),
                l.ise,
                match (&l.difference, args.mode) {
                    (None, Mode::Lockstep) => "identical to the reference".to_string(),
                    (None, Mode::Realtime) => format!(
                        "within {} % of the reference; delivery error p99 {:.0} µs; deadline misses plant {} controller {}",
                        collect::percent(args.realtime_tolerance()),
                        l.delivery_error_p99_us.unwrap_or(f64::NAN),
                        l.deadline_misses.map_or(0, |m| m[0]),
                        l.deadline_misses.map_or(0, |m| m[1])
                    ),
                    (Some(d), _) => format!("DIFFERS: {d}"),
                }
            )
            .map_err(w)?;
        }
        writeln!(
            out,
            "wall time {:.2} s for the whole command ({:.0}× real time per loop, {:.0}× over all loops); processes {:.2} s",
            wall,
            t / wall,
            t * manifest.loops.len() as f64 / wall,
            processes_wall
        )
        .map_err(w)?;
    }
    if let Some(l) = manifest.loops.iter().find(|l| !l.identical) {
        return Err(CliError::OutOfTolerance(format!(
            "loop {} is outside its tolerance of the reference: {}",
            l.name,
            l.difference.clone().unwrap_or_default()
        )));
    }
    Ok(())
}
