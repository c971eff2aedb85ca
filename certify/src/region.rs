//! Regional certificates: the LMI on the Hessian polytope of a box of the plant's state,
//! and a certified region of attraction {V ≤ c} inside the box (docs/regional-certificates.md).
//!
//! Why it proves what it says: with the LMI feasible at every vertex of the box's Hessian
//! polytope, V̇ < 0 (for ψ ≠ 0) whenever the state is in the box. V ≥ H because P ⪰ 0 and
//! the Lyapunov–Krasovskii terms are ≥ 0, and the model's `level_inside` gives a c such
//! that the component of {H ≤ c} around 0 lies in the box. From a state with V < c (a
//! constant initial history: the integral terms vanish, V(x0) = H(x0) + ∇H(x0)ᵀP∇H(x0))
//! the state can never leave the box — it would first have to reach H = c > V — so V keeps
//! decreasing and the trajectory converges to {∇H = 0} inside the box, i.e. to ξ = 0.

use crate::check::{check, CertifyError, CheckResult, Form, Problem, Verdict};
use crate::lmi::Params;
use hamnet::ph::{PortHamiltonian, StateBox};
use hamnet::Scenario;
use nalgebra::DVector;

/// A regional check's outcome: the box, the level and where x0 is.
#[derive(Debug, Clone)]
pub struct RegionOutcome {
    /// The LMI result on the box's vertices (P, Q, Ω when a point was returned).
    pub check: CheckResult,
    /// The problem it was posed as (the box's vertices).
    pub problem: Problem,
    /// The plant's box.
    pub plant_box: StateBox,
    /// The certified level c: {V ≤ c} lies in the box.
    pub level: f64,
    /// V(x0) = H(x0) + ∇H(x0)ᵀP∇H(x0) with the returned P (NaN without a point).
    pub v_x0: f64,
    /// Whether the box was searched for (no `certify.region` given).
    pub searched: bool,
    /// Whether the plant's part of x0 lies in the box.
    pub x0_in_box: bool,
}

impl RegionOutcome {
    /// x0 is in the certified region of attraction: certified, x0 in the box, V(x0) < c.
    pub fn x0_inside(&self) -> bool {
        self.check.verdict == Verdict::Certified && self.x0_in_box && self.v_x0 < self.level
    }
}

/// ∇H(x0) of the loop (plant then controller).
fn gradient_at(s: &Scenario) -> Result<DVector<f64>, CertifyError> {
    let plant = s.build_plant()?;
    let controller = s.build_controller()?;
    let n1 = plant.state_dim();
    let x0 = &s.experiment.x0;
    let mut w = vec![0.0; x0.len()];
    plant.gradient(&x0[..n1], &mut w[..n1]);
    controller.gradient(&x0[n1..], &mut w[n1..]);
    Ok(DVector::from_vec(w))
}

/// V(x0) for a decision's P: H(x0) + ∇H(x0)ᵀP∇H(x0).
pub fn v_at_x0(s: &Scenario, p: &nalgebra::DMatrix<f64>) -> Result<f64, CertifyError> {
    let plant = s.build_plant()?;
    let controller = s.build_controller()?;
    let n1 = plant.state_dim();
    let x0 = &s.experiment.x0;
    let w = gradient_at(s)?;
    let h = plant.hamiltonian(&x0[..n1]) + controller.hamiltonian(&x0[n1..]);
    Ok(h + (w.transpose() * p * &w)[(0, 0)])
}

/// ∇H = (∇H1, ∇H2) vanishes with the plant in `b` only at 0: the plant shows it for the
/// box, the controller for its whole state space.
fn only_equilibrium(
    plant: &dyn PortHamiltonian,
    controller: &dyn PortHamiltonian,
    b: &StateBox,
) -> bool {
    plant.only_equilibrium_in(b)
        && (controller.energy_shape() == hamnet::ph::EnergyShape::Proper
            || controller.only_equilibrium_in(&StateBox::unbounded(controller.state_dim())))
}

/// The level c with {V ≤ c} inside the box: the plant's level of H1, lowered by how
/// negative H2 can be (V ≥ H1 + H2 ≥ H1 + inf H2; a controller without a lower bound on
/// its energy gives no level).
pub fn certified_level(
    plant: &dyn PortHamiltonian,
    controller: &dyn PortHamiltonian,
    b: &StateBox,
) -> f64 {
    let h2_floor = controller.energy_lower_bound().unwrap_or(f64::NEG_INFINITY);
    plant.level_inside(b).unwrap_or(0.0) + h2_floor.min(0.0)
}

/// Checks the LMI on the box `b` of the plant's state.
pub fn check_on_box(
    s: &Scenario,
    base: &Problem,
    par: Params,
    form: Form,
    b: &StateBox,
    searched: bool,
) -> Result<RegionOutcome, CertifyError> {
    let plant = s.build_plant()?;
    let controller = s.build_controller()?;
    crate::certificate::require_bounded_hessians(
        s,
        &plant.hessian_bounds_in(b),
        &controller.hessian_bounds(),
        Some(b),
    )?;
    let vertices = hamnet::interconnection::region_vertices(&plant, &controller, b);
    let pb = base.clone().on_region(
        vertices,
        gradient_at(s)?,
        only_equilibrium(&plant, &controller, b),
    );
    let r = check(&pb, par, form)?;
    let level = certified_level(&plant, &controller, b);
    let x0_in_box = b.contains(&s.experiment.x0[..plant.state_dim()]);
    let v_x0 = match &r.decision {
        Some(d) => v_at_x0(s, &d.p)?,
        None => f64::NAN,
    };
    Ok(RegionOutcome {
        check: r,
        problem: pb,
        plant_box: b.clone(),
        level,
        v_x0,
        searched,
        x0_in_box,
    })
}

/// Boxes tried by the search: symmetric in the model's region axis, from just beyond x0
/// to the axis' largest half-width, in this many steps.
pub const SEARCH_STEPS: usize = 24;

/// The regional check of a scenario: on `certify.region`, or — without one — the best of
/// a search over symmetric boxes in the model's region axis that contain x0 (the one with
/// x0 inside and the largest c − V(x0); failing that, the last certified one; failing
/// that, the widest box tried).
pub fn check_region(
    s: &Scenario,
    base: &Problem,
    par: Params,
    form: Form,
) -> Result<RegionOutcome, CertifyError> {
    if let Some(b) = s.region_box()? {
        return check_on_box(s, base, par, form, &b, false);
    }
    let plant = s.build_plant()?;
    let n1 = plant.state_dim();
    let Some((axis, widest)) = plant.region_axis() else {
        let global = plant.hessian_bounds();
        if global.lower != global.upper {
            return Err(CertifyError::Unsupported(
                "condition = \"region\" without certify.region: boxes are searched only for \
                 models that name their region axis (the built-in pendulum); give \
                 certify.region = { state = [lo, hi], … } for this model"
                    .into(),
            ));
        }
        // The Hessian is constant: the global vertices are the box's.
        return check_on_box(s, base, par, form, &StateBox::unbounded(n1), true);
    };
    let from = s.experiment.x0[axis].abs();
    let mut best: Option<RegionOutcome> = None;
    let mut last: Option<RegionOutcome> = None;
    for k in 1..=SEARCH_STEPS {
        let a = from + (widest - from) * k as f64 / SEARCH_STEPS as f64;
        let mut b = StateBox::unbounded(n1);
        b.0[axis] = Some((-a, a));
        let o = check_on_box(s, base, par, form, &b, true)?;
        if o.x0_inside() {
            let better = best
                .as_ref()
                .is_none_or(|bo| o.level - o.v_x0 > bo.level - bo.v_x0);
            if better {
                best = Some(o);
                continue;
            }
        }
        if o.check.verdict == Verdict::Certified || last.is_none() {
            last = Some(o);
        }
    }
    Ok(best.or(last).expect("the search tries at least one box"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hamnet::Condition;

    fn paper(overrides: &[&str]) -> Scenario {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Scenario::from_toml_str(hamnet::PAPER_SCENARIO, &o).unwrap()
    }

    fn outcome(s: &Scenario) -> RegionOutcome {
        let (pb, par) = crate::certificate::problem_of(s, Condition::Region).unwrap();
        check_region(s, &pb, par, Form::Xi).unwrap()
    }

    #[test]
    fn the_papers_own_experiment_is_certified_with_x0_inside_a_searched_region() {
        // h = 0.2, σ = 0.2, τM = 0.1 from x0 = (1, 1, 0): not certified by the all-vertex
        // condition (σ_max = 0.198 at δ_M = 0.3), certified regionally.
        let s = paper(&["trigger.sigma=0.2", "certify.condition=\"region\""]);
        let o = outcome(&s);
        assert_eq!(o.check.verdict, Verdict::Certified, "{}", o.check.reason);
        assert!(o.x0_inside(), "V(x0) = {} vs c = {}", o.v_x0, o.level);
        let (lo, hi) = o.plant_box.0[0].unwrap();
        assert!(lo < -1.0 && hi > 1.0 && hi < std::f64::consts::PI);
        assert!(o.searched);
    }

    #[test]
    fn a_given_box_is_used_and_its_level_bounds_the_state() {
        let s = paper(&[
            "trigger.sigma=0.2",
            "certify.condition=\"region\"",
            "certify.region={q=[-1.875,1.875]}",
        ]);
        let o = outcome(&s);
        assert!(!o.searched);
        assert!((o.level - (1.0 - 1.875f64.cos())).abs() < 1e-12);
        // V ≥ H: V(x0) is at least H(x0) = 1/2 + 1 − cos 1.
        assert!(o.v_x0 >= 0.5 + 1.0 - 1f64.cos());
    }

    #[test]
    fn a_start_too_far_out_is_not_inside_any_certified_region() {
        // x0 = (2.8, 2, 0): H(x0) = 2 + 1 − cos 2.8 > 2, above every level a box with
        // |q| < π can certify.
        let s = paper(&[
            "trigger.sigma=0.2",
            "certify.condition=\"region\"",
            "experiment.x0=[2.8,2.0,0.0]",
        ]);
        assert!(!outcome(&s).x0_inside());
    }
}
