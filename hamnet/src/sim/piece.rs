//! One piece of the piecewise (`exact`, `rk4`) integration: the held inputs are constant
//! from `t0` to `t1`, so the closed loop is one smooth ODE there.

use super::closed_loop::{LoopRhs, LoopVisitor};
use super::dop853::{dop853_piece_in, DenseStep, Dop853Work, Dynamic, Fixed, OdeError};
use super::ode::{rk4_piece, OdeWork};
use super::taylor::{taylor_piece, InnerSamples, LoopDims, TaylorLoop, TaylorStep, TaylorWork};
use crate::metrics::{Metric, QUADRATURE_STATES};
use crate::ph::{horner, PortHamiltonian};

/// How a piece is integrated.
#[derive(Debug, Clone, Copy)]
pub(super) enum PieceMethod {
    /// Taylor steps at this tolerance when both models give their series, DOP853 steps
    /// otherwise.
    Exact { tolerance: f64 },
    /// DOP853 at this tolerance.
    Dop853 { tolerance: f64 },
    /// Equal RK4 steps no longer than this.
    Rk4 { max_step: f64 },
}

/// Integrates y from t0 towards t1 with ŷ1 (and ŷ2, when the actuation is networked)
/// held, pushing every accepted step onto `steps` when it is given (for the trace's
/// rows). With `samples`, t1 is the next arrival (or the end) and the samples before it
/// are taken on the way; the piece ends early at an arrival one of them causes.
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
    pub taylor: &'a mut TaylorWork,
    pub rk4: &'a mut OdeWork,
    pub steps: Option<&'a mut Vec<(f64, Vec<f64>)>>,
    /// Where DOP853 and the Taylor steps write each accepted step's interpolant (their
    /// steps are too long for a cubic through the step ends to be accurate).
    pub dense: Option<&'a mut Vec<Interpolant>>,
    /// The samples inside the piece, when its steps may span sampling instants.
    pub samples: Option<&'a mut dyn InnerSamples>,
}

/// The states between the ends of one accepted step.
#[derive(Debug, Clone)]
pub(super) enum Interpolant {
    /// DOP853's continuous extension: y(t0), then the seven coefficient vectors.
    Dop853 {
        t0: f64,
        h: f64,
        coefficients: Vec<f64>,
    },
    /// The step's Taylor polynomial, state after state, `degree + 1` coefficients each.
    Taylor {
        t0: f64,
        degree: usize,
        coefficients: Vec<f64>,
    },
}

impl Interpolant {
    /// ξ(t) into `xi` (`y` is room for the whole state, which DOP853's interpolant fills).
    pub fn states_at(&self, t: f64, y: &mut [f64], xi: &mut [f64]) {
        match self {
            Interpolant::Dop853 {
                t0,
                h,
                coefficients,
            } => {
                DenseStep::from_coefficients(*t0, *h, coefficients).eval(t, y);
                xi.copy_from_slice(&y[..xi.len()]);
            }
            Interpolant::Taylor {
                t0,
                degree,
                coefficients,
            } => {
                for (i, x) in xi.iter_mut().enumerate() {
                    *x = horner(&coefficients[i * (degree + 1)..][..=*degree], t - t0);
                }
            }
        }
    }
}

impl LoopVisitor for Piece<'_> {
    /// The time reached.
    type Output = Result<f64, OdeError>;

    fn visit<P: PortHamiltonian, C: PortHamiltonian>(
        self,
        mut rhs: LoopRhs<'_, P, C>,
    ) -> Result<f64, OdeError> {
        let (y_hat, y2_hat) = (self.y_hat, self.y2_hat);
        let reads = rhs.reads();
        debug_assert_eq!(reads + QUADRATURE_STATES, self.y.len());
        let mut steps = self.steps;
        let mut dense_steps = self.dense;
        let recording = dense_steps.is_some();
        let y = self.y;
        let mut samples = self.samples;
        let (mut t0, mut t1) = (self.t0, self.t1);
        if let PieceMethod::Exact { tolerance } = self.method {
            if rhs.plant().has_taylor_form() && rhs.controller().has_taylor_form() {
                let attempt = {
                    let mut observe_any = recorder(&mut steps, &mut dense_steps);
                    let observe = |t: f64, y: &[f64], step: &TaylorStep<'_>| {
                        let dense = recording.then(|| Interpolant::Taylor {
                            t0: step.t0,
                            degree: step.degree,
                            coefficients: step.coefficients(),
                        });
                        observe_any(t, y, dense)
                    };
                    let (w, inner) = (&mut *self.taylor, samples.as_deref_mut());
                    taylor_for(&rhs, t0, t1, y, y_hat, y2_hat, tolerance, w, observe, inner)
                };
                match attempt {
                    Ok(reached) => return Ok(reached),
                    // (The one error the Taylor steps give.) A series that is not finite
                    // (a √, log or aᵇ at 0 on an expression model, or a blow-up), needs
                    // too many steps, or keeps stopping short of a √/log argument's
                    // zero: the rest of the piece (up to the next sample, or an arrival
                    // that a sample the steps took causes before it) in DOP853 steps,
                    // which either manage or say where they failed. Every step before
                    // it was taken and kept.
                    Err(OdeError::StepUnderflow { t }) => {
                        self.taylor.fallbacks += 1;
                        t0 = t;
                        if let Some(s) = samples.as_ref() {
                            for bound in [s.next(), s.next_arrival()].into_iter().flatten() {
                                t1 = t1.min(bound);
                            }
                        }
                        if t1 <= t0 {
                            return Ok(t0);
                        }
                    }
                }
            }
        }
        let mut observe_any = recorder(&mut steps, &mut dense_steps);
        // A piece taken again from where its Taylor steps stopped starts a new ODE for
        // DOP853's first stage.
        let same_rhs = self.same_rhs && t0 == self.t0;
        let tolerance = match self.method {
            PieceMethod::Exact { tolerance } => tolerance,
            PieceMethod::Dop853 { tolerance } => tolerance,
            PieceMethod::Rk4 { max_step } => {
                let mut f = |t: f64, y: &[f64], dy: &mut [f64]| rhs.eval(t, y, y_hat, y2_hat, dy);
                let observe = |t: f64, y: &[f64]| observe_any(t, y, None);
                rk4_piece(&mut f, t0, t1, y, max_step, self.rk4, observe);
                return Ok(t1);
            }
        };
        let observe = |t: f64, y: &[f64], dense: Option<&DenseStep>| {
            observe_any(
                t,
                y,
                dense.map(|d| Interpolant::Dop853 {
                    t0: d.t0,
                    h: d.h,
                    coefficients: d.coefficients().to_vec(),
                }),
            )
        };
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
                            &mut f, t0, t1, y, tolerance,
                            same_rhs, self.dop, observe,
                        ).map(|()| t1);
                    })*
                    _ => {}
                }
            };
        }
        by_dimensions!((1, 1, 1)(2, 1, 1)(4, 1, 1));
        let mut f = |t: f64, y: &[f64], dy: &mut [f64]| rhs.eval(t, y, y_hat, y2_hat, dy);
        macro_rules! by_dimension {
            ($($n:literal)*) => {
                match y.len() {
                    // The quadratures are the last components: a constant
                    // number read, so that the stage loops unroll.
                    $($n => dop853_piece_in(
                        Fixed::<$n>, $n - QUADRATURE_STATES, &mut f, t0, t1, y, tolerance,
                        same_rhs, self.dop, observe,
                    ),)*
                    n => dop853_piece_in(
                        Dynamic(n), reads, &mut f, t0, t1, y, tolerance,
                        same_rhs, self.dop, observe,
                    ),
                }
                .map(|()| t1)
            };
        }
        // Σ1 and Σ2 of one to four states each, and the three quadratures.
        by_dimension!(5 6 7 8 9 10 11)
    }
}

/// Records each accepted step's end (and interpolant) where the caller asked for them.
fn recorder<'b, 'v>(
    steps: &'b mut Option<&'v mut Vec<(f64, Vec<f64>)>>,
    dense: &'b mut Option<&'v mut Vec<Interpolant>>,
) -> impl FnMut(f64, &[f64], Option<Interpolant>) + use<'b, 'v> {
    move |t: f64, y: &[f64], d: Option<Interpolant>| {
        if let Some(s) = steps.as_mut() {
            s.push((t, y.to_vec()));
        }
        if let (Some(s), Some(d)) = (dense.as_mut(), d) {
            s.push(d);
        }
    }
}

/// The Taylor steps of a piece of the loop `rhs`, with the dimensions people run most
/// known at compile time (as for DOP853).
#[allow(clippy::too_many_arguments)]
fn taylor_for<P: PortHamiltonian, C: PortHamiltonian>(
    rhs: &LoopRhs<'_, P, C>,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    y_hat: &[f64],
    y2_hat: Option<&[f64]>,
    tolerance: f64,
    w: &mut TaylorWork,
    observe: impl FnMut(f64, &[f64], &TaylorStep<'_>),
    samples: Option<&mut (impl InnerSamples + ?Sized)>,
) -> Result<f64, OdeError> {
    let metric = rhs.metric();
    let lower = |bound: Option<f64>| bound.is_some_and(|b| b >= 0.0);
    let signal_nonnegative = *w.signal_nonnegative.get_or_insert_with(|| match metric {
        Metric::H1 => lower(rhs.plant().energy_lower_bound()),
        Metric::H => {
            lower(rhs.plant().energy_lower_bound()) && lower(rhs.controller().energy_lower_bound())
        }
        Metric::State(_) => false,
    });
    let lp = TaylorLoop {
        plant: rhs.plant(),
        controller: rhs.controller(),
        metric,
        signal_nonnegative,
        y_hat,
        y2_hat,
    };
    match rhs.dims() {
        (2, 1, 1) => {
            let dims = LoopDims(Fixed::<2>, Fixed::<1>, Fixed::<1>);
            taylor_piece(dims, &lp, t0, t1, y, tolerance, w, observe, samples)
        }
        (1, 1, 1) => {
            let dims = LoopDims(Fixed::<1>, Fixed::<1>, Fixed::<1>);
            taylor_piece(dims, &lp, t0, t1, y, tolerance, w, observe, samples)
        }
        (n1, n2, m) => {
            let dims = LoopDims(Dynamic(n1), Dynamic(n2), Dynamic(m));
            taylor_piece(dims, &lp, t0, t1, y, tolerance, w, observe, samples)
        }
    }
}
