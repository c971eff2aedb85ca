//! Reading a finished run directory back: the three CSV traces joined on the grid tick
//! into the simulator's trace format, the metrics assembled from the summaries, and the
//! comparison with the in-process reference.

use crate::CliError;
use hamnet::metrics::Metrics;
use hamnet::sim::{Trace, TraceLayout};
use hamnet::{Scenario, SimResult};
use serde::Serialize;
use std::path::Path;
use transport::summary::ProcessSummary;
use transport::Mode;

/// How a distributed run compares with the reference grid simulation.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Lock-step: every trace value and index equal to the last bit.
    pub bit_identical: bool,
    pub max_abs_state_difference: f64,
    pub ise_relative_difference: f64,
    pub iae_relative_difference: f64,
    pub itae_relative_difference: f64,
    pub transmissions_difference: i64,
    /// The stated tolerance for this mode and whether the run is within it.
    pub tolerance: String,
    pub within_tolerance: bool,
}

/// Timing of the three processes (realtime).
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub plant: Option<transport::stats::CycleStats>,
    pub controller: Option<transport::stats::CycleStats>,
    pub delivery_error: Option<transport::stats::Percentiles>,
    pub deliveries_due_before_reception: Option<u64>,
    pub ipc_sample_latency: Option<transport::stats::Percentiles>,
    pub ipc_delivery_latency: Option<transport::stats::Percentiles>,
}

pub struct Collected {
    pub trace: Trace,
    pub metrics: Metrics,
    pub comparison: Comparison,
    pub summaries: Vec<ProcessSummary>,
    pub timing: Timing,
}

/// Realtime tolerance: ISE/IAE/ITAE within 5 % of the grid reference. Why that much:
/// arrivals land on the first controller tick after the wall-clock delivery (≤ dt late,
/// plus IPC latency and scheduling jitter), and a late trigger decision can flip near
/// the threshold, which changes one held value for a sampling period.
pub const REALTIME_TOLERANCE: f64 = 0.05;

/// A process CSV as (header, rows): the same reader `hamnet report` uses.
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), CliError> {
    let t = crate::run_dir::read_trace(path).map_err(|e| CliError::Failed(e.to_string()))?;
    Ok((t.columns, t.rows))
}

fn summary(dir: &Path, role: &str) -> Result<ProcessSummary, CliError> {
    let path = dir.join(format!("{role}.json"));
    let text = std::fs::read_to_string(&path)
        .map_err(|e| CliError::Failed(format!("cannot read `{}`: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| CliError::Failed(format!("`{}`: {e}", path.display())))
}

fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        (a - b).abs()
    } else {
        ((a - b) / b).abs()
    }
}

pub fn collect(
    dir: &Path,
    s: &Scenario,
    reference: &SimResult,
    mode: Mode,
) -> Result<Collected, CliError> {
    let (ph, plant) = read_csv(&dir.join("plant.csv"))?;
    let (ch, ctrl) = read_csv(&dir.join("controller.csv"))?;
    if plant.len() != ctrl.len() {
        return Err(CliError::Failed(format!(
            "plant.csv has {} rows, controller.csv {}",
            plant.len(),
            ctrl.len()
        )));
    }
    let ref_trace = reference.trace.as_ref().expect("the reference is traced");
    let layout = TraceLayout::new(&s.build_plant()?, &s.build_controller()?);
    for (file, header, expected) in [
        ("plant.csv", &ph, layout.plant_columns()),
        ("controller.csv", &ch, layout.controller_columns()),
    ] {
        if *header != expected {
            return Err(CliError::Failed(format!(
                "{file} has the columns {header:?}, this scenario's layout is {expected:?}"
            )));
        }
    }
    let mut rows = Vec::with_capacity(plant.len());
    for (p, c) in plant.iter().zip(&ctrl) {
        if p[0] != c[0] {
            return Err(CliError::Failed(format!(
                "tick mismatch: plant {} vs controller {}",
                p[0], c[0]
            )));
        }
        let mut r = Vec::with_capacity(ref_trace.columns.len());
        layout.merge_file_rows(&mut r, p, c);
        rows.push(r);
    }
    let trace = Trace {
        columns: ref_trace.columns.clone(),
        rows,
    };
    let plant_s = summary(dir, "plant")?;
    let net_s = summary(dir, "network")?;
    let ctrl_s = summary(dir, "controller")?;
    let pf = plant_s
        .plant
        .clone()
        .ok_or_else(|| CliError::Failed("plant.json has no figures".into()))?;
    let nf = net_s
        .network
        .clone()
        .ok_or_else(|| CliError::Failed("network.json has no figures".into()))?;
    let cf = ctrl_s
        .controller
        .clone()
        .ok_or_else(|| CliError::Failed("controller.json has no figures".into()))?;
    let mut final_state = pf.final_x1.clone();
    final_state.extend_from_slice(&cf.final_x2);
    let t = s.experiment.duration;
    let metrics = Metrics {
        metric: s.experiment.metric.clone(),
        integrator: format!("distributed-{}", mode.name()),
        duration: t,
        ise: pf.ise,
        iae: pf.iae,
        itae: pf.itae,
        transmissions: nf.link.transmissions,
        inter_event_time: t / nf.link.transmissions.max(1) as f64,
        samples: nf.link.samples,
        delivered: nf.link.delivered,
        dropped: nf.link.dropped_stale,
        final_state,
        final_h1: pf.final_h1,
    };
    let r = &reference.metrics;
    let same_len = trace.rows.len() == ref_trace.rows.len();
    let states = layout.merged_state_range();
    let max_abs = if same_len {
        trace
            .rows
            .iter()
            .zip(&ref_trace.rows)
            .flat_map(|(a, b)| {
                a[states.clone()]
                    .iter()
                    .zip(&b[states.clone()])
                    .map(|(x, y)| (x - y).abs())
            })
            .fold(0.0, f64::max)
    } else {
        f64::INFINITY
    };
    let bits = |a: f64, b: f64| a.to_bits() == b.to_bits();
    let bit_identical = same_len
        && trace
            .rows
            .iter()
            .zip(&ref_trace.rows)
            .all(|(a, b)| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| bits(*x, *y)))
        && bits(metrics.ise, r.ise)
        && bits(metrics.iae, r.iae)
        && bits(metrics.itae, r.itae)
        && metrics.transmissions == r.transmissions
        && metrics.delivered == r.delivered
        && metrics.dropped == r.dropped;
    let (ise_d, iae_d, itae_d) = (
        rel(metrics.ise, r.ise),
        rel(metrics.iae, r.iae),
        rel(metrics.itae, r.itae),
    );
    let (tolerance, within) = match mode {
        Mode::Lockstep => (
            "bit-identical to `hamnet sim --integrator grid`".to_string(),
            bit_identical,
        ),
        Mode::Realtime => (
            format!(
                "ISE, IAE and ITAE within {:.0} % of the grid reference",
                REALTIME_TOLERANCE * 100.0
            ),
            ise_d <= REALTIME_TOLERANCE
                && iae_d <= REALTIME_TOLERANCE
                && itae_d <= REALTIME_TOLERANCE,
        ),
    };
    let comparison = Comparison {
        bit_identical,
        max_abs_state_difference: max_abs,
        ise_relative_difference: ise_d,
        iae_relative_difference: iae_d,
        itae_relative_difference: itae_d,
        transmissions_difference: metrics.transmissions as i64 - r.transmissions as i64,
        tolerance,
        within_tolerance: within,
    };
    let timing = Timing {
        plant: plant_s.timing.clone(),
        controller: ctrl_s.timing.clone(),
        delivery_error: (mode == Mode::Realtime).then_some(nf.delivery_error),
        deliveries_due_before_reception: (mode == Mode::Realtime)
            .then_some(nf.due_before_reception),
        ipc_sample_latency: (mode == Mode::Realtime).then_some(nf.ipc_sample_latency),
        ipc_delivery_latency: (mode == Mode::Realtime).then_some(cf.ipc_delivery_latency),
    };
    Ok(Collected {
        trace,
        metrics,
        comparison,
        summaries: vec![plant_s, net_s, ctrl_s],
        timing,
    })
}

/// The human-readable report of a launch.
pub fn text(m: &super::Manifest, c: &Collected) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let g = &m.certificate;
    let _ = writeln!(
        s,
        "run {} ({} mode{}) — {}",
        m.run_id,
        m.mode.name(),
        if m.mode == Mode::Realtime {
            format!(", speed {}", m.speed)
        } else {
            String::new()
        },
        if g.uncertified_launch {
            "UNCERTIFIED launch".to_string()
        } else {
            format!("certified ({} condition: {})", g.condition.name(), g.proves)
        }
    );
    s.push_str(&crate::table_view::metrics_text(&m.metrics));
    let cmp = &c.comparison;
    let _ = writeln!(
        s,
        "reference (grid)  ISE {:.6}  IAE {:.6}  ITAE {:.6}  N {}",
        m.reference.ise, m.reference.iae, m.reference.itae, m.reference.transmissions
    );
    let _ = writeln!(
        s,
        "difference        ISE {:.2e}  IAE {:.2e}  ITAE {:.2e} (relative), max |state| {:.2e}, bit-identical: {}",
        cmp.ise_relative_difference, cmp.iae_relative_difference, cmp.itae_relative_difference, cmp.max_abs_state_difference, cmp.bit_identical
    );
    let _ = writeln!(
        s,
        "tolerance         {}: {}",
        cmp.tolerance,
        if cmp.within_tolerance {
            "met"
        } else {
            "NOT met"
        }
    );
    if let Some(p) = &c.timing.plant {
        let _ = writeln!(s, "plant timing      {} cycles, {} deadline misses, jitter p50 {:.1} µs p99 {:.1} µs max {:.1} µs", p.cycles, p.deadline_misses, p.jitter.p50_us, p.jitter.p99_us, p.jitter.max_us);
    }
    if let Some(p) = &c.timing.controller {
        let _ = writeln!(s, "controller timing {} cycles, {} deadline misses, jitter p50 {:.1} µs p99 {:.1} µs max {:.1} µs", p.cycles, p.deadline_misses, p.jitter.p50_us, p.jitter.p99_us, p.jitter.max_us);
    }
    if let Some(d) = &c.timing.delivery_error {
        let _ = writeln!(
            s,
            "delivery error    p50 {:.1} µs p99 {:.1} µs max {:.1} µs ({} packets; {} more were due before their sample reached the network)",
            d.p50_us,
            d.p99_us,
            d.max_us,
            d.count,
            c.timing.deliveries_due_before_reception.unwrap_or(0)
        );
    }
    let latency: Vec<String> = c
        .summaries
        .iter()
        .map(|p| format!("{} {}", p.role, cpu_latency_word(p.cpu_latency)))
        .collect();
    let _ = writeln!(
        s,
        "CPU wake-up       0 µs latency request: {}",
        latency.join(", ")
    );
    if let Some(d) = &c.timing.ipc_sample_latency {
        let _ = writeln!(
            s,
            "IPC plant→network p50 {:.1} µs p99 {:.1} µs max {:.1} µs",
            d.p50_us, d.p99_us, d.max_us
        );
    }
    let _ = writeln!(
        s,
        "wall time         {:.3} s ({:.0}× real time)",
        m.wall_time_s, m.simulated_per_wall
    );
    s
}

fn cpu_latency_word(state: transport::cpu_latency::CpuLatencyState) -> &'static str {
    use transport::cpu_latency::CpuLatencyState::*;
    match state {
        Held => "held",
        Declined => "declined (--allow-cpu-idle)",
        Unavailable => "refused (see its log)",
    }
}
