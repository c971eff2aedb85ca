//! `hamnet report DIR`: figures (PNG + SVG) of a run — the plant states, the held
//! controller input with the transmission instants (and lost transmissions) marked, the
//! per-packet delay for delayed or lossy runs — and a markdown summary with the metrics and, for launches, the timing.

use crate::run_dir::RunDir;
use crate::CliError;
use hamnet::sim::SignalKind;
use hamnet_plot::{render, Figure, Series, SeriesKind};
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `hamnet report`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// Run directory written by `hamnet sim --out` or `hamnet launch`.
    pub dir: PathBuf,
}

/// Value of column `i` at time `t` (the last row at or before t).
fn at(trace: &hamnet::sim::Trace, i: usize, t: f64) -> f64 {
    let k = trace
        .rows
        .partition_point(|r| r[0] <= t + 1e-12)
        .saturating_sub(1);
    trace.rows.get(k).map_or(f64::NAN, |r| r[i])
}

/// Writes the figures and `report.md`; returns the files written.
pub fn report(dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let run = RunDir::open(dir)?;
    let tr = &run.trace;
    let ti = 0;
    let mut written = Vec::new();
    let sent: Vec<f64> = run.packets.iter().map(|p| p.t_sample).collect();
    let lossy = run.packets.iter().any(|p| p.lost);
    let delayed = lossy || run.packets.iter().any(|p| p.delay > 0.0);
    let plot_err = |e: hamnet_plot::PlotError| CliError::Failed(e.to_string());
    for signal in run.layout.plotted() {
        let (col, i) = (signal.column.name.as_str(), signal.index);
        let held = signal.kind == SignalKind::HeldInput;
        let (title, ylab) = if held {
            (
                format!("{} = ŷ1 (held)", signal.column.title),
                signal.column.axis_label(),
            )
        } else {
            (signal.column.title.clone(), signal.column.axis_label())
        };
        let kind = if held {
            SeriesKind::Steps
        } else {
            SeriesKind::Line
        };
        let mut series = vec![Series::new(
            col,
            kind,
            tr.rows.iter().map(|r| (r[ti], r[i])).collect(),
        )];
        if held {
            let arrivals: Vec<(f64, f64)> = run
                .packets
                .iter()
                .filter(|p| p.applied)
                .map(|p| (p.t_arrival, at(tr, i, p.t_arrival)))
                .collect();
            series.push(Series::new(
                "arrival of a transmitted sample",
                SeriesKind::Markers,
                arrivals,
            ));
            if lossy {
                series.push(Series::new(
                    "lost transmission (sent at)",
                    SeriesKind::Markers,
                    run.packets
                        .iter()
                        .filter(|p| p.lost)
                        .map(|p| (p.t_sample, at(tr, i, p.t_sample)))
                        .collect(),
                ));
            }
        } else if !sent.is_empty() && signal.kind != SignalKind::Energy {
            series.push(Series::new(
                "transmission instant",
                SeriesKind::Markers,
                sent.iter().map(|t| (*t, at(tr, i, *t))).collect(),
            ));
        }
        let fig = Figure {
            title,
            x_label: "time t [s]".into(),
            y_label: ylab,
            series,
        };
        let stem = dir.join(col);
        render(&fig, &stem).map_err(plot_err)?;
        written.push(stem.with_extension("png"));
        written.push(stem.with_extension("svg"));
    }
    if delayed {
        let fig = Figure {
            title: "Network delay per transmitted packet".into(),
            x_label: "sampling instant t_k [s]".into(),
            y_label: "delay τ_k [s]".into(),
            series: vec![
                Series::new(
                    "applied",
                    SeriesKind::Stems,
                    run.packets
                        .iter()
                        .filter(|p| p.applied)
                        .map(|p| (p.t_sample, p.delay))
                        .collect(),
                ),
                Series::new(
                    "dropped (stale) or in flight at the end",
                    SeriesKind::Markers,
                    run.packets
                        .iter()
                        .filter(|p| !p.applied && !p.lost)
                        .map(|p| (p.t_sample, p.delay))
                        .collect(),
                ),
                Series::new(
                    "lost",
                    SeriesKind::Markers,
                    run.packets
                        .iter()
                        .filter(|p| p.lost)
                        .map(|p| (p.t_sample, p.delay))
                        .collect(),
                ),
            ],
        };
        let stem = dir.join("delay");
        render(&fig, &stem).map_err(plot_err)?;
        written.push(stem.with_extension("png"));
        written.push(stem.with_extension("svg"));
    }
    let md = summary(&run);
    let path = dir.join("report.md");
    std::fs::write(&path, md)
        .map_err(|e| CliError::Failed(format!("cannot write `{}`: {e}", path.display())))?;
    written.push(path);
    Ok(written)
}

fn summary(run: &RunDir) -> String {
    let m = &run.metrics;
    let mut s = String::new();
    let _ = writeln!(s, "# Run report\n");
    if let Some(man) = &run.manifest {
        let _ = writeln!(
            s,
            "Run `{}`, mode **{}**, seed {}, certificate: **{}** ({} condition){}.\n",
            man["run_id"].as_str().unwrap_or("?"),
            man["mode"].as_str().unwrap_or("?"),
            man["seed"],
            man["certificate"]["verdict"].as_str().unwrap_or("?"),
            man["certificate"]["condition"].as_str().unwrap_or("?"),
            if man["certificate"]["uncertified_launch"] == true {
                ", **UNCERTIFIED launch**"
            } else {
                ""
            }
        );
    }
    let _ = writeln!(s, "| metric | value |\n|---|---|");
    for (k, name) in [
        ("ise", "ISE"),
        ("iae", "IAE"),
        ("itae", "ITAE"),
        ("transmissions", "transmissions N"),
        ("samples", "samples"),
        ("inter_event_time", "average inter-event time T/N [s]"),
        ("delivered", "delivered"),
        ("dropped", "dropped (stale)"),
        ("lost", "lost"),
        ("longest_loss_burst", "longest loss burst"),
        ("final_h1", "final H1"),
        ("metric", "signal of the indices"),
        ("integrator", "integrator"),
    ] {
        let v = &m[k];
        let text = match v.as_f64() {
            Some(x) if v.is_f64() && x != 0.0 && x.abs() < 1e-3 => format!("{x:.3e}"),
            Some(x) if v.is_f64() => format!("{x:.6}"),
            _ => v.to_string().trim_matches('"').to_string(),
        };
        let _ = writeln!(s, "| {name} | {text} |");
    }
    if let Some(man) = &run.manifest {
        let c = &man["comparison"];
        let _ = writeln!(
            s,
            "\nCompared with the grid reference: ISE {:.2e}, IAE {:.2e}, ITAE {:.2e} relative difference; bit-identical: {}; tolerance ({}) {}.",
            c["ise_relative_difference"].as_f64().unwrap_or(f64::NAN),
            c["iae_relative_difference"].as_f64().unwrap_or(f64::NAN),
            c["itae_relative_difference"].as_f64().unwrap_or(f64::NAN),
            c["bit_identical"],
            c["tolerance"].as_str().unwrap_or(""),
            if c["within_tolerance"] == true { "met" } else { "NOT met" }
        );
        if let Some(procs) = man["processes"].as_array() {
            let _ = writeln!(s, "\n| process | cycles | deadline misses | jitter p50 / p99 / max [µs] | wall [s] |\n|---|---|---|---|---|");
            for p in procs {
                let t = &p["timing"];
                let f =
                    |v: &serde_json::Value| v.as_f64().map_or("-".into(), |x| format!("{x:.1}"));
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} / {} / {} | {:.3} |",
                    p["role"].as_str().unwrap_or("?"),
                    t["cycles"].as_u64().map_or("-".into(), |x| x.to_string()),
                    t["deadline_misses"]
                        .as_u64()
                        .map_or("-".into(), |x| x.to_string()),
                    f(&t["jitter"]["p50_us"]),
                    f(&t["jitter"]["p99_us"]),
                    f(&t["jitter"]["max_us"]),
                    p["wall_time_s"].as_f64().unwrap_or(f64::NAN)
                );
            }
            if let Some(net) = procs.iter().find(|p| p["role"] == "network") {
                let d = &net["network"]["delivery_error"];
                if d["count"].as_u64().unwrap_or(0) > 0 {
                    let _ = writeln!(
                        s,
                        "\nDelivery error (actual − requested): p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs over {} packets.",
                        d["p50_us"].as_f64().unwrap_or(f64::NAN),
                        d["p99_us"].as_f64().unwrap_or(f64::NAN),
                        d["max_us"].as_f64().unwrap_or(f64::NAN),
                        d["count"]
                    );
                }
            }
        }
    }
    let figures: Vec<String> = run
        .layout
        .plotted()
        .iter()
        .map(|p| format!("{}.png", p.column.name))
        .collect();
    let _ = writeln!(
        s,
        "\nFigures: {} (and .svg){}.",
        figures.join(", "),
        if run.packets.iter().any(|p| p.delay > 0.0) {
            ", delay.png"
        } else {
            ""
        }
    );
    s
}

/// Runs `hamnet report`, printing the files written.
pub fn run_report(args: &ReportArgs, out: &mut dyn Write) -> Result<(), CliError> {
    let files = report(&args.dir)?;
    for f in files {
        writeln!(out, "{}", f.display()).map_err(|e| CliError::Failed(e.to_string()))?;
    }
    Ok(())
}
