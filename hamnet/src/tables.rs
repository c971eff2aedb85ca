//! The paper's Tables II and III: hamnet's numbers next to the printed ones.
//! Parameters not stated in the paper follow ERRATA.md (x0 = (1, 1, 0), T = 20 s,
//! indices of H1, delays uniform on (0, τM], first packet undelayed).

use crate::scenario::{Scenario, ScenarioError};
use crate::sim::{simulate, SimError, SimOptions};
use serde::{Deserialize, Serialize};

/// Table II as printed: h = 0.3, no delay.
pub const TABLE2_SIGMA: [f64; 8] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
/// Table II's printed rows, one entry per σ of [`TABLE2_SIGMA`].
pub const TABLE2_PAPER: PaperRows<8> = PaperRows {
    inter_event_time: [0.48, 0.61, 0.61, 0.63, 0.83, 1.00, 0.80, 1.54],
    ise: [1.31, 1.31, 1.32, 1.36, 1.43, 1.43, 1.43, 1.43],
    iae: [1.87, 1.87, 1.81, 1.88, 2.27, 2.27, 2.27, 2.30],
    itae: [2.27, 2.31, 2.08, 2.27, 3.81, 3.80, 3.83, 4.08],
};

/// Table III as printed: h = 0.2, σ = 0.2, τ uniform on (0, τM]. The IAE row repeats the
/// ISE row for τM ≥ 0.2 (a copy error, see ERRATA).
pub const TABLE3_TAU: [f64; 4] = [0.1, 0.2, 0.3, 0.4];
/// Table III's printed rows, one entry per τM of [`TABLE3_TAU`].
pub const TABLE3_PAPER: PaperRows<4> = PaperRows {
    inter_event_time: [0.42, 0.40, 0.40, 0.37],
    ise: [1.29, 1.32, 1.34, 1.35],
    iae: [1.79, 1.32, 1.34, 1.35],
    itae: [2.05, 2.09, 2.39, 2.40],
};

/// The rows of a table as the paper prints them, one entry per column (N columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperRows<const N: usize> {
    /// The row of mean inter-event times T / N (s).
    pub inter_event_time: [f64; N],
    /// The ISE row.
    pub ise: [f64; N],
    /// The IAE row.
    pub iae: [f64; N],
    /// The ITAE row.
    pub itae: [f64; N],
}

/// Why a table could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// The base scenario, with the table's overrides, does not validate.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// One run of the table failed.
    #[error("{what}: {source}")]
    Sim {
        /// Which run ("Table III, τM = 0.1, seed 3").
        what: String,
        /// Why it failed.
        source: SimError,
    },
}

/// One column of Table II.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table2Column {
    /// Trigger parameter σ of the column.
    pub sigma: f64,
    /// Number of transmissions in [0, T], the one at t = 0 included.
    pub transmissions: u64,
    /// Mean inter-event time T / N (s).
    pub inter_event_time: f64,
    /// ISE of the run.
    pub ise: f64,
    /// IAE of the run.
    pub iae: f64,
    /// ITAE of the run.
    pub itae: f64,
    /// The paper's inter-event time (s).
    pub paper_inter_event_time: f64,
    /// The paper's ISE.
    pub paper_ise: f64,
    /// The paper's IAE.
    pub paper_iae: f64,
    /// The paper's ITAE.
    pub paper_itae: f64,
}

/// Mean, min and max of a quantity over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Mean over the seeds.
    pub mean: f64,
    /// Smallest value over the seeds.
    pub min: f64,
    /// Largest value over the seeds.
    pub max: f64,
}

impl Spread {
    /// The spread of `v`, one value per seed.
    pub fn of(v: &[f64]) -> Self {
        Self {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
    /// Whether `x` lies in [min, max].
    pub fn contains(&self, x: f64) -> bool {
        self.min <= x && x <= self.max
    }
}

/// One column of Table III, over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table3Column {
    /// Largest delay τM of the column (s); τ uniform on (0, τM].
    pub tau_max: f64,
    /// Number of seeds run (1 ..= seeds).
    pub seeds: u64,
    /// Number of transmissions in [0, T], over the seeds.
    pub transmissions: Spread,
    /// Mean inter-event time T / N (s), over the seeds.
    pub inter_event_time: Spread,
    /// ISE over the seeds.
    pub ise: Spread,
    /// IAE over the seeds.
    pub iae: Spread,
    /// ITAE over the seeds.
    pub itae: Spread,
    /// Packets dropped as stale, over the seeds.
    pub dropped: Spread,
    /// The paper's inter-event time (s).
    pub paper_inter_event_time: f64,
    /// The paper's ISE.
    pub paper_ise: f64,
    /// The paper's IAE.
    pub paper_iae: f64,
    /// The paper's ITAE.
    pub paper_itae: f64,
}

fn base(base_toml: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(base_toml, overrides)
}

/// Table II from a base scenario (the paper's by default): h = 0.3, no delay, σ swept.
pub fn table2(base_toml: &str, opts: SimOptions) -> Result<Vec<Table2Column>, TableError> {
    TABLE2_SIGMA
        .iter()
        .enumerate()
        .map(|(i, &sigma)| {
            let s = base(
                base_toml,
                &[
                    "trigger.h=0.3".into(),
                    format!("trigger.sigma={sigma}"),
                    "network.delay={kind=\"constant\",min=0.0,max=0.0}".into(),
                    "experiment.dt=0.001".into(),
                ],
            )?;
            let r = simulate(&s, opts).map_err(|source| TableError::Sim {
                what: format!("Table II, σ = {sigma}"),
                source,
            })?;
            let m = r.metrics;
            Ok(Table2Column {
                sigma,
                transmissions: m.transmissions,
                inter_event_time: m.inter_event_time,
                ise: m.ise,
                iae: m.iae,
                itae: m.itae,
                paper_inter_event_time: TABLE2_PAPER.inter_event_time[i],
                paper_ise: TABLE2_PAPER.ise[i],
                paper_iae: TABLE2_PAPER.iae[i],
                paper_itae: TABLE2_PAPER.itae[i],
            })
        })
        .collect()
}

/// Table III over `seeds` seeds (1 ..= seeds): h = 0.2, σ = 0.2, τ uniform on (0, τM].
pub fn table3(
    base_toml: &str,
    opts: SimOptions,
    seeds: u64,
) -> Result<Vec<Table3Column>, TableError> {
    TABLE3_TAU
        .iter()
        .enumerate()
        .map(|(i, &tau)| {
            let mut cols: [Vec<f64>; 6] = Default::default();
            for seed in 1..=seeds {
                let s = base(
                    base_toml,
                    &[
                        "trigger.h=0.2".into(),
                        "trigger.sigma=0.2".into(),
                        format!("network.delay={{kind=\"uniform\",min=0.0,max={tau}}}"),
                        format!("network.seed={seed}"),
                        "network.first_packet_undelayed=true".into(),
                        "network.drop_stale=true".into(),
                    ],
                )?;
                let m = simulate(&s, opts)
                    .map_err(|source| TableError::Sim {
                        what: format!("Table III, τM = {tau}, seed {seed}"),
                        source,
                    })?
                    .metrics;
                for (c, v) in cols.iter_mut().zip([
                    m.transmissions as f64,
                    m.inter_event_time,
                    m.ise,
                    m.iae,
                    m.itae,
                    m.dropped as f64,
                ]) {
                    c.push(v);
                }
            }
            Ok(Table3Column {
                tau_max: tau,
                seeds,
                transmissions: Spread::of(&cols[0]),
                inter_event_time: Spread::of(&cols[1]),
                ise: Spread::of(&cols[2]),
                iae: Spread::of(&cols[3]),
                itae: Spread::of(&cols[4]),
                dropped: Spread::of(&cols[5]),
                paper_inter_event_time: TABLE3_PAPER.inter_event_time[i],
                paper_ise: TABLE3_PAPER.ise[i],
                paper_iae: TABLE3_PAPER.iae[i],
                paper_itae: TABLE3_PAPER.itae[i],
            })
        })
        .collect()
}

/// Rounds to the printed two decimals.
pub fn two_decimals(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// How many of Table II's 24 index cells (ISE, IAE, ITAE × 8) match to two decimals.
pub fn table2_matching_cells(cols: &[Table2Column]) -> usize {
    cols.iter()
        .map(|c| {
            [
                (c.ise, c.paper_ise),
                (c.iae, c.paper_iae),
                (c.itae, c.paper_itae),
            ]
            .iter()
            .filter(|(a, b)| (two_decimals(*a) - b).abs() < 1e-9)
            .count()
        })
        .sum()
}
