//! The damped normalised pendulum Σ1 of the paper's Section IV:
//! x = (q, p), H = p²/2 + 1 − cos q, J = [[0,1],[−1,0]], R = diag(0, ζ), G = [0; 1].

use super::{
    square_coefficient, ConstantStructure, HessianBounds, Jets, PortHamiltonian, Series, StateBox,
    StateLabel, StructureError, MAX_DEGREE, RECIPROCALS,
};
use nalgebra::{dmatrix, DMatrix};

/// The damped normalised pendulum, state x = (q, p).
#[derive(Debug, Clone, PartialEq)]
pub struct Pendulum {
    zeta: f64,
}

impl Pendulum {
    /// A pendulum with damping ζ ≥ 0.
    pub fn new(zeta: f64) -> Result<Self, StructureError> {
        if !zeta.is_finite() || zeta < 0.0 {
            return Err(StructureError::Parameter {
                name: "zeta",
                requirement: "finite and ≥ 0",
                value: zeta,
            });
        }
        Ok(Self { zeta })
    }

    /// The damping ζ.
    pub fn zeta(&self) -> f64 {
        self.zeta
    }
}

/// The range of cos over [lo, hi].
fn cos_range(lo: f64, hi: f64) -> (f64, f64) {
    use std::f64::consts::PI;
    if hi - lo >= 2.0 * PI {
        return (-1.0, 1.0);
    }
    let (a, b) = (lo.cos(), hi.cos());
    let (mut min, mut max) = (a.min(b), a.max(b));
    // Interior extrema: cos = 1 at 2kπ, cos = −1 at (2k+1)π.
    let k0 = (lo / PI).ceil() as i64;
    let k1 = (hi / PI).floor() as i64;
    for k in k0..=k1 {
        if k.rem_euclid(2) == 0 {
            max = 1.0;
        } else {
            min = -1.0;
        }
    }
    (min, max)
}

impl PortHamiltonian for Pendulum {
    fn state_dim(&self) -> usize {
        2
    }
    fn port_dim(&self) -> usize {
        1
    }
    fn name(&self) -> &'static str {
        "pendulum"
    }
    fn hamiltonian(&self, x: &[f64]) -> f64 {
        0.5 * x[1] * x[1] + (1.0 - crate::trig::cos(x[0]))
    }
    fn gradient(&self, x: &[f64], out: &mut [f64]) {
        out[0] = crate::trig::sin(x[0]);
        out[1] = x[1];
    }
    fn hessian(&self, x: &[f64]) -> DMatrix<f64> {
        dmatrix![crate::trig::cos(x[0]), 0.0; 0.0, 1.0]
    }
    fn structure(&self, _x: &[f64]) -> DMatrix<f64> {
        dmatrix![0.0, 1.0; -1.0, 0.0]
    }
    fn dissipation(&self, _x: &[f64]) -> DMatrix<f64> {
        dmatrix![0.0, 0.0; 0.0, self.zeta]
    }
    fn input_matrix(&self, _x: &[f64]) -> DMatrix<f64> {
        dmatrix![0.0; 1.0]
    }
    fn constant_structure(&self) -> Option<ConstantStructure> {
        Some(ConstantStructure {
            j: self.structure(&[0.0, 0.0]),
            r: self.dissipation(&[0.0, 0.0]),
            g: self.input_matrix(&[0.0, 0.0]),
        })
    }
    /// H1 = p²/2 + 1 − cos q is periodic in q: ∇H1 = (sin q, p) vanishes at every
    /// q = kπ, p = 0 (the upright position q = π included), and H1 is bounded in q.
    fn energy_shape(&self) -> super::EnergyShape {
        super::EnergyShape::CriticalSet("q = kπ (k ∈ ℤ, the upright q = π included), p = 0".into())
    }
    /// cos q over the box's q interval (the rest of the Hessian is constant).
    fn hessian_bounds_in(&self, b: &StateBox) -> HessianBounds {
        let Some((lo, hi)) = b.0.first().copied().flatten() else {
            return self.hessian_bounds();
        };
        let (lo_c, hi_c) = cos_range(lo, hi);
        HessianBounds {
            lower: dmatrix![lo_c, 0.0; 0.0, 1.0],
            upper: dmatrix![hi_c, 0.0; 0.0, 1.0],
        }
    }
    /// {H1 ≤ c} around 0 stays in |q| < a for c ≤ 1 − cos a (a ≤ π) and in |p| < b for
    /// c ≤ b²/2.
    fn level_inside(&self, b: &StateBox) -> Option<f64> {
        let mut c = f64::INFINITY;
        if let Some((lo, hi)) = b.0.first().copied().flatten() {
            let a = (-lo).min(hi);
            if a <= 0.0 {
                return Some(0.0);
            }
            c = c.min(if a >= std::f64::consts::PI {
                2.0
            } else {
                1.0 - a.cos()
            });
        } else {
            // No bound on q: the component around 0 must not reach over the top (H1 = 2).
            c = c.min(2.0);
        }
        if let Some((lo, hi)) = b.0.get(1).copied().flatten() {
            let m = (-lo).min(hi).max(0.0);
            c = c.min(0.5 * m * m);
        }
        Some(c)
    }
    /// H1 = p²/2 + 1 − cos q ≥ 0.
    fn energy_lower_bound(&self) -> Option<f64> {
        Some(0.0)
    }
    /// sin q = 0 only at q = kπ: a box inside |q| < π holds no other equilibrium.
    fn only_equilibrium_in(&self, b: &StateBox) -> bool {
        use std::f64::consts::PI;
        b.0.first()
            .copied()
            .flatten()
            .is_some_and(|(lo, hi)| lo > -PI && hi < PI)
    }
    fn region_axis(&self) -> Option<(usize, f64)> {
        Some((0, std::f64::consts::PI))
    }
    /// cos q ∈ [−1, 1]; the rest of the Hessian is constant.
    fn hessian_bounds(&self) -> HessianBounds {
        HessianBounds {
            lower: dmatrix![-1.0, 0.0; 0.0, 1.0],
            upper: dmatrix![1.0, 0.0; 0.0, 1.0],
        }
    }
    fn state_labels(&self) -> Option<Vec<StateLabel>> {
        Some(vec![
            StateLabel {
                name: "q".into(),
                title: "Pendulum position q".into(),
                unit: "rad".into(),
            },
            StateLabel {
                name: "p".into(),
                title: "Pendulum velocity p".into(),
                unit: "rad/s".into(),
            },
        ])
    }
    fn output_unit(&self) -> &str {
        "rad/s"
    }
    fn energy_unit(&self) -> &str {
        "J, normalised"
    }
    /// q̇ = p, ṗ = −sin q − ζp + u (the hot path of every simulation).
    fn dynamics(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = -crate::trig::sin(x[0]) - self.zeta * x[1] + u[0];
    }
    #[inline(always)]
    fn dynamics_and_energy(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> f64 {
        let (sin, cos) = crate::trig::sin_cos(x[0]);
        dx[0] = x[1];
        dx[1] = -sin - self.zeta * x[1] + u[0];
        0.5 * x[1] * x[1] + (1.0 - cos)
    }
    fn output(&self, x: &[f64], y: &mut [f64]) {
        y[0] = x[1];
    }
    fn has_taylor_form(&self) -> bool {
        true
    }
    /// q̇ = p, ṗ = −sin q − ζp + u, H = p²/2 + 1 − cos q, with sin q and cos q by their
    /// recurrence (own series: sin q, cos q).
    #[inline(always)]
    fn taylor_coefficient(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        own: &mut Jets,
        dx: &mut [f64],
    ) -> f64 {
        let ([q, p, ..], [u, ..], [dq, dp, ..]) = (x, u, dx) else {
            panic!("the pendulum has two states and one input");
        };
        if k == 0 {
            own.ensure(2);
        }
        let [sin, cos] = own.first_mut::<2>();
        let (sin_k, cos_k) = if k == 0 {
            crate::trig::sin_cos(q[0])
        } else {
            // (sin q)' = p cos q and (cos q)' = −p sin q, as q̇ = p: k·sₖ = Σⱼ pⱼ c_{k−1−j}
            // — the general recurrence's j·qⱼ is p_{j−1} here, without its products.
            // Summed from the oldest coefficients to the newest (c_{k−1}, s_{k−1}, of the
            // order just before), so that the sums need not wait for it until their
            // last term.
            assert!(k <= MAX_DEGREE, "degree {k} above {MAX_DEGREE}");
            let (mut to_sin, mut to_cos) = (0.0, 0.0);
            for j in (0..k).rev() {
                to_sin += p[j] * cos[k - 1 - j];
                to_cos += p[j] * sin[k - 1 - j];
            }
            (to_sin * RECIPROCALS[k], -to_cos * RECIPROCALS[k])
        };
        sin[k] = sin_k;
        cos[k] = cos_k;
        *dq = p[k];
        *dp = -sin_k - self.zeta * p[k] + u[k];
        let kinetic = 0.5 * square_coefficient(p, k);
        if k == 0 {
            kinetic + (1.0 - cos_k)
        } else {
            kinetic - cos_k
        }
    }
    #[inline(always)]
    fn taylor_output(&self, k: usize, x: &[Series], _own: &mut Jets, y: &mut [f64]) {
        y[0] = x[1][k];
    }
}

#[cfg(test)]
mod tests {
    use super::super::power_balance;
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn negative_damping_is_rejected() {
        assert!(Pendulum::new(-0.1).is_err());
        assert!(Pendulum::new(f64::NAN).is_err());
    }

    #[test]
    fn hessian_stays_inside_its_bounds() {
        let p = Pendulum::new(0.1).unwrap();
        let b = p.hessian_bounds();
        for k in 0..100 {
            let q = -10.0 + 0.2 * k as f64;
            let h = p.hessian(&[q, 0.3]);
            for i in 0..2 {
                for j in 0..2 {
                    assert!(b.lower[(i, j)] <= h[(i, j)] && h[(i, j)] <= b.upper[(i, j)]);
                }
            }
        }
    }

    proptest! {
        #[test]
        fn power_balance_holds(q in -10.0..10.0f64, p in -10.0..10.0f64, u in -10.0..10.0f64, zeta in 0.0..2.0f64) {
            let sys = Pendulum::new(zeta).unwrap();
            let (res, scale) = power_balance::residual(&sys, &[q, p], &[u]);
            prop_assert!(res.abs() <= 1e-12 * scale);
        }

        #[test]
        fn fast_dynamics_match_the_matrix_form(q in -10.0..10.0f64, p in -10.0..10.0f64, u in -10.0..10.0f64) {
            let sys = Pendulum::new(0.3).unwrap();
            let mut fast = [0.0; 2];
            sys.dynamics(&[q, p], &[u], &mut fast);
            let lin = matrix_form_dynamics(&sys, &[q, p], &[u]);
            prop_assert!((fast[0] - lin[0]).abs() < 1e-12 && (fast[1] - lin[1]).abs() < 1e-12);
        }
    }

    use super::super::matrix_form_dynamics;
}
