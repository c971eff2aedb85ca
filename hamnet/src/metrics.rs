//! Performance indices and their signal. ISE, IAE and ITAE are integrated as extra
//! quadrature states of the ODE (so they get the integrator's accuracy), not summed
//! afterwards from a trace.

use serde::{Deserialize, Serialize};

/// The signal s(t) the indices are computed of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum MetricSignal {
    /// Plant energy H1(x1) (the paper's choice).
    #[default]
    H1,
    /// First plant state (the pendulum angle).
    #[serde(rename = "q")]
    Q,
    /// Second plant state (the pendulum momentum).
    #[serde(rename = "p")]
    P,
    /// Total energy H1 + H2.
    H,
}

impl MetricSignal {
    pub fn name(self) -> &'static str {
        match self {
            MetricSignal::H1 => "H1",
            MetricSignal::Q => "q",
            MetricSignal::P => "p",
            MetricSignal::H => "H",
        }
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
    pub metric: MetricSignal,
    pub integrator: String,
    pub duration: f64,
    pub ise: f64,
    pub iae: f64,
    pub itae: f64,
    /// Number of transmissions in [0, T], the one at t = 0 included.
    pub transmissions: u64,
    /// T / N.
    pub inter_event_time: f64,
    pub samples: u64,
    pub delivered: u64,
    pub dropped: u64,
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
