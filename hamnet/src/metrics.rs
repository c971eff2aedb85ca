//! Performance indices and their signal. ISE, IAE and ITAE are integrated as extra
//! quadrature states of the ODE (so they get the integrator's accuracy), not summed
//! afterwards from a trace.

use serde::{Deserialize, Serialize};

/// The signal s(t) the indices are computed of, as a scenario names it
/// (`experiment.metric`): `"H1"` (the default), `"H"`, or the name of a plant state as
/// the plant's model labels it (`"q"` for the pendulum, `"x1_0"` for an unlabelled one).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(from = "String", into = "String")]
pub enum MetricSignal {
    /// Plant energy H1(x1) (the paper's choice).
    #[default]
    H1,
    /// Total energy H1 + H2.
    H,
    /// One plant state, by name.
    State(String),
}

impl From<String> for MetricSignal {
    fn from(s: String) -> Self {
        match s.as_str() {
            "H1" => MetricSignal::H1,
            "H" => MetricSignal::H,
            _ => MetricSignal::State(s),
        }
    }
}

impl From<MetricSignal> for String {
    fn from(m: MetricSignal) -> Self {
        m.name().to_string()
    }
}

impl MetricSignal {
    /// The name a scenario uses for it.
    pub fn name(&self) -> &str {
        match self {
            MetricSignal::H1 => "H1",
            MetricSignal::H => "H",
            MetricSignal::State(name) => name,
        }
    }

    /// Resolves the signal against `plant` (its state names are built only for a state:
    /// a run resolves its metric every time it starts).
    pub fn resolve_for(&self, plant: &dyn crate::ph::PortHamiltonian) -> Result<Metric, String> {
        let names = match self {
            MetricSignal::State(_) => crate::sim::TraceLayout::plant_state_names(plant),
            _ => Vec::new(),
        };
        self.resolve(&names)
    }

    /// Resolves a state name against the plant's state names (its trace columns).
    pub fn resolve(&self, plant_states: &[String]) -> Result<Metric, String> {
        Ok(match self {
            MetricSignal::H1 => Metric::H1,
            MetricSignal::H => Metric::H,
            MetricSignal::State(name) => {
                Metric::State(plant_states.iter().position(|s| s == name).ok_or_else(|| {
                    format!(
                        "`{name}` is neither H1, H nor a plant state ({})",
                        plant_states.join(", ")
                    )
                })?)
            }
        })
    }
}

/// A [`MetricSignal`] resolved against the plant: what the hot loop evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// H1(x1).
    H1,
    /// H1 + H2.
    H,
    /// `x1[i]`.
    State(usize),
}

impl Metric {
    /// The signal's value from the plant state, H1(x1) and H2.
    #[inline]
    pub fn value(self, x1: &[f64], h1: f64, h2: f64) -> f64 {
        match self {
            Metric::H1 => h1,
            Metric::H => h1 + h2,
            Metric::State(i) => x1[i],
        }
    }

    /// Whether the signal needs the controller's energy H2.
    pub fn needs_h2(self) -> bool {
        self == Metric::H
    }
}

/// Number of quadrature states appended to the ODE state.
pub const QUADRATURE_STATES: usize = 3;

/// Derivatives of (ISE, IAE, ITAE) for the signal value s at time t.
#[inline]
pub fn quadrature_rates(t: f64, s: f64, out: &mut [f64]) {
    out[0] = s * s;
    out[1] = s.abs();
    out[2] = t * s.abs();
}

/// The figures of one run, as `hamnet sim --json` prints them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// The signal s(t) the indices are computed of.
    pub metric: MetricSignal,
    /// Name of the integrator of the run ("exact", "dop853", "rk4" or "grid").
    pub integrator: String,
    /// Horizon T of the run (s).
    pub duration: f64,
    /// ISE = ∫₀ᵀ s(t)² dt.
    pub ise: f64,
    /// IAE = ∫₀ᵀ |s(t)| dt.
    pub iae: f64,
    /// ITAE = ∫₀ᵀ t·|s(t)| dt.
    pub itae: f64,
    /// Number of transmissions in [0, T], the one at t = 0 included.
    pub transmissions: u64,
    /// T / N.
    pub inter_event_time: f64,
    /// Sampling instants in [0, T] offered to the trigger.
    pub samples: u64,
    /// Packets the controller applied (held as ŷ1).
    pub delivered: u64,
    /// Packets dropped as stale (overtaken by a newer one already applied).
    pub dropped: u64,
    /// Packets lost in the channel.
    #[serde(default)]
    pub lost: u64,
    /// Longest run of consecutive lost transmissions.
    #[serde(default)]
    pub longest_loss_burst: u64,
    /// The actuation channel's counters, when the actuation is networked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuation: Option<crate::link::LinkStats>,
    /// ξ(T) = (x1, x2).
    pub final_state: Vec<f64>,
    /// H1(ξ(T)).
    pub final_h1: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_are_the_three_integrands() {
        let mut r = [0.0; 3];
        quadrature_rates(2.0, -3.0, &mut r);
        assert_eq!(r, [9.0, 3.0, 6.0]);
    }
}
