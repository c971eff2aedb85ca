//! What `certify check` prints and writes: the report, and the certificate file a launch
//! compares with the scenario it is about to run (by hash and parameters).

use crate::check::{check, CertifyError, CheckResult, Form, Problem, Verdict};
use crate::coverage::{coverage, Coverage};
use crate::lmi::{Decision, Params};
use crate::verify::verify;
use hamnet::interconnection::Interconnection;
use hamnet::{Condition, Scenario};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The JSON report of one check (also the content of a certificate file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Certified, infeasible or undecided.
    pub verdict: Verdict,
    /// Local (Hessian at the equilibrium) or global (every vertex of the Hessian polytope).
    pub condition: Condition,
    /// What a certificate proves for this loop and condition.
    pub proves: String,
    /// The inequality imposed: `xi` (ν-eliminated Ξ) or `schur`.
    pub form: Form,
    /// Trigger threshold σ.
    pub sigma: f64,
    /// Sampling period h (s).
    pub h: f64,
    /// Minimum network delay τm (s); informative only, the LMI depends on δ_M alone.
    pub tau_min: f64,
    /// Maximum network delay τM (s).
    pub tau_max: f64,
    /// δ_M (s), the bound the LMI is checked at: h + τM, or (d+1)h + τM with at most d
    /// consecutive acknowledged losses.
    pub delta_max: f64,
    /// With loss: the most consecutive lost transmissions the certificate assumes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_consecutive_losses: Option<u64>,
    /// Worst re-verified eigenvalue margin (present when the solver returned a point).
    pub margin: Option<f64>,
    /// Clarabel's final status (`Solved`, `PrimalInfeasible`, …); in a failed Schur search, the
    /// last λ's.
    pub solver_status: String,
    /// Solver wall time (s), summed over the Schur form's λ search.
    pub solve_time_s: f64,
    /// Interior-point iterations, summed over the Schur form's λ search.
    pub iterations: u32,
    /// One sentence explaining the verdict.
    pub reason: String,
    /// Number of Hessians the LMI was imposed at (1 for the local condition).
    pub vertices: usize,
    /// The Schur form's λ that certified (absent in the xi form or when not certified).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// P of the Lyapunov–Krasovskii functional (V₁ = H + ∇Hᵀ P ∇H), row by row; only when
    /// certified.
    #[serde(rename = "P", skip_serializing_if = "Option::is_none")]
    pub p: Option<Vec<Vec<f64>>>,
    /// Q of the functional's double-integral term V₂ (the one bounded with Wirtinger's
    /// inequality), row by row; only when certified.
    #[serde(rename = "Q", skip_serializing_if = "Option::is_none")]
    pub q: Option<Vec<Vec<f64>>>,
    /// Trigger weight Ω, row by row; only when certified.
    #[serde(rename = "Omega", skip_serializing_if = "Option::is_none")]
    pub omega: Option<Vec<Vec<f64>>>,
    /// SHA-256 of the scenario's canonical TOML: what a launch compares with the scenario it runs.
    pub scenario_hash: hamnet::ScenarioHash,
    /// Version of hamnet that wrote the report.
    pub hamnet_version: String,
}

fn rows(a: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..a.nrows())
        .map(|i| (0..a.ncols()).map(|j| a[(i, j)]).collect())
        .collect()
}

fn matrix(r: &[Vec<f64>]) -> Option<DMatrix<f64>> {
    let n = r.len();
    let m = r.first()?.len();
    if r.iter().any(|row| row.len() != m) {
        return None;
    }
    Some(DMatrix::from_fn(n, m, |i, j| r[i][j]))
}

/// The problem and parameters a scenario poses.
pub fn problem_of(s: &Scenario, condition: Condition) -> Result<(Problem, Params), CertifyError> {
    let plant = s.build_plant()?;
    let controller = s.build_controller()?;
    let ic = Interconnection::new(&plant, &controller)?;
    let pb = Problem::new(ic, condition)?;
    let delta_max = match coverage(s) {
        Coverage::Covered { delta_max, .. } => delta_max,
        Coverage::NotCovered(_) => s.delta_max(),
    };
    Ok((
        pb,
        Params {
            sigma: s.trigger.sigma,
            delta_max,
        },
    ))
}

/// Checks a scenario and builds the report.
pub fn check_scenario(
    s: &Scenario,
    condition: Condition,
    form: Form,
) -> Result<Report, CertifyError> {
    let (pb, par) = problem_of(s, condition)?;
    if let Coverage::NotCovered(why) = coverage(s) {
        return Ok(not_covered(s, &pb, par, form, why));
    }
    let r = check(&pb, par, form)?;
    Ok(report(s, &pb, &r))
}

/// The report of a scenario the theorem does not cover: nothing was solved.
fn not_covered(s: &Scenario, pb: &Problem, par: Params, form: Form, why: String) -> Report {
    let (tau_min, tau_max) = s.delay_bounds();
    Report {
        verdict: Verdict::NotCovered,
        condition: pb.condition,
        proves: "nothing for this loop".into(),
        form,
        sigma: par.sigma,
        h: s.trigger.h,
        tau_min,
        tau_max,
        delta_max: par.delta_max,
        max_consecutive_losses: None,
        margin: None,
        solver_status: "not solved".into(),
        solve_time_s: 0.0,
        iterations: 0,
        reason: why,
        vertices: pb.vertices.len(),
        lambda: None,
        p: None,
        q: None,
        omega: None,
        scenario_hash: s.hash(),
        hamnet_version: env!("CARGO_PKG_VERSION").into(),
    }
}

/// Builds the report of a check of scenario `s`; P, Q, Ω are included only when certified.
pub fn report(s: &Scenario, pb: &Problem, r: &CheckResult) -> Report {
    let (tau_min, tau_max) = s.delay_bounds();
    let certified = r.verdict == Verdict::Certified;
    let dec = r.decision.as_ref().filter(|_| certified);
    Report {
        verdict: r.verdict,
        condition: pb.condition,
        proves: pb.proves().into(),
        form: r.form,
        sigma: r.params.sigma,
        h: s.trigger.h,
        tau_min,
        tau_max,
        delta_max: r.params.delta_max,
        max_consecutive_losses: match coverage(s) {
            Coverage::Covered {
                max_consecutive_losses,
                ..
            } => max_consecutive_losses,
            Coverage::NotCovered(_) => None,
        },
        margin: r.margin(),
        solver_status: r.solver_status.clone(),
        solve_time_s: r.solve_time_s,
        iterations: r.iterations,
        reason: r.reason.clone(),
        vertices: pb.vertices.len(),
        lambda: r.lambda,
        p: dec.map(|d| rows(&d.p)),
        q: dec.map(|d| rows(&d.q)),
        omega: dec.map(|d| rows(&d.omega)),
        scenario_hash: s.hash(),
        hamnet_version: env!("CARGO_PKG_VERSION").into(),
    }
}

/// Why a certificate does not cover a scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CertificateMismatch {
    /// The certificate's verdict (named) is not `certified`.
    #[error("the certificate's verdict is {0}, not certified")]
    NotCertified(&'static str),
    /// The certificate was made for a scenario with another hash.
    #[error("the certificate is for scenario {cert}, not {scenario} (the scenario changed)")]
    Scenario {
        /// Hash the certificate was made for.
        cert: String,
        /// Hash of the scenario about to run.
        scenario: String,
    },
    /// P, Q or Ω is absent, ragged or of the wrong size for this loop.
    #[error("the certificate has no P, Q, Ω")]
    Missing,
    /// P, Q, Ω fail re-verification for this scenario; carries the worst (non-positive) margin.
    #[error(
        "the certificate's P, Q, Ω do not pass re-verification for this scenario (margin {0:e})"
    )]
    Rejected(f64),
    /// The scenario cannot be put to the theorem (bad input).
    #[error("{0}")]
    Certify(#[from] CertifyError),
}

/// Re-checks a stored certificate against the scenario about to run: same hash, and its
/// P, Q, Ω re-verified from scratch (a tampered file is rejected).
pub fn confirm(cert: &Report, s: &Scenario) -> Result<f64, CertificateMismatch> {
    if cert.verdict != Verdict::Certified {
        return Err(CertificateMismatch::NotCertified(cert.verdict.name()));
    }
    if cert.scenario_hash != s.hash() {
        return Err(CertificateMismatch::Scenario {
            cert: cert.scenario_hash.to_string(),
            scenario: s.hash().to_string(),
        });
    }
    if let Coverage::NotCovered(_) = coverage(s) {
        return Err(CertificateMismatch::NotCertified(
            Verdict::NotCovered.name(),
        ));
    }
    let (pb, par) = problem_of(s, cert.condition)?;
    let d = match (&cert.p, &cert.q, &cert.omega) {
        (Some(p), Some(q), Some(o)) => Decision {
            p: matrix(p).ok_or(CertificateMismatch::Missing)?,
            q: matrix(q).ok_or(CertificateMismatch::Missing)?,
            omega: matrix(o).ok_or(CertificateMismatch::Missing)?,
        },
        _ => return Err(CertificateMismatch::Missing),
    };
    let n = pb.ic.n();
    if d.p.shape() != (n, n) || d.q.shape() != (n, n) || d.omega.shape() != (pb.ic.m, pb.ic.m) {
        return Err(CertificateMismatch::Missing);
    }
    let v = verify(&pb.ic, &pb.vertices, par, &d);
    if v.confirmed {
        Ok(v.margin)
    } else {
        Err(CertificateMismatch::Rejected(v.margin))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Scenario {
        Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &[]).unwrap()
    }

    #[test]
    fn a_fresh_certificate_is_confirmed_for_its_scenario() {
        let s = paper();
        let r = check_scenario(&s, Condition::Global, Form::Xi).unwrap();
        assert_eq!(r.verdict, Verdict::Certified);
        let margin = confirm(&r, &s).unwrap();
        assert!(margin > 0.0);
    }

    #[test]
    fn a_tampered_certificate_is_rejected_by_the_re_check() {
        let s = paper();
        let mut r = check_scenario(&s, Condition::Global, Form::Xi).unwrap();
        // Flip the sign of the controller's P entry: P is no longer positive definite.
        r.p.as_mut().unwrap()[2][2] *= -1.0;
        assert!(matches!(
            confirm(&r, &s),
            Err(CertificateMismatch::Rejected(_))
        ));
        let mut r = check_scenario(&s, Condition::Global, Form::Xi).unwrap();
        // Scale Q down: Ξ loses its negative definiteness.
        for row in r.q.as_mut().unwrap() {
            for v in row {
                *v *= 1e-3;
            }
        }
        assert!(matches!(
            confirm(&r, &s),
            Err(CertificateMismatch::Rejected(_))
        ));
        let mut r = check_scenario(&s, Condition::Global, Form::Xi).unwrap();
        r.omega = None;
        assert_eq!(confirm(&r, &s), Err(CertificateMismatch::Missing));
    }

    #[test]
    fn a_certificate_does_not_cover_a_changed_scenario() {
        let s = paper();
        let r = check_scenario(&s, Condition::Global, Form::Xi).unwrap();
        let other = Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &["trigger.sigma=0.05".into()])
            .unwrap();
        assert!(matches!(
            confirm(&r, &other),
            Err(CertificateMismatch::Scenario { .. })
        ));
        let bad = check_scenario(&s, Condition::Global, Form::Xi)
            .map(|mut r| {
                r.verdict = Verdict::Undecided;
                r
            })
            .unwrap();
        assert_eq!(
            confirm(&bad, &s),
            Err(CertificateMismatch::NotCertified("undecided"))
        );
    }
}
