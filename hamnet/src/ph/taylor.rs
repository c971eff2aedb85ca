//! Truncated Taylor series along a trajectory, the data of the exact integrator's Taylor
//! steps: a model that implements [`PortHamiltonian::taylor_coefficient`] computes
//! coefficient k of ẋ and of H from coefficients 0..=k of x and u (automatic
//! differentiation in Taylor mode, one order at a time). States and inputs are slices of
//! [`Series`]; a model's own intermediate series (sin q, …) live in a [`Jets`].
//!
//! [`PortHamiltonian::taylor_coefficient`]: super::PortHamiltonian::taylor_coefficient

/// Highest degree a series holds. Why 32: at tolerance 1e-10 a step takes degree 16 at
/// most (the integrator's cap is −ln(tol)/2 + 4), at 1e-15 22; the rest is room.
pub const MAX_DEGREE: usize = 32;

/// Coefficients per series (degrees 0..=[`MAX_DEGREE`]).
pub const COEFFICIENTS: usize = MAX_DEGREE + 1;

/// One truncated series: coefficient k of τᵏ at index k.
pub type Series = [f64; COEFFICIENTS];

/// A model's own truncated Taylor series in τ = t − t0 (sin q, an energy tape's
/// registers, …): element k of a [`Series`] is the coefficient of τᵏ.
#[derive(Debug, Clone, PartialEq)]
pub struct Jets {
    data: Vec<Series>,
    /// An order the model computed in [`PortHamiltonian::taylor_output`] for the
    /// [`PortHamiltonian::taylor_coefficient`] call of the same order that follows it.
    ///
    /// [`PortHamiltonian::taylor_output`]: super::PortHamiltonian::taylor_output
    /// [`PortHamiltonian::taylor_coefficient`]: super::PortHamiltonian::taylor_coefficient
    ahead: Option<usize>,
}

impl Jets {
    /// `n` series, every coefficient 0.
    pub fn zeros(n: usize) -> Self {
        Self {
            data: vec![[0.0; COEFFICIENTS]; n],
            ahead: None,
        }
    }

    /// The first `K` series, to write (a model's own series, after [`Jets::ensure`]).
    #[inline(always)]
    pub fn first_mut<const K: usize>(&mut self) -> &mut [Series; K] {
        (&mut self.data[..K]).try_into().expect("K series")
    }

    /// The series.
    #[inline(always)]
    pub fn as_slice(&self) -> &[Series] {
        &self.data
    }

    /// The series, to write.
    #[inline(always)]
    pub fn as_mut_slice(&mut self) -> &mut [Series] {
        &mut self.data
    }

    /// Notes that order `k` of the series is computed ahead (by a model's output, for its
    /// dynamics at the same order).
    pub(super) fn set_ahead(&mut self, k: usize) {
        self.ahead = Some(k);
    }

    /// Whether order `k` was computed ahead, forgetting it.
    pub(super) fn take_ahead(&mut self, k: usize) -> bool {
        self.ahead.take() == Some(k)
    }

    /// Makes room for at least `n` series (a model's own intermediate series).
    pub fn ensure(&mut self, n: usize) {
        if self.data.len() < n {
            self.data.resize(n, [0.0; COEFFICIENTS]);
        }
    }
}

/// 1/k for k < [`COEFFICIENTS`] + 2 (1/0 unused): the recurrences divide by k at every
/// order, the antiderivatives by k + 1 and k + 2 — a table instead of a division (whose
/// latency is on every order's critical path).
pub const RECIPROCALS: [f64; COEFFICIENTS + 2] = {
    let mut r = [0.0; COEFFICIENTS + 2];
    let mut k = 1;
    while k < r.len() {
        r[k] = 1.0 / k as f64;
        k += 1;
    }
    r
};

/// Σ cⱼ τʲ (Horner).
#[inline]
pub fn horner(c: &[f64], tau: f64) -> f64 {
    let mut acc = 0.0;
    for v in c.iter().rev() {
        acc = acc * tau + v;
    }
    acc
}

/// Σ cⱼ τʲ as two Horner chains in τ², the even and the odd terms, joined at the end:
/// half the latency of [`horner`]'s one chain. Why: a Taylor step's samples and its end
/// state wait on this sum (the trigger's decision, the next step's scale).
#[inline]
pub fn horner_even_odd(c: &[f64], tau: f64) -> f64 {
    let tau2 = tau * tau;
    let paired = c.len() & !1;
    let (mut even, mut odd) = (c.get(paired).copied().unwrap_or(0.0), 0.0);
    for pair in c[..paired].chunks_exact(2).rev() {
        even = even * tau2 + pair[0];
        odd = odd * tau2 + pair[1];
    }
    even + tau * odd
}
/// Coefficient k of the product of two series: Σ_{j=0..=k} aⱼ b_{k−j}.
#[inline(always)]
pub fn product_coefficient(a: &Series, b: &Series, k: usize) -> f64 {
    assert!(k <= MAX_DEGREE, "degree {k} above {MAX_DEGREE}");
    let mut acc = 0.0;
    for j in 0..=k {
        acc += a[j] * b[k - j];
    }
    acc
}

/// Coefficient k of the square of a series: Σ_{j=0..=k} aⱼ a_{k−j}, as a half sum (each
/// pair once, doubled).
#[inline(always)]
pub fn square_coefficient(a: &Series, k: usize) -> f64 {
    assert!(k <= MAX_DEGREE, "degree {k} above {MAX_DEGREE}");
    let n = k.div_ceil(2);
    let mut acc = 0.0;
    for (low, high) in a[..n].iter().zip(a[k + 1 - n..=k].iter().rev()) {
        acc += low * high;
    }
    if k % 2 == 0 {
        2.0 * acc + a[k / 2] * a[k / 2]
    } else {
        2.0 * acc
    }
}

/// (Σ_{j=1..=k} j aⱼ g_{k−j}, Σ_{j=1..=k} j aⱼ f_{k−j}) / k: the recurrence of a pair with
/// f' = g a', g' = ±f a' (sin/cos, sinh/cosh).
#[inline(always)]
fn pair_sums(a: &Series, f: &Series, g: &Series, k: usize) -> (f64, f64) {
    debug_assert!(k >= 1);
    assert!(k <= MAX_DEGREE, "degree {k} above {MAX_DEGREE}");
    let (mut to_f, mut to_g) = (0.0, 0.0);
    for j in 1..=k {
        let w = j as f64 * a[j];
        to_f += w * g[k - j];
        to_g += w * f[k - j];
    }
    let inv = RECIPROCALS[k];
    (to_f * inv, to_g * inv)
}

/// Coefficient k ≥ 1 of (sin q, cos q) from coefficients 1..=k of q and 0..k of sin and
/// cos: sₖ = (1/k) Σ j qⱼ c_{k−j}, cₖ = −(1/k) Σ j qⱼ s_{k−j} (s' = c q', c' = −s q').
/// (Index loops over the fixed-size series: their bounds checks fold away, where the
/// reversed zips of slices cost more than the products.)
#[inline(always)]
pub fn sin_cos_coefficient(q: &Series, sin: &Series, cos: &Series, k: usize) -> (f64, f64) {
    let (s, c) = pair_sums(q, sin, cos, k);
    (s, -c)
}

/// Coefficient k ≥ 1 of (sinh a, cosh a): the same sums with cosh' = sinh a'.
#[inline(always)]
pub fn sinh_cosh_coefficient(a: &Series, sinh: &Series, cosh: &Series, k: usize) -> (f64, f64) {
    pair_sums(a, sinh, cosh, k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn series(c: &[f64]) -> Series {
        let mut s = [0.0; COEFFICIENTS];
        s[..c.len()].copy_from_slice(c);
        s
    }

    #[test]
    fn the_product_coefficient_is_the_cauchy_product() {
        // (1 + 2τ)(3 + τ + τ²) = 3 + 7τ + 3τ² + 2τ³
        let (a, b) = (series(&[1.0, 2.0]), series(&[3.0, 1.0, 1.0]));
        let c: Vec<f64> = (0..5).map(|k| product_coefficient(&a, &b, k)).collect();
        assert_eq!(c, vec![3.0, 7.0, 3.0, 2.0, 0.0]);
    }

    proptest! {
        /// The half sum is the full Cauchy product of a series with itself.
        #[test]
        fn the_square_coefficient_is_the_product_with_itself(c in proptest::collection::vec(-3.0..3.0f64, 1..20)) {
            let a = series(&c);
            for k in 0..c.len() {
                let full = product_coefficient(&a, &a, k);
                prop_assert!((square_coefficient(&a, k) - full).abs() <= 1e-12 * (1.0 + full.abs()));
            }
        }

        /// The two chains sum what the one chain sums, to round-off.
        #[test]
        fn the_even_odd_sum_is_the_horner_sum(c in proptest::collection::vec(-3.0..3.0f64, 0..30), tau in -1.5..1.5f64) {
            let size: f64 = c.iter().enumerate().map(|(j, v)| v.abs() * tau.abs().powi(j as i32)).sum();
            prop_assert!((horner_even_odd(&c, tau) - horner(&c, tau)).abs() <= 1e-14 * (1.0 + size));
        }

        /// sin and cos of q(τ) = q0 + q1 τ are sin(q0 + q1 τ), cos(q0 + q1 τ): their
        /// series, summed at small τ, are those functions.
        #[test]
        fn the_sin_cos_recurrence_sums_to_sin_and_cos(q0 in -4.0..4.0f64, q1 in -2.0..2.0f64, tau in -0.3..0.3f64) {
            let q = series(&[q0, q1]);
            let (mut s, mut c) = ([0.0; COEFFICIENTS], [0.0; COEFFICIENTS]);
            (s[0], c[0]) = q0.sin_cos();
            for k in 1..=24 {
                (s[k], c[k]) = sin_cos_coefficient(&q, &s, &c, k);
            }
            let x = q0 + q1 * tau;
            prop_assert!((horner(&s[..=24], tau) - x.sin()).abs() < 1e-13);
            prop_assert!((horner(&c[..=24], tau) - x.cos()).abs() < 1e-13);
        }
    }
}
