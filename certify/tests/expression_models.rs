//! Certificates of `kind = "ph"` models: the Hessian polytope comes from interval bounds
//! of the symbolic Hessian, and a verdict says what the model lets it prove.

use certify::certificate::{check_scenario, problem_of};
use certify::search::max_sigma;
use certify::{CertifyError, Form, Verdict};
use hamnet::{Condition, Scenario, PAPER_SCENARIO};

const PENDULUM_PH: &str = include_str!("../../scenarios/pendulum-ph.toml");
const DUFFING: &str = include_str!("../../scenarios/duffing.toml");

fn scenario(text: &str, overrides: &[&str]) -> Scenario {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(text, &o).unwrap()
}

#[test]
fn the_pendulum_as_an_expression_has_the_built_in_pendulums_certified_sigma_max() {
    for condition in [Condition::Global, Condition::Local] {
        let (a, _) = problem_of(&scenario(PAPER_SCENARIO, &[]), condition).unwrap();
        let (b, _) = problem_of(&scenario(PENDULUM_PH, &[]), condition).unwrap();
        assert_eq!(a.vertices, b.vertices, "the same Hessian polytope");
        let deltas = [0.1, 0.3, 0.5];
        let sa = max_sigma(&a, &deltas, Form::Xi, 1e-3).unwrap();
        let sb = max_sigma(&b, &deltas, Form::Xi, 1e-3).unwrap();
        for (x, y) in sa.iter().zip(&sb) {
            assert_eq!(
                x.sigma_max, y.sigma_max,
                "{condition:?} at δ_M = {}",
                x.delta_max
            );
        }
    }
}

#[test]
fn a_hardening_spring_is_refused_globally_and_certified_on_a_box() {
    let e = problem_of(&scenario(DUFFING, &[]), Condition::Global).unwrap_err();
    let CertifyError::Unsupported(why) = e else {
        panic!("expected Unsupported, got {e:?}");
    };
    assert!(why.contains("∂²H/∂x² ∈ [1, inf]"), "{why}");
    let s = scenario(DUFFING, &[]);
    let r = check_scenario(&s, Condition::Region, Form::Xi).unwrap();
    assert_eq!(r.verdict, Verdict::Certified);
    assert!(r.region.is_some(), "a regional report");
    assert_eq!(
        r.x0_inside,
        Some(true),
        "V(x0) = {:?} vs c = {:?}",
        r.v_x0,
        r.roa_level
    );
    // The Duffing energy is convex with its minimum at 0: convergence to ∇H = 0 in the
    // box is convergence to the origin, and the verdict says so.
    assert!(
        r.proves.starts_with("asymptotic stability of ξ = 0"),
        "{}",
        r.proves
    );
}

#[test]
fn a_regional_verdict_claims_the_origin_only_when_the_model_shows_it_is_the_only_equilibrium() {
    let inside = |q: f64| {
        let s = scenario(
            PENDULUM_PH,
            &[
                "certify.condition=\"region\"",
                &format!("certify.region={{q=[-{q},{q}]}}"),
                "trigger.sigma=0.05",
            ],
        );
        check_scenario(&s, Condition::Region, Form::Xi)
            .unwrap()
            .proves
    };
    assert!(inside(2.6).starts_with("asymptotic stability of ξ = 0"));
    // A box that holds the upright equilibria q = ±π.
    assert!(inside(3.5).contains("does not show that 0 is the only one"));
}
