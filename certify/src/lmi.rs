//! The matrices of Theorem 1 (with ERRATA's corrections), evaluated at given P, Q, Ω.
//!
//! Two independent constructions of the same condition:
//! - [`full_xi`]: Ξ of eq. (Theo) in ψ = (w, w_d, ν, e), written block by block from the
//!   paper. The re-verification uses only this one.
//! - [`reduced_xi`]: the ν block eliminated exactly by a Schur complement (−12Q ≺ 0):
//!   Ξ ≺ 0 ⟺ this (2n+m)-square matrix ≺ 0. The solver uses this one (smaller cones).
//! - [`schur_theta`]: the paper's Schur form with −(δ²Q)⁻¹ bounded by −2λI + λ²δ²Q.

use hamnet::interconnection::Interconnection;
use nalgebra::DMatrix;

/// The parameters a condition is checked at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Trigger threshold σ ≥ 0.
    pub sigma: f64,
    /// δ_M = h + τM (s): sampling period plus maximum network delay.
    pub delta_max: f64,
}

/// The decision matrices.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// P ≻ 0 of the Lyapunov–Krasovskii functional's V₁ = H + ∇Hᵀ P ∇H (n×n).
    pub p: DMatrix<f64>,
    /// Q ≻ 0 of its double-integral term V₂, bounded with Wirtinger's inequality (n×n).
    pub q: DMatrix<f64>,
    /// Ω ≻ 0, the trigger weight (m×m).
    pub omega: DMatrix<f64>,
}

/// M = [HA, HA_d, HA_e] (the ν column, which is zero, left out).
fn m_blocks(ic: &Interconnection, hess: &DMatrix<f64>) -> [DMatrix<f64>; 3] {
    [hess * &ic.a, hess * &ic.a_d, hess * &ic.a_e]
}

/// Θ blocks shared by all forms: (Θ11 without −4Q, Θ21 without −2Q, Θ41).
fn lyapunov_blocks(
    ic: &Interconnection,
    hess: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> [DMatrix<f64>; 3] {
    let hp = hess * p; // ∇²H is symmetric: ∇²Hᵀ = ∇²H
    let t11 = (&ic.a + ic.a.transpose()) * 0.5 + ic.a.transpose() * &hp + hp.transpose() * &ic.a;
    let t21 = ic.a_d.transpose() * &hp + ic.a_d.transpose() * 0.5;
    let t41 = ic.a_e.transpose() * &hp + ic.a_e.transpose() * 0.5;
    [t11, t21, t41]
}

/// Writes `block` at (r, c) of a symmetric matrix and its transpose at (c, r).
pub(crate) fn set_sym(out: &mut DMatrix<f64>, r: usize, c: usize, block: &DMatrix<f64>) {
    out.view_mut((r, c), block.shape()).copy_from(block);
    if r != c {
        out.view_mut((c, r), (block.ncols(), block.nrows()))
            .copy_from(&block.transpose());
    }
}

/// Ξ of eq. (Theo), (3n+m)-square, ψ = (w, w_d, ν, e).
pub fn full_xi(
    ic: &Interconnection,
    hess: &DMatrix<f64>,
    par: Params,
    d: &Decision,
) -> DMatrix<f64> {
    let (n, m) = (ic.n(), ic.m);
    let [t11, t21, t41] = lyapunov_blocks(ic, hess, &d.p);
    let q = &d.q;
    let gog = ic.g_cal.transpose() * &d.omega * &ic.g_cal;
    let mut theta = DMatrix::zeros(3 * n + m, 3 * n + m);
    set_sym(&mut theta, 0, 0, &(t11 - q * 4.0));
    set_sym(&mut theta, n, 0, &(t21 - q * 2.0));
    set_sym(&mut theta, n, n, &(q * -4.0 + gog * par.sigma));
    set_sym(&mut theta, 2 * n, 0, &(q * 6.0));
    set_sym(&mut theta, 2 * n, n, &(q * 6.0));
    set_sym(&mut theta, 2 * n, 2 * n, &(q * -12.0));
    set_sym(&mut theta, 3 * n, 0, &t41);
    set_sym(&mut theta, 3 * n, 3 * n, &(-&d.omega));
    // δ² MᵀQM with M = [HA, HA_d, 0, HA_e]
    let [ma, mad, mae] = m_blocks(ic, hess);
    let mut mfull = DMatrix::zeros(n, 3 * n + m);
    mfull.view_mut((0, 0), (n, n)).copy_from(&ma);
    mfull.view_mut((0, n), (n, n)).copy_from(&mad);
    mfull.view_mut((0, 3 * n), (n, m)).copy_from(&mae);
    let quad = mfull.transpose() * q * &mfull * (par.delta_max * par.delta_max);
    let xi = theta + quad;
    (&xi + xi.transpose()) * 0.5
}

/// Θ₀ with ν eliminated, (2n+m)-square in (w, w_d, e): −4Q, −2Q, −4Q become −Q, +Q, −Q.
fn reduced_theta(
    ic: &Interconnection,
    hess: &DMatrix<f64>,
    par: Params,
    d: &Decision,
) -> DMatrix<f64> {
    let (n, m) = (ic.n(), ic.m);
    let [t11, t21, t41] = lyapunov_blocks(ic, hess, &d.p);
    let q = &d.q;
    let gog = ic.g_cal.transpose() * &d.omega * &ic.g_cal;
    let mut out = DMatrix::zeros(2 * n + m, 2 * n + m);
    set_sym(&mut out, 0, 0, &(t11 - q));
    set_sym(&mut out, n, 0, &(t21 + q));
    set_sym(&mut out, n, n, &(-q + gog * par.sigma));
    set_sym(&mut out, 2 * n, 0, &t41);
    set_sym(&mut out, 2 * n, 2 * n, &(-&d.omega));
    out
}

fn reduced_m(ic: &Interconnection, hess: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, m) = (ic.n(), ic.m);
    let [ma, mad, mae] = m_blocks(ic, hess);
    let mut mr = DMatrix::zeros(n, 2 * n + m);
    mr.view_mut((0, 0), (n, n)).copy_from(&ma);
    mr.view_mut((0, n), (n, n)).copy_from(&mad);
    mr.view_mut((0, 2 * n), (n, m)).copy_from(&mae);
    mr
}

/// The ν-eliminated Ξ: Θ₀ᵣ + δ² MᵣᵀQMᵣ.
pub fn reduced_xi(
    ic: &Interconnection,
    hess: &DMatrix<f64>,
    par: Params,
    d: &Decision,
) -> DMatrix<f64> {
    let mr = reduced_m(ic, hess);
    let xi = reduced_theta(ic, hess, par, d)
        + mr.transpose() * &d.q * &mr * (par.delta_max * par.delta_max);
    (&xi + xi.transpose()) * 0.5
}

/// The Schur form [[Θ₀ᵣ, Mᵣᵀ], [Mᵣ, −2λI + λ²δ²Q]] ≺ 0, sufficient for Ξ ≺ 0 because
/// −(δ²Q)⁻¹ ⪯ −2λI + λ²δ²Q for every λ > 0 (ERRATA: the paper's block has the wrong sign).
pub fn schur_theta(
    ic: &Interconnection,
    hess: &DMatrix<f64>,
    par: Params,
    lambda: f64,
    d: &Decision,
) -> DMatrix<f64> {
    let n = ic.n();
    let k = 2 * n + ic.m;
    let mr = reduced_m(ic, hess);
    let mut out = DMatrix::zeros(k + n, k + n);
    set_sym(&mut out, 0, 0, &reduced_theta(ic, hess, par, d));
    set_sym(&mut out, k, 0, &mr);
    let corner = DMatrix::identity(n, n) * (-2.0 * lambda)
        + &d.q * (lambda * lambda * par.delta_max * par.delta_max);
    set_sym(&mut out, k, k, &corner);
    (&out + out.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use hamnet::ph::{max_eigenvalue, min_eigenvalue, LinearPh, Pendulum};
    use proptest::prelude::*;

    fn pendulum_loop() -> Interconnection {
        Interconnection::new(
            &Pendulum::new(0.1).unwrap(),
            &LinearPh::spring_damper(3.0, 1.0).unwrap(),
        )
        .unwrap()
    }

    fn spd(seed: &[f64], n: usize, shift: f64) -> DMatrix<f64> {
        let b = DMatrix::from_fn(n, n, |i, j| seed[(i * n + j) % seed.len()]);
        &b * b.transpose() + DMatrix::identity(n, n) * shift
    }

    proptest! {
        /// The Schur complement identity behind the reduction:
        /// Ξ_reduced = Ξ_rest − C(−12Q)⁻¹Cᵀ with C the ν column of Ξ.
        #[test]
        fn the_reduced_matrix_is_the_schur_complement_of_the_nu_block(
            seed in proptest::collection::vec(-1.0..1.0f64, 20),
            sigma in 0.0..3.0f64, delta in 0.01..1.0f64, c in -1.0..1.0f64,
        ) {
            let ic = pendulum_loop();
            let hess = DMatrix::from_diagonal(&nalgebra::dvector![c, 1.0, 3.0]);
            let d = Decision { p: spd(&seed, 3, 0.1), q: spd(&seed[5..], 3, 0.1), omega: spd(&seed[11..], 1, 0.1) };
            let par = Params { sigma, delta_max: delta };
            let full = full_xi(&ic, &hess, par, &d);
            let keep: Vec<usize> = (0..6).chain(9..10).collect();
            let rest = full.select_rows(&keep).select_columns(&keep);
            let cnu = full.select_rows(&keep).columns(6, 3).into_owned();
            let nu = full.view((6, 6), (3, 3)).into_owned();
            let schur = rest - &cnu * nu.try_inverse().unwrap() * cnu.transpose();
            let reduced = reduced_xi(&ic, &hess, par, &d);
            prop_assert!((schur - &reduced).amax() < 1e-9 * (1.0 + reduced.amax()));
        }

        /// Θ ≺ 0 (Schur form) implies Ξ ≺ 0 for the same decision matrices.
        #[test]
        fn a_negative_schur_form_implies_a_negative_xi(
            seed in proptest::collection::vec(-1.0..1.0f64, 20), lambda in 0.01..10.0f64,
        ) {
            let ic = pendulum_loop();
            let hess = DMatrix::from_diagonal(&nalgebra::dvector![1.0, 1.0, 3.0]);
            let d = Decision { p: spd(&seed, 3, 0.1), q: spd(&seed[5..], 3, 0.1), omega: spd(&seed[11..], 1, 0.1) };
            let par = Params { sigma: 0.1, delta_max: 0.2 };
            if max_eigenvalue(&schur_theta(&ic, &hess, par, lambda, &d)) < 0.0 {
                prop_assert!(max_eigenvalue(&full_xi(&ic, &hess, par, &d)) < 0.0);
            }
        }
    }

    #[test]
    fn xi_is_matrix_convex_in_the_hessian() {
        // Ξ(½(H1+H2)) ⪯ ½Ξ(H1) + ½Ξ(H2): the vertices suffice (ERRATA).
        let ic = pendulum_loop();
        let d = Decision {
            p: spd(&[0.3, -0.2, 0.5, 0.1, 0.7], 3, 0.2),
            q: spd(&[0.1, 0.4, -0.3, 0.2], 3, 0.1),
            omega: DMatrix::from_element(1, 1, 0.7),
        };
        let par = Params {
            sigma: 0.3,
            delta_max: 0.4,
        };
        let h = |c: f64| DMatrix::from_diagonal(&nalgebra::dvector![c, 1.0, 3.0]);
        for (a, b) in [(-1.0, 1.0), (-1.0, 0.2), (0.3, 1.0)] {
            let mid = full_xi(&ic, &h(0.5 * (a + b)), par, &d);
            let avg = (full_xi(&ic, &h(a), par, &d) + full_xi(&ic, &h(b), par, &d)) * 0.5;
            assert!(min_eigenvalue(&(avg - mid)) >= -1e-10);
        }
    }
}
