//! One piece of the piecewise (`exact`, `rk4`) integration: the held inputs are constant
//! from `t0` to `t1`, so the closed loop is one smooth ODE there.

use super::closed_loop::{LoopRhs, LoopVisitor};
use super::dop853::{dop853_piece_in, DenseStep, Dop853Work, Dynamic, Fixed, OdeError};
use super::ode::{rk4_piece, OdeWork};
use crate::metrics::QUADRATURE_STATES;
use crate::ph::PortHamiltonian;

/// How a piece is integrated.
#[derive(Debug, Clone, Copy)]
pub(super) enum PieceMethod {
    /// DOP853 at this tolerance.
    Dop853 { tolerance: f64 },
    /// Equal RK4 steps no longer than this.
    Rk4 { max_step: f64 },
}

/// Integrates y over [t0, t1] with ŷ1 (and ŷ2, when the actuation is networked) held,
/// pushing every accepted step onto `steps` when it is given (for the trace's rows).
pub(super) struct Piece<'a> {
    pub t0: f64,
    pub t1: f64,
    pub y: &'a mut [f64],
    pub y_hat: &'a [f64],
    pub y2_hat: Option<&'a [f64]>,
    pub method: PieceMethod,
    /// Nothing the ODE depends on changed at t0 (see [`super::dop853::dop853_piece`]).
    pub same_rhs: bool,
    pub dop: &'a mut Dop853Work,
    pub rk4: &'a mut OdeWork,
    pub steps: Option<&'a mut Vec<(f64, Vec<f64>)>>,
    /// Where DOP853 writes each accepted step's interpolant (its steps are too long for
    /// a cubic through the step ends to be accurate): (t0, h, coefficients).
    pub dense: Option<&'a mut Vec<(f64, f64, Vec<f64>)>>,
}

impl LoopVisitor for Piece<'_> {
    type Output = Result<(), OdeError>;

    fn visit<P: PortHamiltonian, C: PortHamiltonian>(
        self,
        mut rhs: LoopRhs<'_, P, C>,
    ) -> Result<(), OdeError> {
        let (y_hat, y2_hat) = (self.y_hat, self.y2_hat);
        let reads = rhs.reads();
        debug_assert_eq!(reads + QUADRATURE_STATES, self.y.len());
        let mut steps = self.steps;
        let mut dense_steps = self.dense;
        let observe = |t: f64, y: &[f64], dense: Option<&DenseStep>| {
            if let Some(s) = steps.as_mut() {
                s.push((t, y.to_vec()));
            }
            if let (Some(s), Some(d)) = (dense_steps.as_mut(), dense) {
                s.push((d.t0, d.h, d.coefficients().to_vec()));
            }
        };
        match self.method {
            PieceMethod::Dop853 { tolerance } => {
                // The loops of the scenarios people run most (a pendulum-like plant of two
                // or four states, or one state, with a one-state controller and one port)
                // with every dimension known at compile time.
                macro_rules! by_dimensions {
                    ($(($n1:literal, $n2:literal, $m:literal))*) => {
                        match rhs.dims() {
                            $(($n1, $n2, $m) => {
                                let mut f = |t: f64, y: &[f64], dy: &mut [f64]| {
                                    rhs.eval_fixed::<$n1, $n2, $m>(t, y, y_hat, y2_hat, dy)
                                };
                                return dop853_piece_in(
                                    Fixed::<{ $n1 + $n2 + QUADRATURE_STATES }>, $n1 + $n2,
                                    &mut f, self.t0, self.t1, self.y, tolerance,
                                    self.same_rhs, self.dop, observe,
                                );
                            })*
                            _ => {}
                        }
                    };
                }
                by_dimensions!((1, 1, 1)(2, 1, 1)(4, 1, 1));
                let mut f = |t: f64, y: &[f64], dy: &mut [f64]| rhs.eval(t, y, y_hat, y2_hat, dy);
                macro_rules! by_dimension {
                    ($($n:literal)*) => {
                        match self.y.len() {
                            // The quadratures are the last components: a constant
                            // number read, so that the stage loops unroll.
                            $($n => dop853_piece_in(
                                Fixed::<$n>, $n - QUADRATURE_STATES, &mut f, self.t0, self.t1, self.y, tolerance,
                                self.same_rhs, self.dop, observe,
                            ),)*
                            n => dop853_piece_in(
                                Dynamic(n), reads, &mut f, self.t0, self.t1, self.y, tolerance,
                                self.same_rhs, self.dop, observe,
                            ),
                        }
                    };
                }
                // Σ1 and Σ2 of one to four states each, and the three quadratures.
                by_dimension!(5 6 7 8 9 10 11)
            }
            PieceMethod::Rk4 { max_step } => {
                let mut f = |t: f64, y: &[f64], dy: &mut [f64]| rhs.eval(t, y, y_hat, y2_hat, dy);
                let mut observe = observe;
                let observe = |t: f64, y: &[f64]| observe(t, y, None);
                rk4_piece(
                    &mut f, self.t0, self.t1, self.y, max_step, self.rk4, observe,
                );
                Ok(())
            }
        }
    }
}
