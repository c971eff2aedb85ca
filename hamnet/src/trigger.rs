//! The periodic event-triggering mechanism of eq. (ETM): at every sampling instant
//! transmit iff (ŷ − y)ᵀΩ(ŷ − y) ≥ σ yᵀΩy, where ŷ is the last *transmitted* sample.
//! The first sample is always transmitted; σ = 0 transmits every sample.

use nalgebra::DMatrix;

/// The event trigger with parameters σ and Ω, and the last transmitted sample ŷ.
#[derive(Debug, Clone)]
pub struct Trigger {
    sigma: f64,
    omega: DMatrix<f64>,
    last_sent: Option<Vec<f64>>,
}

impl Trigger {
    /// `omega` must be symmetric positive definite and `sigma ≥ 0`; the scenario
    /// validation guarantees both before a trigger is built.
    pub fn new(sigma: f64, omega: DMatrix<f64>) -> Self {
        Self {
            sigma,
            omega,
            last_sent: None,
        }
    }

    /// The rule's value 𝒞(e, y) = eᵀΩe − σyᵀΩy with e = ŷ − y (∞ before the first sample).
    pub fn condition(&self, y: &[f64]) -> f64 {
        let Some(last) = &self.last_sent else {
            return f64::INFINITY;
        };
        let m = y.len();
        let mut ee = 0.0;
        let mut yy = 0.0;
        for i in 0..m {
            for j in 0..m {
                let w = self.omega[(i, j)];
                ee += (last[i] - y[i]) * w * (last[j] - y[j]);
                yy += y[i] * w * y[j];
            }
        }
        ee - self.sigma * yy
    }

    /// Decides on the sample `y` taken at a sampling instant and remembers it when sent.
    pub fn decide(&mut self, y: &[f64]) -> bool {
        let send = self.condition(y) >= 0.0;
        if send {
            match &mut self.last_sent {
                Some(last) => last.copy_from_slice(y),
                None => self.last_sent = Some(y.to_vec()),
            }
        }
        send
    }

    /// The last transmitted sample ŷ, `None` before the first sample.
    pub fn last_sent(&self) -> Option<&[f64]> {
        self.last_sent.as_deref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar(sigma: f64) -> Trigger {
        Trigger::new(sigma, DMatrix::from_element(1, 1, 2.0))
    }

    #[test]
    fn the_first_sample_is_always_sent() {
        let mut t = scalar(100.0);
        assert!(t.decide(&[0.0]));
    }

    #[test]
    fn zero_sigma_is_periodic_sampling() {
        let mut t = scalar(0.0);
        assert!([1.0, 1.0, 0.5, 0.5, 0.0].iter().all(|&y| t.decide(&[y])));
    }

    #[test]
    fn a_hand_made_sequence_sends_when_the_error_is_large_enough() {
        // σ = 0.25: send iff (ŷ − y)² ≥ 0.25 y², i.e. |ŷ − y| ≥ |y|/2.
        let mut t = scalar(0.25);
        let ys = [1.0, 0.9, 0.7, 0.66, 0.4, 0.39, -0.1, 0.0];
        let sent: Vec<bool> = ys.iter().map(|&y| t.decide(&[y])).collect();
        // 1.0 first; 0.9: 0.01 < 0.2025 no; 0.7: 0.09 < 0.1225 no; 0.66: 0.1156 ≥ 0.1089 yes;
        // 0.4: 0.0676 ≥ 0.04 yes; 0.39: 0.0001 < 0.038 no; −0.1: 0.25 ≥ 0.0025 yes;
        // 0.0: 0.01 ≥ 0 yes (equality of the rule counts as a send).
        assert_eq!(
            sent,
            vec![true, false, false, true, true, false, true, true]
        );
        assert_eq!(t.last_sent(), Some(&[0.0][..]));
    }

    #[test]
    fn omega_cancels_for_a_scalar_output() {
        let mut a = Trigger::new(0.3, DMatrix::from_element(1, 1, 1.0));
        let mut b = Trigger::new(0.3, DMatrix::from_element(1, 1, 17.0));
        for k in 0..50 {
            let y = [(k as f64 * 0.37).sin()];
            assert_eq!(a.decide(&y), b.decide(&y));
        }
    }

    #[test]
    fn a_matrix_omega_weights_the_components() {
        // Ω = diag(1, 0.01): an error in the second component barely counts.
        let omega = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.01]);
        let mut t = Trigger::new(0.1, omega);
        assert!(t.decide(&[1.0, 1.0]));
        assert!(!t.decide(&[1.0, 0.0]));
        assert!(t.decide(&[0.5, 1.0]));
    }
}
