//! The two-channel closed loop and its Ξ, built by one generic builder over a list of
//! networked channels.
//!
//! A loop is a *direct* part A_direct (what acts on w = ∇H(ξ(t)) undelayed) plus one
//! [`Channel`] per networked signal, each with its delayed term A_d,i w_d,i, its trigger
//! error term A_e,i e_i, its output map 𝒢_i, its (σ_i, δ_iM) and its weights (Q_i, Ω_i).
//!
//! - Today's loop (sensor networked, actuation direct) is A_direct = A with the single
//!   sensor channel (A_d, A_e, 𝒢). The builder then reproduces `crate::lmi::full_xi`
//!   and `crate::lmi::reduced_xi` operation for operation (tests below).
//! - The two-channel loop (the paper's Remark 1) is A_direct = A0 = A without its
//!   −G1G2ᵀ block, with the sensor channel (A_d1, A_e1, 𝒢1) and the actuation channel
//!   (A_d2, A_e2, 𝒢2).
//!
//! ψ ordering of the full Ξ: (w, w_d1, ν1, …, w_dk, νk, e1, …, ek); of the ν-reduced
//! Ξ: (w, w_d1, …, w_dk, e1, …, ek). For k = 1 both are the orderings of `crate::lmi`.
//! The derivation is in `docs/two-channel-lmi.md`.

use crate::lmi::set_sym;
use crate::lmi::Params;
use hamnet::interconnection::Interconnection;
use nalgebra::DMatrix;

/// The trigger threshold and delay bound of one channel: σ_i ≥ 0 and
/// δ_iM = h_i + τ_iM > 0 (the same pair the single-channel [`Params`] holds).
pub type ChannelParams = Params;

/// The two-channel closed loop
/// ξ̇ = A0 w + A_d1 w_d1 + A_d2 w_d2 + A_e1 e1 + A_e2 e2, with
/// w = ∇H(ξ(t)), w_di = ∇H(ξ(t − δ_i)), e1 = ŷ1 − y1(t − δ1), e2 = ŷ2 − y2(t − δ2).
#[derive(Debug, Clone, PartialEq)]
pub struct TwoChannelMatrices {
    /// A0 = block diag(J1 − R1, J2 − R2): the undelayed part (A without −G1G2ᵀ).
    pub a0: DMatrix<f64>,
    /// A_d1 = [[0, 0], [G2G1ᵀ, 0]] (u2 = ŷ1), today's A_d.
    pub a_d1: DMatrix<f64>,
    /// A_d2 = [[0, −G1G2ᵀ], [0, 0]] (u1 = −ŷ2).
    pub a_d2: DMatrix<f64>,
    /// A_e1 = [0; G2], today's A_e.
    pub a_e1: DMatrix<f64>,
    /// A_e2 = [−G1; 0].
    pub a_e2: DMatrix<f64>,
    /// 𝒢1 = [G1ᵀ 0]: y1 = 𝒢1 w, today's 𝒢.
    pub g_cal1: DMatrix<f64>,
    /// 𝒢2 = [0 G2ᵀ]: y2 = 𝒢2 w.
    pub g_cal2: DMatrix<f64>,
    /// G1 (n1×m), recovered from 𝒢.
    pub g1: DMatrix<f64>,
    /// G2 (n2×m), recovered from A_e.
    pub g2: DMatrix<f64>,
}

impl TwoChannelMatrices {
    /// The two-channel matrices of a loop: G2 = rows n1.. of A_e, G1ᵀ = columns 0..n1
    /// of 𝒢, A0 = A with its (1,2) block −G1G2ᵀ set to zero.
    pub fn new(ic: &Interconnection) -> Self {
        let (n1, n2, m) = (ic.n1, ic.n2, ic.m);
        let n = ic.n();
        let g2 = ic.a_e.view((n1, 0), (n2, m)).into_owned();
        let g1 = ic.g_cal.view((0, 0), (m, n1)).transpose();
        let mut a0 = ic.a.clone();
        a0.view_mut((0, n1), (n1, n2)).fill(0.0);
        let mut a_d2 = DMatrix::zeros(n, n);
        a_d2.view_mut((0, n1), (n1, n2))
            .copy_from(&(-(&g1 * g2.transpose())));
        let mut a_e2 = DMatrix::zeros(n, m);
        a_e2.view_mut((0, 0), (n1, m)).copy_from(&(-&g1));
        let mut g_cal2 = DMatrix::zeros(m, n);
        g_cal2.view_mut((0, n1), (m, n2)).copy_from(&g2.transpose());
        Self {
            a0,
            a_d1: ic.a_d.clone(),
            a_d2,
            a_e1: ic.a_e.clone(),
            a_e2,
            g_cal1: ic.g_cal.clone(),
            g_cal2,
            g1,
            g2,
        }
    }

    /// Dimension of ξ.
    pub fn n(&self) -> usize {
        self.a0.nrows()
    }

    /// Port dimension of each channel (dim y1 = dim y2 = m).
    pub fn m(&self) -> usize {
        self.g_cal1.nrows()
    }

    /// The sensor and actuation channels with the given parameters and weights.
    pub fn channels<'a>(
        &'a self,
        sensor: ChannelParams,
        actuation: ChannelParams,
        d: &'a TwoChannelDecision,
    ) -> [Channel<'a>; 2] {
        [
            Channel {
                a_d: &self.a_d1,
                a_e: &self.a_e1,
                g_cal: &self.g_cal1,
                params: sensor,
                q: &d.q1,
                omega: &d.omega1,
            },
            Channel {
                a_d: &self.a_d2,
                a_e: &self.a_e2,
                g_cal: &self.g_cal2,
                params: actuation,
                q: &d.q2,
                omega: &d.omega2,
            },
        ]
    }
}

/// The decision matrices of the two-channel LMI.
#[derive(Debug, Clone, PartialEq)]
pub struct TwoChannelDecision {
    /// P ≻ 0 of V₁ = H + ∇HᵀP∇H (n×n).
    pub p: DMatrix<f64>,
    /// Q1 ≻ 0 of the sensor channel's V₂(Q1, δ1M) (n×n).
    pub q1: DMatrix<f64>,
    /// Q2 ≻ 0 of the actuation channel's V₂(Q2, δ2M) (n×n).
    pub q2: DMatrix<f64>,
    /// Ω1 ≻ 0, the sensor trigger's S-procedure weight (m×m).
    pub omega1: DMatrix<f64>,
    /// Ω2 ≻ 0, the actuation trigger's S-procedure weight (m×m).
    pub omega2: DMatrix<f64>,
}

/// One networked channel in the generic builder: its loop matrices, parameters and
/// weights.
#[derive(Debug, Clone, Copy)]
pub struct Channel<'a> {
    /// A_d,i: how the delayed gradient w_di = ∇H(ξ(t − δ_i)) enters ξ̇ (n×n).
    pub a_d: &'a DMatrix<f64>,
    /// A_e,i: how the trigger error e_i enters ξ̇ (n×m_i).
    pub a_e: &'a DMatrix<f64>,
    /// 𝒢_i: the sampled output is 𝒢_i w (m_i×n).
    pub g_cal: &'a DMatrix<f64>,
    /// σ_i and δ_iM.
    pub params: ChannelParams,
    /// Q_i ≻ 0 of V₂(Q_i, δ_iM) (n×n).
    pub q: &'a DMatrix<f64>,
    /// Ω_i ≻ 0, the trigger's S-procedure weight (m_i×m_i).
    pub omega: &'a DMatrix<f64>,
}

impl Channel<'_> {
    fn m(&self) -> usize {
        self.a_e.ncols()
    }
}

/// The (w, w) block of ∇HᵀA_direct ξ̇-terms and 2∇HᵀP∇²H ξ̇:
/// ½(A + Aᵀ) + Aᵀ∇²HP + P∇²HA.
fn t11(a: &DMatrix<f64>, hp: &DMatrix<f64>) -> DMatrix<f64> {
    (a + a.transpose()) * 0.5 + a.transpose() * hp + hp.transpose() * a
}

/// The (x, w) block for a term B x of ξ̇ (x = w_di or e_i): Bᵀ∇²HP + ½Bᵀ.
fn t_cross(b: &DMatrix<f64>, hp: &DMatrix<f64>) -> DMatrix<f64> {
    b.transpose() * hp + b.transpose() * 0.5
}

/// Θ₀'s (w, w) block: Θ11 − Σ_i 4Q_i (full) or − Σ_i Q_i (reduced, `per_q` = 1).
fn w_block(a: &DMatrix<f64>, hp: &DMatrix<f64>, chans: &[Channel], per_q: f64) -> DMatrix<f64> {
    let mut b = t11(a, hp);
    for ch in chans {
        b -= ch.q * per_q;
    }
    b
}

/// `theta` + Σ_i δ_iM² MᵀQ_iM, symmetrised, with M = ∇²H[A_direct, A_d,i…, A_e,i…]
/// placed in ψ's columns: channel i's w_di block starts at `wd_col(i)`, the e blocks
/// at `e_col0`, and the ν columns (if any) stay zero.
fn add_quadratic(
    theta: DMatrix<f64>,
    a: &DMatrix<f64>,
    hess: &DMatrix<f64>,
    chans: &[Channel],
    wd_col: impl Fn(usize) -> usize,
    e_col0: usize,
) -> DMatrix<f64> {
    let n = a.nrows();
    let k = theta.nrows();
    let mut mfull = DMatrix::zeros(n, k);
    mfull.view_mut((0, 0), (n, n)).copy_from(&(hess * a));
    let mut ec = e_col0;
    for (i, ch) in chans.iter().enumerate() {
        mfull
            .view_mut((0, wd_col(i)), (n, n))
            .copy_from(&(hess * ch.a_d));
        mfull
            .view_mut((0, ec), (n, ch.m()))
            .copy_from(&(hess * ch.a_e));
        ec += ch.m();
    }
    let mut xi = theta;
    for ch in chans {
        let d = ch.params.delta_max;
        xi += mfull.transpose() * ch.q * &mfull * (d * d);
    }
    (&xi + xi.transpose()) * 0.5
}

/// Ξ for a direct part and any list of networked channels, ψ = (w, w_d1, ν1, …, w_dk,
/// νk, e1, …, ek), size (1 + 2k)n + Σm_i:
///
/// - (w, w): ½(A + Aᵀ) + Aᵀ∇²HP + P∇²HA − Σ_i 4Q_i, A = `a_direct`;
/// - (w_di, w): A_d,iᵀ∇²HP + ½A_d,iᵀ − 2Q_i; (w_di, w_di): −4Q_i + σ_i 𝒢_iᵀΩ_i𝒢_i;
/// - (ν_i, w) = (ν_i, w_di) = 6Q_i; (ν_i, ν_i) = −12Q_i;
/// - (e_i, w): A_e,iᵀ∇²HP + ½A_e,iᵀ; (e_i, e_i): −Ω_i;
/// - plus Σ_i δ_iM² MᵀQ_iM, M = ∇²H[A, A_d1, 0, …, A_dk, 0, A_e1, …, A_ek].
pub fn full_xi_of_channels(
    a_direct: &DMatrix<f64>,
    hess: &DMatrix<f64>,
    p: &DMatrix<f64>,
    chans: &[Channel],
) -> DMatrix<f64> {
    let n = a_direct.nrows();
    let k = chans.len();
    let me: usize = chans.iter().map(Channel::m).sum();
    let size = (1 + 2 * k) * n + me;
    let hp = hess * p; // ∇²H is symmetric: ∇²Hᵀ = ∇²H
    let mut theta = DMatrix::zeros(size, size);
    set_sym(&mut theta, 0, 0, &w_block(a_direct, &hp, chans, 4.0));
    let wd = |i: usize| n + 2 * n * i;
    let e0 = (1 + 2 * k) * n;
    let mut ec = e0;
    for (i, ch) in chans.iter().enumerate() {
        let (r, nu) = (wd(i), wd(i) + n);
        let q = ch.q;
        let gog = ch.g_cal.transpose() * ch.omega * ch.g_cal;
        set_sym(&mut theta, r, 0, &(t_cross(ch.a_d, &hp) - q * 2.0));
        set_sym(&mut theta, r, r, &(q * -4.0 + gog * ch.params.sigma));
        set_sym(&mut theta, nu, 0, &(q * 6.0));
        set_sym(&mut theta, nu, r, &(q * 6.0));
        set_sym(&mut theta, nu, nu, &(q * -12.0));
        set_sym(&mut theta, ec, 0, &t_cross(ch.a_e, &hp));
        set_sym(&mut theta, ec, ec, &(-ch.omega));
        ec += ch.m();
    }
    add_quadratic(theta, a_direct, hess, chans, wd, e0)
}

/// The ν-eliminated Ξ for a direct part and any list of channels, ψ = (w, w_d1, …,
/// w_dk, e1, …, ek), size (1 + k)n + Σm_i. Each ν_i couples only to w and w_di (through
/// 6Q_i) and the ν_i are not coupled to each other, so the Schur complement of the ν
/// blocks adds 36Q_i(12Q_i)⁻¹Q_i = 3Q_i to (w, w), (w_di, w), (w_di, w_di):
/// −4Q_i, −2Q_i, −4Q_i become −Q_i, +Q_i, −Q_i. Exact: with Q_i ≻ 0, Ξ ≺ 0 ⟺ this ≺ 0.
pub fn reduced_xi_of_channels(
    a_direct: &DMatrix<f64>,
    hess: &DMatrix<f64>,
    p: &DMatrix<f64>,
    chans: &[Channel],
) -> DMatrix<f64> {
    let n = a_direct.nrows();
    let k = chans.len();
    let me: usize = chans.iter().map(Channel::m).sum();
    let size = (1 + k) * n + me;
    let hp = hess * p;
    let mut theta = DMatrix::zeros(size, size);
    set_sym(&mut theta, 0, 0, &w_block(a_direct, &hp, chans, 1.0));
    let wd = |i: usize| n + n * i;
    let e0 = (1 + k) * n;
    let mut ec = e0;
    for (i, ch) in chans.iter().enumerate() {
        let r = wd(i);
        let q = ch.q;
        let gog = ch.g_cal.transpose() * ch.omega * ch.g_cal;
        set_sym(&mut theta, r, 0, &(t_cross(ch.a_d, &hp) + q));
        set_sym(&mut theta, r, r, &(-q + gog * ch.params.sigma));
        set_sym(&mut theta, ec, 0, &t_cross(ch.a_e, &hp));
        set_sym(&mut theta, ec, ec, &(-ch.omega));
        ec += ch.m();
    }
    add_quadratic(theta, a_direct, hess, chans, wd, e0)
}

/// Today's single-channel Ξ (sensor networked, u1 = −y2 direct) through the generic
/// builder: A_direct = A and the one channel (A_d, A_e, 𝒢). Equal to
/// `crate::lmi::full_xi` (the reduction the two-channel LMI must satisfy).
pub fn one_channel_full_xi(
    ic: &Interconnection,
    hess: &DMatrix<f64>,
    par: Params,
    d: &crate::lmi::Decision,
) -> DMatrix<f64> {
    full_xi_of_channels(&ic.a, hess, &d.p, &[sensor_only(ic, par, d)])
}

/// Today's single-channel ν-reduced Ξ through the generic builder; equal to
/// `crate::lmi::reduced_xi`.
pub fn one_channel_reduced_xi(
    ic: &Interconnection,
    hess: &DMatrix<f64>,
    par: Params,
    d: &crate::lmi::Decision,
) -> DMatrix<f64> {
    reduced_xi_of_channels(&ic.a, hess, &d.p, &[sensor_only(ic, par, d)])
}

fn sensor_only<'a>(
    ic: &'a Interconnection,
    par: Params,
    d: &'a crate::lmi::Decision,
) -> Channel<'a> {
    Channel {
        a_d: &ic.a_d,
        a_e: &ic.a_e,
        g_cal: &ic.g_cal,
        params: par,
        q: &d.q,
        omega: &d.omega,
    }
}

/// The full two-channel Ξ, (5n + 2m)-square, ψ = (w, w_d1, ν1, w_d2, ν2, e1, e2).
/// The re-verification uses only this one.
pub fn full_xi(
    tc: &TwoChannelMatrices,
    hess: &DMatrix<f64>,
    sensor: ChannelParams,
    actuation: ChannelParams,
    d: &TwoChannelDecision,
) -> DMatrix<f64> {
    full_xi_of_channels(&tc.a0, hess, &d.p, &tc.channels(sensor, actuation, d))
}

/// The ν-eliminated two-channel Ξ, (3n + 2m)-square, ψ = (w, w_d1, w_d2, e1, e2).
/// The solver uses this one.
pub fn reduced_xi(
    tc: &TwoChannelMatrices,
    hess: &DMatrix<f64>,
    sensor: ChannelParams,
    actuation: ChannelParams,
    d: &TwoChannelDecision,
) -> DMatrix<f64> {
    reduced_xi_of_channels(&tc.a0, hess, &d.p, &tc.channels(sensor, actuation, d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lmi::Decision;
    use hamnet::ph::min_eigenvalue;
    use nalgebra::{dmatrix, dvector};
    use proptest::prelude::*;

    fn spd(seed: &[f64], n: usize, shift: f64) -> DMatrix<f64> {
        let b = DMatrix::from_fn(n, n, |i, j| seed[(i * n + j) % seed.len()]);
        &b * b.transpose() + DMatrix::identity(n, n) * shift
    }

    fn decision(seed: &[f64]) -> TwoChannelDecision {
        TwoChannelDecision {
            p: spd(seed, 3, 0.1),
            q1: spd(&seed[4..], 3, 0.1),
            q2: spd(&seed[9..], 3, 0.2),
            omega1: spd(&seed[13..], 1, 0.1),
            omega2: spd(&seed[15..], 1, 0.3),
        }
    }

    fn hess(c: f64) -> DMatrix<f64> {
        DMatrix::from_diagonal(&dvector![c, 1.0, 3.0])
    }

    #[test]
    fn the_pendulum_loop_splits_into_the_expected_two_channel_matrices() {
        let ic = crate::table1::paper_interconnection();
        let tc = TwoChannelMatrices::new(&ic);
        assert_eq!(tc.g1, dmatrix![0.0; 1.0]);
        assert_eq!(tc.g2, dmatrix![1.0]);
        assert_eq!(
            tc.a0,
            dmatrix![0.0, 1.0, 0.0; -1.0, -0.1, 0.0; 0.0, 0.0, -1.0]
        );
        assert_eq!(
            tc.a_d2,
            dmatrix![0.0, 0.0, 0.0; 0.0, 0.0, -1.0; 0.0, 0.0, 0.0]
        );
        assert_eq!(tc.a_e2, dmatrix![0.0; -1.0; 0.0]);
        assert_eq!(tc.g_cal2, dmatrix![0.0, 0.0, 1.0]);
        // With e2 = 0 and δ2 = 0 the actuation channel is the direct coupling again.
        assert_eq!(&tc.a0 + &tc.a_d2, ic.a);
    }

    #[test]
    fn a_multi_port_loop_recovers_g1_and_g2_and_rebuilds_a() {
        // Plant with n1 = 3, controller with n2 = 2, m = 2, non-trivial G's.
        use hamnet::ph::LinearPh;
        let plant = LinearPh::new(
            dmatrix![0.0, 1.0, 0.0; -1.0, 0.0, 0.5; 0.0, -0.5, 0.0],
            DMatrix::from_diagonal(&dvector![0.1, 0.2, 0.3]),
            dmatrix![1.0, 0.0; 0.5, 2.0; 0.0, -1.0],
            DMatrix::from_diagonal(&dvector![1.0, 2.0, 3.0]),
        )
        .unwrap();
        let ctrl = LinearPh::new(
            dmatrix![0.0, 0.3; -0.3, 0.0],
            DMatrix::identity(2, 2),
            dmatrix![1.0, 0.2; -0.4, 1.5],
            DMatrix::from_diagonal(&dvector![2.0, 0.5]),
        )
        .unwrap();
        let ic = Interconnection::new(&plant, &ctrl).unwrap();
        let tc = TwoChannelMatrices::new(&ic);
        assert_eq!(tc.g1, dmatrix![1.0, 0.0; 0.5, 2.0; 0.0, -1.0]);
        assert_eq!(tc.g2, dmatrix![1.0, 0.2; -0.4, 1.5]);
        assert!((&tc.a0 + &tc.a_d2 - &ic.a).amax() < 1e-15);
        assert!(tc.a0.view((0, 3), (3, 2)).iter().all(|v| *v == 0.0));
        assert!(tc.a0.view((3, 0), (2, 3)).iter().all(|v| *v == 0.0));
    }

    proptest! {
        /// The "reduces to today's LMI" requirement: the generic builder with the single
        /// sensor channel and A_direct = A is lmi::full_xi (and lmi::reduced_xi).
        #[test]
        fn the_builder_with_the_actuation_channel_removed_is_todays_full_xi(
            seed in proptest::collection::vec(-1.0..1.0f64, 20),
            sigma in 0.0..3.0f64, delta in 0.01..1.0f64, c in -1.0..1.0f64,
        ) {
            let ic = crate::table1::paper_interconnection();
            let d = Decision { p: spd(&seed, 3, 0.1), q: spd(&seed[5..], 3, 0.1), omega: spd(&seed[11..], 1, 0.1) };
            let par = Params { sigma, delta_max: delta };
            let today = crate::lmi::full_xi(&ic, &hess(c), par, &d);
            let ours = one_channel_full_xi(&ic, &hess(c), par, &d);
            // Bit for bit: the same floating-point operations in the same order.
            prop_assert_eq!(ours, today);
            let today_r = crate::lmi::reduced_xi(&ic, &hess(c), par, &d);
            let ours_r = one_channel_reduced_xi(&ic, &hess(c), par, &d);
            prop_assert_eq!(ours_r, today_r);
        }

        /// Exact Schur complement: reduced = Ξ_rest − C(blockdiag(−12Q1, −12Q2))⁻¹Cᵀ.
        #[test]
        fn the_two_channel_reduced_matrix_is_the_schur_complement_of_both_nu_blocks(
            seed in proptest::collection::vec(-1.0..1.0f64, 20),
            s1 in 0.0..3.0f64, s2 in 0.0..3.0f64, d1 in 0.01..1.0f64, d2 in 0.01..1.0f64,
            c in -1.0..1.0f64,
        ) {
            let tc = TwoChannelMatrices::new(&crate::table1::paper_interconnection());
            let d = decision(&seed);
            let (p1, p2) = (Params { sigma: s1, delta_max: d1 }, Params { sigma: s2, delta_max: d2 });
            let full = full_xi(&tc, &hess(c), p1, p2, &d);
            // ψ = (w 0..3, w_d1 3..6, ν1 6..9, w_d2 9..12, ν2 12..15, e1 15, e2 16)
            let keep: Vec<usize> = (0..6).chain(9..12).chain(15..17).collect();
            let nus: Vec<usize> = (6..9).chain(12..15).collect();
            let rest = full.select_rows(&keep).select_columns(&keep);
            let cnu = full.select_rows(&keep).select_columns(&nus);
            let nu = full.select_rows(&nus).select_columns(&nus);
            let schur = rest - &cnu * nu.try_inverse().unwrap() * cnu.transpose();
            let reduced = reduced_xi(&tc, &hess(c), p1, p2, &d);
            prop_assert!((schur - &reduced).amax() < 1e-9 * (1.0 + reduced.amax()));
        }
    }

    proptest! {
        /// A second, independent reduction: on the subspace w_d2 = ν2 = w, e2 = 0 (the
        /// actuation channel carrying the current value exactly) the two-channel Ξ is
        /// today's Ξ(P, Q1, Ω1) plus σ2𝒢2ᵀΩ2𝒢2 on (w, w) plus δ2M² MᵀQ2M, M today's M:
        /// channel 2's Wirtinger terms vanish and A0 + A_d2 = A.
        #[test]
        fn on_the_direct_actuation_subspace_the_two_channel_xi_is_todays_plus_the_q2_terms(
            seed in proptest::collection::vec(-1.0..1.0f64, 20),
            s1 in 0.0..3.0f64, s2 in 0.0..3.0f64, d1 in 0.01..1.0f64, d2 in 0.01..1.0f64,
            c in -1.0..1.0f64,
        ) {
            let ic = crate::table1::paper_interconnection();
            let tc = TwoChannelMatrices::new(&ic);
            let d = decision(&seed);
            let (p1, p2) = (Params { sigma: s1, delta_max: d1 }, Params { sigma: s2, delta_max: d2 });
            let two = full_xi(&tc, &hess(c), p1, p2, &d);
            // E: (w, w_d1, ν1, e1) ↦ (w, w_d1, ν1, w_d2 = w, ν2 = w, e1, e2 = 0).
            let mut e = DMatrix::zeros(17, 10);
            for i in 0..3 {
                for (row, col) in [(0, 0), (3, 3), (6, 6), (9, 0), (12, 0)] {
                    e[(row + i, col + i)] = 1.0;
                }
            }
            e[(15, 9)] = 1.0;
            let restricted = e.transpose() * two * &e;
            let one = Decision { p: d.p.clone(), q: d.q1.clone(), omega: d.omega1.clone() };
            let today = crate::lmi::full_xi(&ic, &hess(c), p1, &one);
            let mut m = DMatrix::zeros(3, 10);
            m.view_mut((0, 0), (3, 3)).copy_from(&(hess(c) * &ic.a));
            m.view_mut((0, 3), (3, 3)).copy_from(&(hess(c) * &ic.a_d));
            m.view_mut((0, 9), (3, 1)).copy_from(&(hess(c) * &ic.a_e));
            let mut expected = today + m.transpose() * &d.q2 * &m * (d2 * d2);
            let gog = tc.g_cal2.transpose() * &d.omega2 * &tc.g_cal2 * s2;
            let w = expected.view((0, 0), (3, 3)) + gog;
            expected.view_mut((0, 0), (3, 3)).copy_from(&w);
            prop_assert!((&restricted - &expected).amax() < 1e-10 * (1.0 + expected.amax()));
        }
    }

    proptest! {
        /// The derivation end to end, from the physical loop rather than from the
        /// matrices: at any state ξ and any w_d1, w_d2, ν1, ν2, e1, e2, with ξ̇ from the
        /// plant's and controller's own dynamics under u1 = −(G2ᵀ∇H2(t−δ2) + e2) and
        /// u2 = G1ᵀ∇H1(t−δ1) + e1, ψᵀΞψ equals
        /// V̇1 + Σ δ_iM²ẇᵀQ_iẇ − Σ Wirtinger_i + Σ (σ_i y_diᵀΩ_i y_di − e_iᵀΩ_i e_i),
        /// with Ξ at the exact Hessian ∇²H(ξ).
        #[test]
        fn psi_xi_psi_is_the_derivative_bound_of_the_physical_two_channel_loop(
            seed in proptest::collection::vec(-1.0..1.0f64, 20),
            st in proptest::collection::vec(-3.0..3.0f64, 3),
            v in proptest::collection::vec(-2.0..2.0f64, 14),
            s1 in 0.0..3.0f64, s2 in 0.0..3.0f64, d1 in 0.01..1.0f64, d2 in 0.01..1.0f64,
        ) {
            use hamnet::ph::{LinearPh, Pendulum, PortHamiltonian};
            let plant = Pendulum::new(0.1).unwrap();
            let ctrl = LinearPh::spring_damper(3.0, 1.0).unwrap();
            let tc = TwoChannelMatrices::new(&Interconnection::new(&plant, &ctrl).unwrap());
            let d = decision(&seed);
            let (x1, x2) = (&st[..2], &st[2..]);
            let (mut g1v, mut g2v) = (vec![0.0; 2], vec![0.0; 1]);
            plant.gradient(x1, &mut g1v);
            ctrl.gradient(x2, &mut g2v);
            let w = dvector![g1v[0], g1v[1], g2v[0]];
            let hs = DMatrix::from_diagonal(&dvector![
                plant.hessian(x1)[(0, 0)], plant.hessian(x1)[(1, 1)], ctrl.hessian(x2)[(0, 0)]
            ]);
            prop_assert_eq!(plant.hessian(x1)[(0, 1)], 0.0);
            let vec3 = |k: usize| dvector![v[k], v[k + 1], v[k + 2]];
            let (wd1, nu1, wd2, nu2) = (vec3(0), vec3(3), vec3(6), vec3(9));
            let (e1, e2) = (v[12], v[13]);
            let (gp, gc) = (plant.input_matrix(x1), ctrl.input_matrix(x2));
            let yd1 = (gp.transpose() * wd1.rows(0, 2))[0]; // y1(t − δ1)
            let yd2 = (gc.transpose() * wd2.rows(2, 1))[0]; // y2(t − δ2)
            let (mut dx1, mut dx2) = (vec![0.0; 2], vec![0.0; 1]);
            plant.dynamics(x1, &[-(yd2 + e2)], &mut dx1);
            ctrl.dynamics(x2, &[yd1 + e1], &mut dx2);
            let xdot = dvector![dx1[0], dx1[1], dx2[0]];
            let wdot = &hs * &xdot;
            let quad = |a: &nalgebra::DVector<f64>, m: &DMatrix<f64>| (a.transpose() * m * a)[0];
            let v1dot = w.dot(&xdot) + 2.0 * (w.transpose() * &d.p * &wdot)[0];
            let wirt = |wd: &nalgebra::DVector<f64>, nu: &nalgebra::DVector<f64>, q: &DMatrix<f64>| {
                quad(&(&w - wd), q) + 3.0 * quad(&(&w + wd - nu * 2.0), q)
            };
            let bound = v1dot
                + d1 * d1 * quad(&wdot, &d.q1)
                + d2 * d2 * quad(&wdot, &d.q2)
                - wirt(&wd1, &nu1, &d.q1)
                - wirt(&wd2, &nu2, &d.q2)
                + s1 * yd1 * d.omega1[(0, 0)] * yd1 - e1 * d.omega1[(0, 0)] * e1
                + s2 * yd2 * d.omega2[(0, 0)] * yd2 - e2 * d.omega2[(0, 0)] * e2;
            let mut psi = nalgebra::DVector::zeros(17);
            for (k, part) in [&w, &wd1, &nu1, &wd2, &nu2].into_iter().enumerate() {
                psi.rows_mut(3 * k, 3).copy_from(part);
            }
            psi[15] = e1;
            psi[16] = e2;
            let (p1, p2) = (Params { sigma: s1, delta_max: d1 }, Params { sigma: s2, delta_max: d2 });
            let xi = full_xi(&tc, &hs, p1, p2, &d);
            let form = quad(&psi, &xi);
            prop_assert!((form - bound).abs() < 1e-9 * (1.0 + bound.abs()), "{} vs {}", form, bound);
        }
    }

    #[test]
    fn the_two_channel_xi_has_the_derived_blocks() {
        // Θ₀ blocks written out by hand for the pendulum at the vertex cos q = 1, with
        // δ1M = δ2M chosen tiny so that the quadratic term is negligible (≤ 1e-10).
        let tc = TwoChannelMatrices::new(&crate::table1::paper_interconnection());
        let seed: Vec<f64> = (0..20).map(|k| ((k * 7 % 11) as f64 - 5.0) / 5.0).collect();
        let d = decision(&seed);
        let tiny = Params {
            sigma: 0.7,
            delta_max: 1e-6,
        };
        let act = Params {
            sigma: 0.2,
            delta_max: 1e-6,
        };
        let h = hess(1.0);
        let xi = full_xi(&tc, &h, tiny, act, &d);
        let blk = |r: usize, c: usize, nr: usize, nc: usize| xi.view((r, c), (nr, nc)).into_owned();
        let hp = &h * &d.p;
        let a0 = &tc.a0;
        let close = |a: DMatrix<f64>, b: DMatrix<f64>| assert!((&a - &b).amax() < 1e-9, "{a}{b}");
        close(
            blk(0, 0, 3, 3),
            (a0 + a0.transpose()) * 0.5 + a0.transpose() * &hp + hp.transpose() * a0
                - &d.q1 * 4.0
                - &d.q2 * 4.0,
        );
        close(
            blk(3, 0, 3, 3),
            tc.a_d1.transpose() * &hp + tc.a_d1.transpose() * 0.5 - &d.q1 * 2.0,
        );
        close(
            blk(9, 0, 3, 3),
            tc.a_d2.transpose() * &hp + tc.a_d2.transpose() * 0.5 - &d.q2 * 2.0,
        );
        close(
            blk(3, 3, 3, 3),
            &d.q1 * -4.0 + tc.g_cal1.transpose() * &d.omega1 * &tc.g_cal1 * 0.7,
        );
        close(
            blk(9, 9, 3, 3),
            &d.q2 * -4.0 + tc.g_cal2.transpose() * &d.omega2 * &tc.g_cal2 * 0.2,
        );
        close(blk(6, 0, 3, 3), &d.q1 * 6.0);
        close(blk(6, 3, 3, 3), &d.q1 * 6.0);
        close(blk(6, 6, 3, 3), &d.q1 * -12.0);
        close(blk(12, 0, 3, 3), &d.q2 * 6.0);
        close(blk(12, 9, 3, 3), &d.q2 * 6.0);
        close(blk(12, 12, 3, 3), &d.q2 * -12.0);
        close(blk(9, 3, 3, 3), DMatrix::zeros(3, 3)); // no w_d1–w_d2 coupling in Θ₀
        close(blk(12, 6, 3, 3), DMatrix::zeros(3, 3)); // ν1, ν2 uncoupled
        close(
            blk(15, 0, 1, 3),
            tc.a_e1.transpose() * &hp + tc.a_e1.transpose() * 0.5,
        );
        close(
            blk(16, 0, 1, 3),
            tc.a_e2.transpose() * &hp + tc.a_e2.transpose() * 0.5,
        );
        close(blk(15, 15, 1, 1), -&d.omega1);
        close(blk(16, 16, 1, 1), -&d.omega2);
        close(blk(16, 15, 1, 1), DMatrix::zeros(1, 1));
    }

    #[test]
    fn the_two_channel_xi_is_matrix_convex_in_the_hessian() {
        // Ξ(½(H1+H2)) ⪯ ½Ξ(H1) + ½Ξ(H2), full and reduced: the vertices suffice.
        let tc = TwoChannelMatrices::new(&crate::table1::paper_interconnection());
        let seed: Vec<f64> = (0..20).map(|k| ((k * 5 % 13) as f64 - 6.0) / 6.0).collect();
        let d = decision(&seed);
        let (p1, p2) = (
            Params {
                sigma: 0.3,
                delta_max: 0.4,
            },
            Params {
                sigma: 0.1,
                delta_max: 0.7,
            },
        );
        type Builder = fn(
            &TwoChannelMatrices,
            &DMatrix<f64>,
            ChannelParams,
            ChannelParams,
            &TwoChannelDecision,
        ) -> DMatrix<f64>;
        for f in [full_xi as Builder, reduced_xi as Builder] {
            for (a, b) in [(-1.0, 1.0), (-1.0, 0.2), (0.3, 1.0)] {
                let mid = f(&tc, &hess(0.5 * (a + b)), p1, p2, &d);
                let avg = (f(&tc, &hess(a), p1, p2, &d) + f(&tc, &hess(b), p1, p2, &d)) * 0.5;
                assert!(min_eigenvalue(&(avg - mid)) >= -1e-10);
            }
        }
    }
}
