//! `hamnet sweep`: the reference simulator over a grid of scenario values (and seeds), in
//! parallel; a table of mean [min, max] over seeds, CSV and JSON files, and one overlay
//! figure per signal — the paper's Figures 2–4 and 5–7 come out of two commands.

use crate::sweep_journal::Journal;
use crate::CliError;
use hamnet::metrics::Metrics;
use hamnet::sim::{simulate, Integrator, SimOptions, Trace, TraceLayout};
use hamnet::tables::Spread;
use hamnet::Scenario;
use hamnet_plot::{render, Figure, Series, SeriesKind};
use serde::Serialize;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The reference simulator over a grid of scenario values and seeds.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// Base scenario file (TOML).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Override a base scenario key (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// A swept key and its values: --vary trigger.sigma=0.1,0.2,0.3 (repeatable: the grid is
    /// the product).
    #[arg(long, value_name = "KEY=V1,V2,...", required = true)]
    pub vary: Vec<String>,
    /// Seeds per grid point (network.seed = 1..=N); 1 keeps the scenario's seed.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// exact (piecewise Taylor series, tol 1e-10), dop853 (piecewise DOP853, the same
    /// tolerance), rk4 (piecewise RK4, step ≤ h/100) or
    /// grid (fixed dt, the distributed emulator's semantics).
    #[arg(long, default_value = "exact")]
    pub integrator: Integrator,
    /// Output directory for sweep.csv, runs.csv, sweep.json and the figures.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print the grid points as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Finish an interrupted sweep: run only the runs its journal (`--out DIR/runs.jsonl`)
    /// does not hold. The command must be the one that wrote it.
    #[arg(long)]
    pub resume: bool,
}

/// One grid point over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct PointResult {
    /// (key, value as written) of the swept keys.
    pub values: Vec<(String, String)>,
    /// Seeds the point was run with.
    pub seeds: u64,
    /// Transmissions N in [0, T], over the seeds.
    pub transmissions: Spread,
    /// Inter-event time T/N (s), over the seeds.
    pub inter_event_time: Spread,
    /// ISE = ∫₀ᵀ s(t)² dt, over the seeds.
    pub ise: Spread,
    /// IAE = ∫₀ᵀ |s(t)| dt, over the seeds.
    pub iae: Spread,
    /// ITAE = ∫₀ᵀ t·|s(t)| dt, over the seeds.
    pub itae: Spread,
    /// Packets dropped as stale, over the seeds.
    pub dropped: Spread,
    /// Packets lost in the channel, over the seeds.
    pub lost: Spread,
    /// Longest run of consecutive losses, over the seeds.
    pub longest_loss_burst: Spread,
    /// The individual runs, in seed order.
    pub runs: Vec<Metrics>,
}

fn parse_vary(v: &str) -> Result<(String, Vec<String>), CliError> {
    let Some((key, list)) = v.split_once('=') else {
        return Err(CliError::BadInput(format!(
            "--vary `{v}`: expected KEY=V1,V2,..."
        )));
    };
    let values: Vec<String> = list
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if key.trim().is_empty() || values.is_empty() {
        return Err(CliError::BadInput(format!(
            "--vary `{v}`: expected KEY=V1,V2,..."
        )));
    }
    Ok((key.trim().to_string(), values))
}

/// A short label for a swept key.
pub fn key_label(key: &str) -> &str {
    match key {
        "trigger.sigma" => "σ",
        "trigger.h" => "h",
        "network.delay.max" => "τM",
        "network.delay.min" => "τm",
        "network.seed" => "seed",
        other => other,
    }
}

/// The grid: every combination of the swept values.
fn grid(vary: &[(String, Vec<String>)]) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for (k, vals) in vary {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                vals.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push((k.clone(), v.clone()));
                    p
                })
            })
            .collect();
    }
    out
}

/// What one run of a sweep keeps: its metrics and, for the first seed, its trace.
type RunOutcome = (Metrics, Option<Trace>);

/// What a sweep produced: the results of every grid point and the traces to overlay.
pub struct SweepOutput {
    /// One result per grid point, in grid order (the last `--vary` key varies fastest).
    pub points: Vec<PointResult>,
    /// The trace layout of the swept loop.
    pub layout: TraceLayout,
    /// Trace of the first seed of every point (for the overlays).
    pub traces: Vec<Trace>,
}

/// Refuses a key varied twice (the later values would silently win while the rows are
/// labelled with both) and `network.seed` varied while `--seeds` sets it.
fn check_keys(vary: &[(String, Vec<String>)], seeds: u64) -> Result<(), CliError> {
    for (i, (k, _)) in vary.iter().enumerate() {
        if vary[..i].iter().any(|(earlier, _)| earlier == k) {
            return Err(CliError::BadInput(format!(
                "--vary {k} is given twice; list all its values in one --vary {k}=v1,v2,…"
            )));
        }
        if k == "network.seed" && seeds > 1 {
            return Err(CliError::BadInput(format!(
                "--vary network.seed and --seeds {seeds} both set the seed; use one of them"
            )));
        }
    }
    if seeds == 0 {
        return Err(CliError::BadInput("--seeds must be ≥ 1".into()));
    }
    Ok(())
}

/// Grid points whose first seed's trace is kept for the overlay figures.
pub const MAX_OVERLAY_POINTS: usize = 12;
/// Rows an overlay curve keeps at most (a longer trace is thinned evenly).
pub const MAX_OVERLAY_ROWS: usize = 5_000;

/// Every n-th row of `t` (and the last), at most [`MAX_OVERLAY_ROWS`].
fn thin(mut t: Trace) -> Trace {
    let stride = t.rows.len().div_ceil(MAX_OVERLAY_ROWS).max(1);
    if stride > 1 {
        let last = t.rows.pop();
        t.rows = t.rows.into_iter().step_by(stride).collect();
        t.rows.extend(last);
    }
    t
}

/// Runs the sweep (no IO but reading the base scenario file).
pub fn sweep(args: &SweepArgs) -> Result<SweepOutput, CliError> {
    let base = std::fs::read_to_string(&args.scenario).map_err(|e| {
        CliError::BadInput(format!(
            "cannot read scenario `{}`: {e}",
            args.scenario.display()
        ))
    })?;
    let vary: Vec<(String, Vec<String>)> = args
        .vary
        .iter()
        .map(|v| parse_vary(v))
        .collect::<Result<_, _>>()?;
    check_keys(&vary, args.seeds)?;
    let points = grid(&vary);
    // Validate every point before running any.
    let mut jobs: Vec<(usize, u64, Scenario)> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        for seed in 1..=args.seeds {
            let mut o = args.set.clone();
            o.extend(p.iter().map(|(k, v)| format!("{k}={v}")));
            if args.seeds > 1 {
                o.push(format!("network.seed={seed}"));
            }
            let dir = args
                .scenario
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_default();
            let s = Scenario::from_toml_str_with_files(&base, &o, &|f| {
                std::fs::read_to_string(dir.join(f)).map_err(|e| e.to_string())
            })
            .map_err(|e| {
                CliError::BadInput(format!(
                    "scenario error at {}: {e}",
                    p.iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
            jobs.push((i, seed, s));
        }
    }
    // The journal: every finished run is appended as it ends, so an interrupted sweep
    // keeps them and `--resume` runs only the rest.
    let fingerprint = hamnet::ScenarioHash::of(&format!(
        "{}|{}",
        args.integrator.name(),
        jobs.iter()
            .map(|(_, _, s)| s.hash().to_string())
            .collect::<Vec<_>>()
            .join(",")
    ))
    .to_string();
    let mut results: Vec<Option<RunOutcome>> = vec![None; jobs.len()];
    let journal = match (&args.out, args.resume) {
        (None, true) => {
            return Err(CliError::BadInput(
                "--resume needs --out DIR (the directory of the interrupted sweep)".into(),
            ))
        }
        (None, false) => None,
        (Some(dir), false) => Some(Journal::create(dir, &fingerprint, jobs.len())?),
        (Some(dir), true) => {
            let (j, done) = Journal::resume(dir, &fingerprint, jobs.len())?;
            for (job, m) in done {
                results[job] = Some((m, None));
            }
            Some(j)
        }
    };
    let wants_trace = |j: usize| jobs[j].1 == 1 && jobs[j].0 < MAX_OVERLAY_POINTS;
    // Runs to do: those not in the journal, and the overlaid ones (their traces are not
    // journaled; they are cheap and deterministic).
    let pending: Vec<usize> = (0..jobs.len())
        .filter(|&j| results[j].is_none() || wants_trace(j))
        .collect();
    let already: std::collections::HashSet<usize> =
        (0..jobs.len()).filter(|&j| results[j].is_some()).collect();
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(pending.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("sweep {bar:40} {pos}/{len} runs ({eta} left)")
                .expect("static template"),
        );
        b
    };
    let results: Mutex<Vec<Option<RunOutcome>>> = Mutex::new(results);
    let next = AtomicUsize::new(0);
    let failure: Mutex<Option<String>> = Mutex::new(None);
    let workers = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    crate::sweep_journal::catch_interrupts();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= pending.len()
                    || failure.lock().expect("lock").is_some()
                    || crate::sweep_journal::interrupted().is_some()
                {
                    break;
                }
                let j = pending[k];
                let (i, seed, s) = &jobs[j];
                // Only the first points are overlaid, thinned: a sweep of any size keeps
                // bounded memory (metrics per run, a few traces).
                let opts = SimOptions {
                    trace: wants_trace(j),
                    ..SimOptions::with(args.integrator)
                };
                match simulate(s, opts) {
                    Ok(r) => {
                        if let Some(journal) = journal.as_ref().filter(|_| !already.contains(&j)) {
                            if let Err(e) = journal.record(j, &r.metrics) {
                                *failure.lock().expect("lock") = Some(e.to_string());
                            }
                        }
                        results.lock().expect("lock")[j] = Some((r.metrics, r.trace.map(thin)))
                    }
                    Err(e) => {
                        *failure.lock().expect("lock") = Some(format!(
                            "{} (seed {seed}): {e}",
                            points[*i]
                                .iter()
                                .map(|(k, v)| format!("{k}={v}"))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ))
                    }
                }
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    if let Some(f) = failure.into_inner().expect("lock") {
        return Err(CliError::Failed(format!("sweep run failed: {f}")));
    }
    if let Some(signal) = crate::sweep_journal::interrupted() {
        let done = results
            .lock()
            .expect("lock")
            .iter()
            .filter(|r| r.is_some())
            .count();
        let why = match &journal {
            Some(j) => format!(
                "sweep interrupted after {done} of {} runs; the finished runs are kept in {}: \
                 rerun the same command with --resume to finish",
                jobs.len(),
                j.path().display()
            ),
            None => format!(
                "sweep interrupted after {done} of {} runs (without --out nothing is kept)",
                jobs.len()
            ),
        };
        return Err(CliError::Signalled { signal, why });
    }
    let results = results.into_inner().expect("lock");
    let mut out = Vec::new();
    let mut traces = Vec::new();
    // The jobs are point-major: each point's seeds are consecutive.
    for (p, mine) in points.iter().zip(results.chunks(args.seeds as usize)) {
        let mine: Vec<&RunOutcome> = mine
            .iter()
            .map(|r| r.as_ref().expect("every job ran"))
            .collect();
        let runs: Vec<Metrics> = mine.iter().map(|(m, _)| m.clone()).collect();
        if let Some(t) = &mine[0].1 {
            traces.push(t.clone());
        }
        let col = |f: fn(&Metrics) -> f64| Spread::of(&runs.iter().map(f).collect::<Vec<_>>());
        out.push(PointResult {
            values: p.clone(),
            seeds: args.seeds,
            transmissions: col(|m| m.transmissions as f64),
            inter_event_time: col(|m| m.inter_event_time),
            ise: col(|m| m.ise),
            iae: col(|m| m.iae),
            itae: col(|m| m.itae),
            dropped: col(|m| m.dropped as f64),
            lost: col(|m| m.lost as f64),
            longest_loss_burst: col(|m| m.longest_loss_burst as f64),
            runs,
        });
    }
    let first = &jobs.first().expect("a sweep has at least one run").2;
    Ok(SweepOutput {
        points: out,
        layout: TraceLayout::new(&first.build_plant()?, &first.build_controller()?),
        traces,
    })
}

fn point_label(p: &PointResult) -> String {
    p.values
        .iter()
        .map(|(k, v)| format!("{} = {v}", key_label(k)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The printed table: one row per grid point.
pub fn table_text(points: &[PointResult]) -> String {
    let mut s = String::new();
    let seeds = points.first().map_or(1, |p| p.seeds);
    let fmt = |sp: &Spread| {
        if seeds > 1 {
            format!("{:.3} [{:.3}, {:.3}]", sp.mean, sp.min, sp.max)
        } else {
            format!("{:.3}", sp.mean)
        }
    };
    let w = if seeds > 1 { 24 } else { 9 };
    let _ = writeln!(
        s,
        "{:<28}{:>w$}{:>w$}{:>w$}{:>w$}{:>w$}",
        if seeds > 1 {
            format!("point ({seeds} seeds)")
        } else {
            "point".to_string()
        },
        "N",
        "T/N [s]",
        "ISE",
        "IAE",
        "ITAE"
    );
    for p in points {
        let n = if seeds > 1 {
            format!(
                "{:.1} [{}, {}]",
                p.transmissions.mean, p.transmissions.min, p.transmissions.max
            )
        } else {
            format!("{}", p.transmissions.mean)
        };
        let _ = writeln!(
            s,
            "{:<28}{:>w$}{:>w$}{:>w$}{:>w$}{:>w$}",
            point_label(p),
            n,
            fmt(&p.inter_event_time),
            fmt(&p.ise),
            fmt(&p.iae),
            fmt(&p.itae)
        );
    }
    s
}

fn write_files(dir: &Path, out: &SweepOutput) -> Result<Vec<PathBuf>, CliError> {
    let io =
        |e: std::io::Error| CliError::Failed(format!("cannot write into `{}`: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    let keys: Vec<String> = out.points.first().map_or(Vec::new(), |p| {
        p.values.iter().map(|(k, _)| k.clone()).collect()
    });
    let mut csv = keys.join(",");
    for q in [
        "transmissions",
        "inter_event_time",
        "ise",
        "iae",
        "itae",
        "dropped",
        "lost",
        "longest_loss_burst",
    ] {
        let _ = write!(csv, ",{q}_mean,{q}_min,{q}_max");
    }
    csv.push_str(",seeds\n");
    let mut runs = keys.join(",");
    runs.push_str(
        ",seed_index,transmissions,inter_event_time,ise,iae,itae,delivered,dropped,lost,longest_loss_burst,final_h1\n",
    );
    for p in &out.points {
        let vals: Vec<&str> = p.values.iter().map(|(_, v)| v.as_str()).collect();
        csv.push_str(&vals.join(","));
        for sp in [
            &p.transmissions,
            &p.inter_event_time,
            &p.ise,
            &p.iae,
            &p.itae,
            &p.dropped,
            &p.lost,
            &p.longest_loss_burst,
        ] {
            let _ = write!(csv, ",{},{},{}", sp.mean, sp.min, sp.max);
        }
        let _ = writeln!(csv, ",{}", p.seeds);
        for (i, m) in p.runs.iter().enumerate() {
            let _ = writeln!(
                runs,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                vals.join(","),
                i + 1,
                m.transmissions,
                m.inter_event_time,
                m.ise,
                m.iae,
                m.itae,
                m.delivered,
                m.dropped,
                m.lost,
                m.longest_loss_burst,
                m.final_h1
            );
        }
    }
    let mut written = Vec::new();
    for (name, text) in [
        ("sweep.csv", csv),
        ("runs.csv", runs),
        (
            "sweep.json",
            serde_json::to_string_pretty(&out.points).expect("json"),
        ),
    ] {
        std::fs::write(dir.join(name), text).map_err(io)?;
        written.push(dir.join(name));
    }
    // Overlays: one figure per signal, one curve per grid point (its first seed).
    let Some(first) = out.traces.first() else {
        return Ok(written);
    };
    let fixed = match (out.points[0].seeds > 1, out.points.len() > out.traces.len()) {
        (true, true) => format!(" (seed 1 of the first {} points)", out.traces.len()),
        (false, true) => format!(" (the first {} points)", out.traces.len()),
        (true, false) => " (seed 1 of each point)".to_string(),
        (false, false) => String::new(),
    };
    if first.columns != out.layout.merged() {
        return Err(CliError::Failed(
            "the swept points do not share one trace layout (different models?)".into(),
        ));
    }
    for signal in out.layout.plotted() {
        let (col, i) = (signal.column.name.as_str(), signal.index);
        let kind = if signal.kind == hamnet::sim::SignalKind::HeldInput {
            SeriesKind::Steps
        } else {
            SeriesKind::Line
        };
        let series = out
            .points
            .iter()
            .zip(&out.traces)
            .map(|(p, tr)| {
                Series::new(
                    point_label(p),
                    kind,
                    tr.rows.iter().map(|r| (r[0], r[i])).collect(),
                )
            })
            .collect();
        let fig = Figure {
            title: format!("{}{fixed}", signal.column.title),
            x_label: "time t [s]".into(),
            y_label: signal.column.axis_label(),
            series,
        };
        let stem = dir.join(col);
        render(&fig, &stem).map_err(|e| CliError::Failed(e.to_string()))?;
        written.push(stem.with_extension("png"));
        written.push(stem.with_extension("svg"));
    }
    Ok(written)
}

/// Runs `hamnet sweep`: prints the table (or JSON) and, with `--out`, writes sweep.csv,
/// runs.csv, sweep.json and one overlay figure per signal.
pub fn run_sweep(args: &SweepArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let result = sweep(args)?;
    let io = |e: std::io::Error| CliError::Failed(e.to_string());
    let files = match &args.out {
        Some(dir) => write_files(dir, &result)?,
        None => Vec::new(),
    };
    if args.json {
        crate::print_json(out, &result.points).map_err(io)?;
    } else {
        write!(out, "{}", table_text(&result.points)).map_err(io)?;
        if !args.quiet {
            for f in files {
                writeln!(out, "wrote {}", f.display()).map_err(io)?;
            }
        }
    }
    Ok(())
}
