//! Text rendering of metrics and of the paper's tables, hamnet next to the paper.

use hamnet::metrics::Metrics;
use hamnet::sim::Integrator;
use hamnet::tables::{table2_matching_cells, two_decimals, Table2Column, Table3Column};
use std::fmt::Write;

/// A value for people: six decimals, or scientific notation when that would print dozens
/// of digits (very large or very small magnitudes).
pub fn readable(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e9).contains(&x.abs()) {
        format!("{x:.6e}")
    } else {
        format!("{x:.6}")
    }
}

/// The metrics of one run, one per line: ISE/IAE/ITAE, transmissions N, T/N, packets.
pub fn metrics_text(m: &Metrics) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "integrator        {}", m.integrator);
    let _ = writeln!(s, "metric signal     {}", m.metric.name());
    let _ = writeln!(s, "ISE               {}", readable(m.ise));
    let _ = writeln!(s, "IAE               {}", readable(m.iae));
    let _ = writeln!(s, "ITAE              {}", readable(m.itae));
    let _ = writeln!(
        s,
        "transmissions     {} of {} samples",
        m.transmissions, m.samples
    );
    let _ = writeln!(s, "inter-event time  {:.4} s (T/N)", m.inter_event_time);
    let _ = writeln!(
        s,
        "delivered         {}  dropped (stale) {}  lost {}",
        m.delivered, m.dropped, m.lost
    );
    if m.lost > 0 {
        let _ = writeln!(s, "longest loss burst {}", m.longest_loss_burst);
    }
    let _ = writeln!(s, "final state       {:?}", m.final_state);
    let _ = writeln!(s, "final H1          {:.3e}", m.final_h1);
    s
}

fn row(s: &mut String, label: &str, values: impl Iterator<Item = String>) {
    let _ = write!(s, "{label:<22}");
    for v in values {
        let _ = write!(s, "{v:>8}");
    }
    s.push('\n');
}

fn mark(ours: f64, paper: f64) -> String {
    if (two_decimals(ours) - paper).abs() < 1e-9 {
        format!("{ours:.2}")
    } else {
        format!("{ours:.2}*")
    }
}

/// Table II (σ sweep, no delay), hamnet's cells next to the paper's, `*` where they
/// differ at two decimals.
pub fn table2_text(cols: &[Table2Column], integ: Integrator) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Table II: h = 0.3, no delay, x0 = (1, 1, 0), T = 20 s, indices of H1 ({} integrator)",
        integ.name()
    );
    row(&mut s, "sigma", cols.iter().map(|c| format!("{}", c.sigma)));
    row(
        &mut s,
        "transmissions N",
        cols.iter().map(|c| c.transmissions.to_string()),
    );
    for (name, ours, paper) in [
        (
            "inter-event T/N",
            cols.iter().map(|c| c.inter_event_time).collect::<Vec<_>>(),
            cols.iter()
                .map(|c| c.paper_inter_event_time)
                .collect::<Vec<_>>(),
        ),
        (
            "ISE",
            cols.iter().map(|c| c.ise).collect(),
            cols.iter().map(|c| c.paper_ise).collect(),
        ),
        (
            "IAE",
            cols.iter().map(|c| c.iae).collect(),
            cols.iter().map(|c| c.paper_iae).collect(),
        ),
        (
            "ITAE",
            cols.iter().map(|c| c.itae).collect(),
            cols.iter().map(|c| c.paper_itae).collect(),
        ),
    ] {
        row(
            &mut s,
            &format!("{name}  hamnet"),
            ours.iter().zip(&paper).map(|(o, p)| mark(*o, *p)),
        );
        row(
            &mut s,
            &format!("{name}  paper"),
            paper.iter().map(|p| format!("{p:.2}")),
        );
    }
    let _ = writeln!(
        s,
        "ISE/IAE/ITAE cells equal to the paper at two decimals: {}/24 (* marks a difference)",
        table2_matching_cells(cols)
    );
    s
}

/// Table III (τM sweep): mean [min, max] over the seeds next to the paper's value, and
/// whether that value lies in the range.
pub fn table3_text(cols: &[Table3Column], integ: Integrator) -> String {
    let mut s = String::new();
    let seeds = cols.first().map_or(0, |c| c.seeds);
    let _ = writeln!(
        s,
        "Table III: h = 0.2, sigma = 0.2, tau uniform on (0, tauM], {seeds} seeds: mean [min, max] ({} integrator)",
        integ.name()
    );
    let _ = writeln!(
        s,
        "{:<22}{}",
        "tauM",
        cols.iter()
            .map(|c| format!("{:>22}", c.tau_max))
            .collect::<String>()
    );
    type Get = fn(&Table3Column) -> (hamnet::tables::Spread, f64);
    let lines: [(&str, Get); 4] = [
        ("inter-event T/N", |c| {
            (c.inter_event_time, c.paper_inter_event_time)
        }),
        ("ISE", |c| (c.ise, c.paper_ise)),
        ("IAE", |c| (c.iae, c.paper_iae)),
        ("ITAE", |c| (c.itae, c.paper_itae)),
    ];
    for (name, get) in lines {
        let _ = write!(s, "{:<22}", format!("{name}  hamnet"));
        for c in cols {
            let (sp, _) = get(c);
            let _ = write!(
                s,
                "{:>22}",
                format!("{:.2} [{:.2}, {:.2}]", sp.mean, sp.min, sp.max)
            );
        }
        s.push('\n');
        let _ = write!(s, "{:<22}", format!("{name}  paper"));
        for c in cols {
            let (sp, p) = get(c);
            let inside = if sp.contains(p) {
                "in range"
            } else {
                "outside"
            };
            let _ = write!(s, "{:>22}", format!("{p:.2} ({inside})"));
        }
        s.push('\n');
    }
    let _ = write!(s, "{:<22}", "transmissions N");
    for c in cols {
        let _ = write!(
            s,
            "{:>22}",
            format!(
                "{:.1} [{}, {}]",
                c.transmissions.mean, c.transmissions.min, c.transmissions.max
            )
        );
    }
    s.push('\n');
    let _ = write!(s, "{:<22}", "dropped (stale)");
    for c in cols {
        let _ = write!(
            s,
            "{:>22}",
            format!(
                "{:.2} [{}, {}]",
                c.dropped.mean, c.dropped.min, c.dropped.max
            )
        );
    }
    s.push('\n');
    s
}
