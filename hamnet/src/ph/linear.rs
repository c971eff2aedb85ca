//! Linear port-Hamiltonian systems: H = ½xᵀMx with constant J, R, G (the Corollary).
//! The paper's controller Σ2 is the scalar case J = 0, R = ζc, G = 1, M = K.

use super::{
    asymmetry, check_structure, min_eigenvalue, product_coefficient, square_coefficient, tol,
    ConstantStructure, HessianBounds, Jets, PortHamiltonian, Series, StructureError,
};
use nalgebra::DMatrix;

/// A validated linear pH system: H = ½xᵀMx, ẋ = (J − R)Mx + Gu, y = GᵀMx.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearPh {
    j: DMatrix<f64>,
    r: DMatrix<f64>,
    g: DMatrix<f64>,
    m: DMatrix<f64>,
    /// (J − R)M row-major, precomputed for the hot loop.
    drift: Vec<f64>,
    /// G row-major.
    g_rows: Vec<f64>,
    /// GᵀM row-major, precomputed for the output.
    out: Vec<f64>,
    /// One state and one port (the paper's controller): the entries, read by the Taylor
    /// steps' every order without testing the lengths of the vectors above.
    scalar: Option<Scalar>,
}

/// The entries of a one-state, one-port system: ẋ = drift·x + g·u, y = out·x, H = ½mx².
#[derive(Debug, Clone, Copy, PartialEq)]
struct Scalar {
    drift: f64,
    g: f64,
    out: f64,
    m: f64,
}

/// The entries row after row (nalgebra stores columns): one allocation, no transposed copy.
fn row_major(a: &DMatrix<f64>) -> Vec<f64> {
    let (rows, cols) = a.shape();
    let mut v = Vec::with_capacity(rows * cols);
    for i in 0..rows {
        v.extend(a.row(i).iter());
    }
    v
}

/// Σ aᵢbᵢ over equal lengths, as a plain loop: `zip().map().sum()` sets up an unrolled
/// reduction that costs more than the one or two products of a small system.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let b = &b[..a.len()];
    let mut acc = 0.0;
    for i in 0..a.len() {
        acc += a[i] * b[i];
    }
    acc
}

impl LinearPh {
    /// Validates the pH structure: J skew, R = Rᵀ ⪰ 0, M = Mᵀ ≻ 0, shapes consistent.
    pub fn new(
        j: DMatrix<f64>,
        r: DMatrix<f64>,
        g: DMatrix<f64>,
        m: DMatrix<f64>,
    ) -> Result<Self, StructureError> {
        let n = j.nrows();
        if m.nrows() != n || m.ncols() != n {
            return Err(StructureError::Shape {
                name: "M",
                rows: n,
                cols: n,
                got_rows: m.nrows(),
                got_cols: m.ncols(),
            });
        }
        if m.iter().any(|v| !v.is_finite()) {
            return Err(StructureError::NonFinite("M"));
        }
        check_structure(&j, &r, &g)?;
        let asym = asymmetry(&m, false);
        if asym > tol(&m) {
            return Err(StructureError::MNotSymmetric(asym));
        }
        let mmin = min_eigenvalue(&m);
        if mmin <= 0.0 {
            return Err(StructureError::MNotPd(mmin));
        }
        let drift = row_major(&((&j - &r) * &m));
        let out = row_major(&(g.transpose() * &m));
        let g_rows = row_major(&g);
        let scalar = (n == 1 && g.ncols() == 1).then(|| Scalar {
            drift: drift[0],
            g: g_rows[0],
            out: out[0],
            m: m[(0, 0)],
        });
        Ok(Self {
            j,
            r,
            g,
            m,
            drift,
            g_rows,
            out,
            scalar,
        })
    }

    /// The paper's controller Σ2: H2 = k/2·x², J = 0, R = ζc, G = 1.
    pub fn spring_damper(k: f64, zeta_c: f64) -> Result<Self, StructureError> {
        if !k.is_finite() || k <= 0.0 {
            return Err(StructureError::Parameter {
                name: "k",
                requirement: "finite and > 0",
                value: k,
            });
        }
        if !zeta_c.is_finite() || zeta_c < 0.0 {
            return Err(StructureError::Parameter {
                name: "zeta_c",
                requirement: "finite and ≥ 0",
                value: zeta_c,
            });
        }
        let one = |v: f64| DMatrix::from_element(1, 1, v);
        Self::new(one(0.0), one(zeta_c), one(1.0), one(k))
    }

    /// The energy matrix M of H = ½xᵀMx.
    pub fn m(&self) -> &DMatrix<f64> {
        &self.m
    }
}

impl PortHamiltonian for LinearPh {
    fn state_dim(&self) -> usize {
        self.m.nrows()
    }
    fn port_dim(&self) -> usize {
        self.g.ncols()
    }
    fn name(&self) -> &'static str {
        "linear"
    }
    fn hamiltonian(&self, x: &[f64]) -> f64 {
        let n = self.state_dim();
        let mut acc = 0.0;
        for i in 0..n {
            for k in 0..n {
                acc += x[i] * self.m[(i, k)] * x[k];
            }
        }
        0.5 * acc
    }
    fn gradient(&self, x: &[f64], out: &mut [f64]) {
        let n = self.state_dim();
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = (0..n).map(|k| self.m[(i, k)] * x[k]).sum();
        }
    }
    fn hessian(&self, _x: &[f64]) -> DMatrix<f64> {
        self.m.clone()
    }
    fn structure(&self, _x: &[f64]) -> DMatrix<f64> {
        self.j.clone()
    }
    fn dissipation(&self, _x: &[f64]) -> DMatrix<f64> {
        self.r.clone()
    }
    fn input_matrix(&self, _x: &[f64]) -> DMatrix<f64> {
        self.g.clone()
    }
    fn constant_structure(&self) -> Option<ConstantStructure> {
        Some(ConstantStructure {
            j: self.j.clone(),
            r: self.r.clone(),
            g: self.g.clone(),
        })
    }
    fn hessian_bounds(&self) -> HessianBounds {
        HessianBounds::constant(self.m.clone())
    }
    /// H = ½xᵀMx with M ≻ 0 (validated): radially unbounded, unique minimum at 0.
    fn energy_shape(&self) -> super::EnergyShape {
        super::EnergyShape::Proper
    }
    /// ½xᵀMx ≥ 0 (M ≻ 0).
    fn energy_lower_bound(&self) -> Option<f64> {
        Some(0.0)
    }
    /// ∇H = Mx vanishes only at 0 (M ≻ 0).
    fn only_equilibrium_in(&self, _b: &super::StateBox) -> bool {
        true
    }
    /// On {½xᵀMx ≤ c}, |x_i| ≤ sqrt(2c (M⁻¹)_ii): c_i = a_i² / (2 (M⁻¹)_ii) keeps state i
    /// within its half-width a_i.
    fn level_inside(&self, b: &super::StateBox) -> Option<f64> {
        let inv = self.m.clone().try_inverse()?;
        let mut c = f64::INFINITY;
        for (i, bound) in b.0.iter().enumerate() {
            if let Some((lo, hi)) = bound {
                let a = (-lo).min(*hi).max(0.0);
                c = c.min(a * a / (2.0 * inv[(i, i)]));
            }
        }
        Some(c)
    }
    #[inline(always)]
    fn dynamics(&self, x: &[f64], u: &[f64], dx: &mut [f64]) {
        let (d, g) = (&self.drift[..], &self.g_rows[..]);
        match (x.len(), u.len()) {
            (1, 1) => affine::<1, 1>(d, g, x, u, dx),
            (2, 1) => affine::<2, 1>(d, g, x, u, dx),
            (2, 2) => affine::<2, 2>(d, g, x, u, dx),
            (3, 1) => affine::<3, 1>(d, g, x, u, dx),
            (4, 1) => affine::<4, 1>(d, g, x, u, dx),
            (4, 2) => affine::<4, 2>(d, g, x, u, dx),
            (n, m) => {
                for (i, di) in dx.iter_mut().enumerate() {
                    *di = dot(&d[i * n..][..n], x) + dot(&g[i * m..][..m], u);
                }
            }
        }
    }
    #[inline(always)]
    fn output(&self, x: &[f64], y: &mut [f64]) {
        let n = x.len();
        if let ([x0], [y0]) = (x, &mut *y) {
            // 0.0 + …: the general path's sum, whose sign of zero this keeps.
            *y0 = 0.0 + self.out[0] * x0;
            return;
        }
        for (k, yk) in y.iter_mut().enumerate() {
            *yk = dot(&self.out[k * n..][..n], x);
        }
    }
    fn has_taylor_form(&self) -> bool {
        true
    }
    /// ẋₖ = (J − R)M xₖ + G uₖ ([`PortHamiltonian::taylor_dynamics`]) and
    /// Hₖ = ½ Σⱼ xⱼᵀ M x_{k−j} (own series: the components of Mx).
    #[inline(always)]
    fn taylor_coefficient(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        own: &mut Jets,
        dx: &mut [f64],
    ) -> f64 {
        self.taylor_dynamics(k, x, u, own, dx);
        if let (Some(s), [x0]) = (&self.scalar, x) {
            // One state and one port (the paper's controller): H = ½Mx², no own series.
            return 0.5 * s.m * square_coefficient(x0, k);
        }
        let n = self.state_dim();
        if k == 0 {
            own.ensure(n);
        }
        let mx = &mut own.as_mut_slice()[..n];
        for (i, mxi) in mx.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (j, xj) in x.iter().enumerate().take(n) {
                acc += self.m[(i, j)] * xj[k];
            }
            mxi[k] = acc;
        }
        let mut energy = 0.0;
        for (xi, mxi) in x.iter().zip(mx.iter()) {
            energy += product_coefficient(xi, mxi, k);
        }
        0.5 * energy
    }
    /// ẋₖ alone: without the energy's own series (Mx) and its products.
    #[inline(always)]
    fn taylor_dynamics(
        &self,
        k: usize,
        x: &[Series],
        u: &[Series],
        _own: &mut Jets,
        dx: &mut [f64],
    ) {
        if let (Some(s), [x0], [u0], [dx0]) = (&self.scalar, x, u, &mut *dx) {
            *dx0 = s.drift * x0[k] + s.g * u0[k];
            return;
        }
        let (n, m) = (self.state_dim(), self.port_dim());
        for (i, di) in dx.iter_mut().enumerate().take(n) {
            let (d, g) = (&self.drift[i * n..][..n], &self.g_rows[i * m..][..m]);
            let mut from_x = 0.0;
            for (dj, xj) in d.iter().zip(x) {
                from_x += dj * xj[k];
            }
            let mut from_u = 0.0;
            for (gj, uj) in g.iter().zip(u) {
                from_u += gj * uj[k];
            }
            *di = from_x + from_u;
        }
    }
    #[inline(always)]
    fn taylor_output(&self, k: usize, x: &[Series], _own: &mut Jets, y: &mut [f64]) {
        if let (Some(s), [x0], [y0]) = (&self.scalar, x, &mut *y) {
            *y0 = s.out * x0[k];
            return;
        }
        let n = self.state_dim();
        for (r, yr) in y.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (oj, xj) in self.out[r * n..][..n].iter().zip(x) {
                acc += oj * xj[k];
            }
            *yr = acc;
        }
    }
}

/// dx = D x + G u for an N-state, M-port system (D, G row-major). Why: the systems
/// simulated by the million are small, and with constant shapes this is a handful of
/// multiply-adds; a loop over run-time lengths costs several times that in set-up.
#[inline(always)]
fn affine<const N: usize, const M: usize>(
    d: &[f64],
    g: &[f64],
    x: &[f64],
    u: &[f64],
    dx: &mut [f64],
) {
    let (d, g) = (&d[..N * N], &g[..N * M]);
    let (x, u, dx) = (&x[..N], &u[..M], &mut dx[..N]);
    // Summed as the general path sums (Dx and Gu each from 0.0, then added), so that
    // both give the same bits, signed zeros included.
    for i in 0..N {
        let (mut from_x, mut from_u) = (0.0, 0.0);
        for j in 0..N {
            from_x += d[i * N + j] * x[j];
        }
        for j in 0..M {
            from_u += g[i * M + j] * u[j];
        }
        dx[i] = from_x + from_u;
    }
}

#[cfg(test)]
mod tests {
    use super::super::{matrix_form_dynamics, power_balance};
    use super::*;
    use proptest::prelude::*;

    fn random_linear(n: usize, p: usize, seed: &[f64]) -> LinearPh {
        // Build J = S − Sᵀ, R = LLᵀ, M = NNᵀ + I from the seed values.
        let mut it = seed.iter().cycle().copied();
        let s = DMatrix::from_fn(n, n, |_, _| it.next().unwrap());
        let l = DMatrix::from_fn(n, n, |_, _| it.next().unwrap());
        let q = DMatrix::from_fn(n, n, |_, _| it.next().unwrap());
        let g = DMatrix::from_fn(n, p, |_, _| it.next().unwrap());
        LinearPh::new(
            &s - s.transpose(),
            &l * l.transpose(),
            g,
            &q * q.transpose() + DMatrix::identity(n, n),
        )
        .unwrap()
    }

    #[test]
    fn spring_damper_is_the_papers_controller() {
        let c = LinearPh::spring_damper(3.0, 1.0).unwrap();
        let mut dx = [0.0];
        c.dynamics(&[2.0], &[0.5], &mut dx);
        assert_eq!(dx[0], -3.0 * 2.0 + 0.5);
        let mut y = [0.0];
        c.output(&[2.0], &mut y);
        assert_eq!(y[0], 6.0);
        assert_eq!(c.hamiltonian(&[2.0]), 6.0);
    }

    #[test]
    fn a_non_skew_j_is_rejected() {
        let e = LinearPh::new(
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 1.0, 0.0]),
            DMatrix::zeros(2, 2),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
            DMatrix::identity(2, 2),
        );
        assert!(matches!(e, Err(StructureError::JNotSkew(_))));
    }

    #[test]
    fn an_indefinite_r_is_rejected() {
        let e = LinearPh::new(
            DMatrix::zeros(2, 2),
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
            DMatrix::identity(2, 2),
        );
        assert!(matches!(e, Err(StructureError::RNotPsd(_))));
    }

    #[test]
    fn a_non_positive_m_and_wrong_shapes_are_rejected() {
        let one = |v: f64| DMatrix::from_element(1, 1, v);
        assert!(matches!(
            LinearPh::new(one(0.0), one(1.0), one(1.0), one(-1.0)),
            Err(StructureError::MNotPd(_))
        ));
        assert!(matches!(
            LinearPh::new(one(0.0), DMatrix::zeros(2, 2), one(1.0), one(1.0)),
            Err(StructureError::Shape { name: "R", .. })
        ));
        assert!(LinearPh::spring_damper(0.0, 1.0).is_err());
        assert!(LinearPh::spring_damper(1.0, -1.0).is_err());
    }

    proptest! {
        #[test]
        fn the_dynamics_alone_are_the_dynamics_of_the_full_coefficient(
            seed in proptest::collection::vec(-2.0..2.0f64, 40),
            coefficients in proptest::collection::vec(-3.0..3.0f64, 48),
            n in 1usize..=4,
            p in 1usize..=2,
        ) {
            // The 1×1 fast path and the general one: ẋₖ bit for bit at every order,
            // whether or not the energy's series is computed beside it.
            let sys = random_linear(n, p, &seed);
            let series = |i: usize| {
                let mut s = [0.0; crate::ph::taylor::COEFFICIENTS];
                for (k, c) in s.iter_mut().take(6).enumerate() {
                    *c = coefficients[(6 * i + k) % coefficients.len()];
                }
                s
            };
            let x: Vec<Series> = (0..n).map(series).collect();
            let u: Vec<Series> = (n..n + p).map(series).collect();
            let (mut own_full, mut own_alone) = (Jets::zeros(0), Jets::zeros(0));
            for k in 0..6 {
                let (mut full, mut alone) = (vec![0.0; n], vec![f64::NAN; n]);
                let _ = sys.taylor_coefficient(k, &x, &u, &mut own_full, &mut full);
                sys.taylor_dynamics(k, &x, &u, &mut own_alone, &mut alone);
                prop_assert_eq!(
                    full.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    alone.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "order {}", k
                );
            }
        }

        #[test]
        fn power_balance_holds_for_random_linear_systems(
            seed in proptest::collection::vec(-2.0..2.0f64, 40),
            x in proptest::collection::vec(-5.0..5.0f64, 5),
            u in proptest::collection::vec(-5.0..5.0f64, 3),
            n in 1usize..=5,
            p in 1usize..=3,
        ) {
            // Shapes of the fast paths (1×1 … 4×2) and of the general one.
            let sys = random_linear(n, p, &seed);
            let (x, u) = (&x[..n], &u[..p]);
            let (res, scale) = power_balance::residual(&sys, x, u);
            prop_assert!(res.abs() <= 1e-10 * scale, "residual {res}");
            let fast = { let mut d = vec![0.0; n]; sys.dynamics(x, u, &mut d); d };
            let slow = matrix_form_dynamics(&sys, x, u);
            for (a, b) in fast.iter().zip(&slow) { prop_assert!((a - b).abs() <= 1e-10 * (1.0 + b.abs())); }
            // y = GᵀMx, against Gᵀ∇H from the matrices.
            let mut y = vec![0.0; p];
            sys.output(x, &mut y);
            let mut grad = vec![0.0; n];
            sys.gradient(x, &mut grad);
            let g = sys.input_matrix(x);
            for (k, yk) in y.iter().enumerate() {
                let want: f64 = (0..n).map(|i| g[(i, k)] * grad[i]).sum();
                prop_assert!((yk - want).abs() <= 1e-10 * (1.0 + want.abs()), "y{k} = {yk} vs {want}");
            }
        }
    }
}
