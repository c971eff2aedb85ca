//! Explicit Runge–Kutta integrators on flat slices. No allocation per step: the caller
//! owns the work buffers, because these run millions of times in a table run.

/// Work buffers of an integrator for states of dimension `n`.
#[derive(Debug, Clone)]
pub struct OdeWork {
    k: [Vec<f64>; 7],
    tmp: Vec<f64>,
    y_new: Vec<f64>,
    /// Step size the adaptive integrator will try next (kept across pieces).
    pub next_step: f64,
    /// Accepted and rejected steps (adaptive) or steps (fixed), for statistics.
    pub steps: u64,
    /// Steps the adaptive integrator rejected (error above tolerance) and retried smaller.
    pub rejected: u64,
}

impl OdeWork {
    /// Zeroed buffers for states of dimension `n`.
    pub fn new(n: usize) -> Self {
        Self {
            k: std::array::from_fn(|_| vec![0.0; n]),
            tmp: vec![0.0; n],
            y_new: vec![0.0; n],
            next_step: 0.0,
            steps: 0,
            rejected: 0,
        }
    }
}

/// One classical RK4 step of size `dt` from (t, y), in place.
pub fn rk4_step<F>(f: &mut F, t: f64, y: &mut [f64], dt: f64, w: &mut OdeWork)
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let n = y.len();
    let [k1, k2, k3, k4, ..] = &mut w.k;
    f(t, y, k1);
    for i in 0..n {
        w.tmp[i] = y[i] + 0.5 * dt * k1[i];
    }
    f(t + 0.5 * dt, &w.tmp, k2);
    for i in 0..n {
        w.tmp[i] = y[i] + 0.5 * dt * k2[i];
    }
    f(t + 0.5 * dt, &w.tmp, k3);
    for i in 0..n {
        w.tmp[i] = y[i] + dt * k3[i];
    }
    f(t + dt, &w.tmp, k4);
    for i in 0..n {
        y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    w.steps += 1;
}

/// Integrates over [t0, t1] with equal RK4 steps no longer than `max_step`, calling
/// `observe(t, y)` after every step.
pub fn rk4_piece<F, O>(
    f: &mut F,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    max_step: f64,
    w: &mut OdeWork,
    mut observe: O,
) where
    F: FnMut(f64, &[f64], &mut [f64]),
    O: FnMut(f64, &[f64]),
{
    let len = t1 - t0;
    let n = ((len / max_step) - 1e-9).ceil().max(1.0) as u64;
    let dt = len / n as f64;
    for s in 0..n {
        let t = t0 + s as f64 * dt;
        rk4_step(f, t, y, dt, w);
        let te = if s + 1 == n {
            t1
        } else {
            t0 + (s + 1) as f64 * dt
        };
        observe(te, y);
    }
}

/// Why an adaptive integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OdeError {
    /// The step size shrank to round-off level without meeting the tolerance.
    #[error("step size underflow at t = {t}: the solution is not smooth or not finite there")]
    StepUnderflow {
        /// Time at which the step underflowed (s).
        t: f64,
    },
}

// Dormand–Prince 5(4) tableau (row 6 of A equals B5 and is not used separately).
const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// 5th-order weights (= last row of A: FSAL; B5[1] = B5[6] = 0).
const B5: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];
/// 4th-order weights.
const B4: [f64; 7] = [
    5179.0 / 57600.0,
    0.0,
    7571.0 / 16695.0,
    393.0 / 640.0,
    -92097.0 / 339200.0,
    187.0 / 2100.0,
    1.0 / 40.0,
];

/// Integrates over [t0, t1] with the adaptive Dormand–Prince 5(4) pair, mixed
/// absolute/relative tolerance `tol`, landing exactly on t1. The last stage of an
/// accepted step is the first stage of the next (FSAL): the right-hand side is constant
/// within a piece, so that holds until the piece ends.
pub fn dopri_piece<F, O>(
    f: &mut F,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    tol: f64,
    w: &mut OdeWork,
    mut observe: O,
) -> Result<(), OdeError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    O: FnMut(f64, &[f64]),
{
    let n = y.len();
    let mut t = t0;
    let mut dt = if w.next_step > 0.0 {
        w.next_step
    } else {
        (t1 - t0) * 0.1
    };
    let [k1, k2, k3, k4, k5, k6, k7] = &mut w.k;
    let tmp = &mut w.tmp;
    let y_new = &mut w.y_new;
    f(t, y, k1);
    while t < t1 {
        let last = t + dt >= t1 - 1e-14 * t1.abs().max(1.0);
        let h = if last { t1 - t } else { dt };
        for i in 0..n {
            tmp[i] = y[i] + h * A[1][0] * k1[i];
        }
        f(t + C[1] * h, tmp, k2);
        for i in 0..n {
            tmp[i] = y[i] + h * (A[2][0] * k1[i] + A[2][1] * k2[i]);
        }
        f(t + C[2] * h, tmp, k3);
        for i in 0..n {
            tmp[i] = y[i] + h * (A[3][0] * k1[i] + A[3][1] * k2[i] + A[3][2] * k3[i]);
        }
        f(t + C[3] * h, tmp, k4);
        for i in 0..n {
            tmp[i] =
                y[i] + h * (A[4][0] * k1[i] + A[4][1] * k2[i] + A[4][2] * k3[i] + A[4][3] * k4[i]);
        }
        f(t + C[4] * h, tmp, k5);
        for i in 0..n {
            tmp[i] = y[i]
                + h * (A[5][0] * k1[i]
                    + A[5][1] * k2[i]
                    + A[5][2] * k3[i]
                    + A[5][3] * k4[i]
                    + A[5][4] * k5[i]);
        }
        f(t + C[5] * h, tmp, k6);
        for i in 0..n {
            y_new[i] = y[i]
                + h * (B5[0] * k1[i]
                    + B5[2] * k3[i]
                    + B5[3] * k4[i]
                    + B5[4] * k5[i]
                    + B5[5] * k6[i]);
        }
        f(t + h, y_new, k7);
        let mut err = 0.0;
        for i in 0..n {
            let e = h
                * ((B5[0] - B4[0]) * k1[i]
                    + (B5[2] - B4[2]) * k3[i]
                    + (B5[3] - B4[3]) * k4[i]
                    + (B5[4] - B4[4]) * k5[i]
                    + (B5[5] - B4[5]) * k6[i]
                    - B4[6] * k7[i]);
            let scale = tol * (1.0 + y[i].abs().max(y_new[i].abs()));
            err += (e / scale) * (e / scale);
        }
        let err = (err / n as f64).sqrt();
        if err <= 1.0 && err.is_finite() {
            t = if last { t1 } else { t + h };
            y.copy_from_slice(y_new);
            std::mem::swap(k1, k7);
            w.steps += 1;
            observe(t, y);
            let grow = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if !last || h >= dt {
                dt = h * grow;
            }
        } else {
            w.rejected += 1;
            let shrink = if err.is_finite() {
                (0.9 * err.powf(-0.2)).clamp(0.1, 0.5)
            } else {
                0.1
            };
            dt = h * shrink;
            if dt < 1e-14 * t1.abs().max(1.0) {
                return Err(OdeError::StepUnderflow { t });
            }
        }
    }
    w.next_step = dt;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẏ = −y with quadratures of s = y: ∫y², ∫|y|, ∫t|y| have closed forms.
    fn decay(_t: f64, y: &[f64], dy: &mut [f64]) {
        dy[0] = -y[0];
        crate::metrics::quadrature_rates(_t, y[0], &mut dy[1..]);
    }

    fn exact(t: f64) -> [f64; 4] {
        let e = (-t).exp();
        [e, (1.0 - e * e) / 2.0, 1.0 - e, 1.0 - (1.0 + t) * e]
    }

    #[test]
    fn rk4_integrates_signals_with_known_integrals() {
        let mut y = [1.0, 0.0, 0.0, 0.0];
        let mut w = OdeWork::new(4);
        rk4_piece(&mut decay, 0.0, 3.0, &mut y, 1e-3, &mut w, |_, _| {});
        for (a, b) in y.iter().zip(exact(3.0)) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        assert_eq!(w.steps, 3000);
    }

    #[test]
    fn dopri_meets_its_tolerance_and_lands_on_the_end() {
        let mut y = [1.0, 0.0, 0.0, 0.0];
        let mut w = OdeWork::new(4);
        let mut last_t = 0.0;
        dopri_piece(&mut decay, 0.0, 3.0, &mut y, 1e-10, &mut w, |t, _| {
            last_t = t
        })
        .unwrap();
        assert_eq!(last_t, 3.0);
        for (a, b) in y.iter().zip(exact(3.0)) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }

    #[test]
    fn dopri_reports_a_blow_up_instead_of_hanging() {
        // ẏ = y², y(0) = 1 blows up at t = 1.
        let mut f = |_t: f64, y: &[f64], dy: &mut [f64]| dy[0] = y[0] * y[0];
        let mut y = [1.0];
        let mut w = OdeWork::new(1);
        let r = dopri_piece(&mut f, 0.0, 2.0, &mut y, 1e-8, &mut w, |_, _| {});
        assert!(matches!(r, Err(OdeError::StepUnderflow { t }) if t < 1.0 + 1e-6));
    }
}
