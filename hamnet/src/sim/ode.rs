//! The classical RK4 integrator on flat slices (the grid's steps and the `rk4`
//! cross-check; `exact` integrates with [`super::dop853`]). No allocation per step: the caller
//! owns the work buffers, because these run millions of times in a table run.

/// Work buffers of the RK4 integrator for states of dimension `n`.
#[derive(Debug, Clone)]
pub struct OdeWork {
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
    /// Steps taken, for statistics.
    pub steps: u64,
}

impl OdeWork {
    /// Zeroed buffers for states of dimension `n`.
    pub fn new(n: usize) -> Self {
        Self {
            k: std::array::from_fn(|_| vec![0.0; n]),
            tmp: vec![0.0; n],
            steps: 0,
        }
    }
}

/// One classical RK4 step of size `dt` from (t, y), in place.
///
/// States of up to 8 values are stepped on stack arrays of their exact length: with the
/// length known at compile time the loops unroll, the bounds checks go and the model's
/// own match on its dimensions folds away (measured: the 1-state controller's step took
/// ~160 ns per tick in a lock-step process, most of it loop and bounds overhead). The
/// arithmetic is the same, value by value, as for any other length: the results are the
/// same bits.
#[inline]
pub fn rk4_step<F>(f: &mut F, t: f64, y: &mut [f64], dt: f64, w: &mut OdeWork)
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    match y.len() {
        1 => rk4_step_fixed::<1, F>(f, t, y, dt),
        2 => rk4_step_fixed::<2, F>(f, t, y, dt),
        3 => rk4_step_fixed::<3, F>(f, t, y, dt),
        4 => rk4_step_fixed::<4, F>(f, t, y, dt),
        5 => rk4_step_fixed::<5, F>(f, t, y, dt),
        6 => rk4_step_fixed::<6, F>(f, t, y, dt),
        7 => rk4_step_fixed::<7, F>(f, t, y, dt),
        8 => rk4_step_fixed::<8, F>(f, t, y, dt),
        _ => rk4_step_dynamic(f, t, y, dt, w),
    }
    w.steps += 1;
}

#[inline(always)]
fn rk4_step_fixed<const N: usize, F>(f: &mut F, t: f64, y: &mut [f64], dt: f64)
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let y: &mut [f64; N] = y.try_into().expect("the length was matched");
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) =
        ([0.0; N], [0.0; N], [0.0; N], [0.0; N], [0.0; N]);
    f(t, &y[..], &mut k1);
    for i in 0..N {
        tmp[i] = y[i] + 0.5 * dt * k1[i];
    }
    f(t + 0.5 * dt, &tmp, &mut k2);
    for i in 0..N {
        tmp[i] = y[i] + 0.5 * dt * k2[i];
    }
    f(t + 0.5 * dt, &tmp, &mut k3);
    for i in 0..N {
        tmp[i] = y[i] + dt * k3[i];
    }
    f(t + dt, &tmp, &mut k4);
    for i in 0..N {
        y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

fn rk4_step_dynamic<F>(f: &mut F, t: f64, y: &mut [f64], dt: f64, w: &mut OdeWork)
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let n = y.len();
    let [k1, k2, k3, k4] = &mut w.k;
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

/// A test problem both integrators are checked on.
#[cfg(test)]
pub(super) mod decay_problem {
    /// ẏ = −y with quadratures of s = y: ∫y², ∫|y|, ∫t|y| have closed forms.
    pub fn decay(t: f64, y: &[f64], dy: &mut [f64]) {
        dy[0] = -y[0];
        crate::metrics::quadrature_rates(t, y[0], &mut dy[1..]);
    }

    /// The solution of [`decay`] from (1, 0, 0, 0) at t.
    pub fn exact(t: f64) -> [f64; 4] {
        let e = (-t).exp();
        [e, (1.0 - e * e) / 2.0, 1.0 - e, 1.0 - (1.0 + t) * e]
    }
}

#[cfg(test)]
mod tests {
    use super::decay_problem::{decay, exact};
    use super::*;

    fn coupled(t: f64, y: &[f64], dy: &mut [f64]) {
        for i in 0..y.len() {
            dy[i] = -(i as f64 + 1.0) * y[i] + y[(i + 1) % y.len()].sin() + t;
        }
    }

    #[test]
    fn a_state_stepped_on_stack_arrays_gets_the_bits_of_the_general_step() {
        for n in 1..=9 {
            let y0: Vec<f64> = (0..n).map(|i| 0.3 + i as f64 * 0.7).collect();
            let (mut a, mut b) = (y0.clone(), y0.clone());
            let mut w = OdeWork::new(n);
            for k in 0..100 {
                let t = k as f64 * 1e-3;
                rk4_step(&mut coupled, t, &mut a, 1e-3, &mut w);
                rk4_step_dynamic(&mut coupled, t, &mut b, 1e-3, &mut w);
            }
            assert!(
                a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
                "n {n}: {a:?} vs {b:?}"
            );
        }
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
}
