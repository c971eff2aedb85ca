use super::*;
use crate::ph::{power_balance, Pendulum};
use proptest::prelude::*;

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn m(rows: &[&[f64]]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, k| rows[i][k])
}

fn build(
    states: &[&str],
    h: &str,
    params: &[(&str, f64)],
    j: DMatrix<f64>,
    r: DMatrix<f64>,
    g: DMatrix<f64>,
) -> Result<ExpressionPh, ExpressionPhError> {
    let states = names(states);
    let params: BTreeMap<String, f64> = params.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    ExpressionPh::new(&ExpressionSpec {
        role: "Plant",
        states: &states,
        hamiltonian: h,
        params: &params,
        j,
        r,
        g,
        units: &[],
        output_unit: "",
        energy_unit: "",
    })
}

fn pendulum(zeta: f64) -> ExpressionPh {
    build(
        &["q", "p"],
        "p^2/2 + 1 - cos(q)",
        &[],
        m(&[&[0.0, 1.0], &[-1.0, 0.0]]),
        m(&[&[0.0, 0.0], &[0.0, zeta]]),
        m(&[&[0.0], &[1.0]]),
    )
    .unwrap()
}

fn duffing() -> ExpressionPh {
    build(
        &["x", "p"],
        "p^2/(2*mass) + k*x^2/2 + k3*x^4/4",
        &[("mass", 1.0), ("k", 1.0), ("k3", 0.5)],
        m(&[&[0.0, 1.0], &[-1.0, 0.0]]),
        m(&[&[0.0, 0.0], &[0.0, 0.2]]),
        m(&[&[0.0], &[1.0]]),
    )
    .unwrap()
}

fn box_of(v: &[Option<(f64, f64)>]) -> StateBox {
    StateBox(v.to_vec())
}

#[test]
fn the_pendulum_as_an_expression_has_the_built_in_pendulums_bounds() {
    let e = pendulum(0.1);
    let b = Pendulum::new(0.1).unwrap();
    assert_eq!(e.hessian_bounds(), b.hessian_bounds());
    assert_eq!(e.constant_structure(), b.constant_structure());
    assert!(matches!(e.energy_shape(), EnergyShape::CriticalSet(_)));
}

#[test]
fn a_hardening_spring_has_no_global_hessian_bound_but_one_on_a_box() {
    let d = duffing();
    let g = d.hessian_bounds();
    assert_eq!(g.lower[(0, 0)], 1.0);
    assert_eq!(g.upper[(0, 0)], f64::INFINITY);
    assert_eq!(
        g.unbounded_entries(d.states()),
        vec!["∂²H/∂x² ∈ [1, inf]".to_string()]
    );
    // k + 3 k3 x² over |x| ≤ 2: [1, 7].
    let b = d.hessian_bounds_in(&box_of(&[Some((-2.0, 2.0)), None]));
    assert_eq!(b.lower[(0, 0)], 1.0);
    assert!(b.upper[(0, 0)] >= 7.0 && b.upper[(0, 0)] < 7.0 + 1e-9);
    assert_eq!((b.lower[(1, 1)], b.upper[(1, 1)]), (1.0, 1.0));
    // Strongly convex: radially unbounded with its only minimum at 0.
    assert_eq!(d.energy_shape(), EnergyShape::Proper);
}

#[test]
fn the_level_inside_a_box_is_the_least_energy_on_its_faces() {
    // Faces x = ±1 of the Duffing box: min H = 1/2 + 0.5/4 = 0.625 (at p = 0).
    let c = duffing()
        .level_inside(&box_of(&[Some((-1.0, 1.0)), None]))
        .unwrap();
    assert!(c <= 0.625 && c > 0.625 - 1e-6, "{c}");
    // The pendulum: |q| < a needs H < 1 − cos a, exactly as the built-in model says.
    let bx = box_of(&[Some((-1.875, 1.875)), None]);
    let e = pendulum(0.1).level_inside(&bx).unwrap();
    let built_in = Pendulum::new(0.1).unwrap().level_inside(&bx).unwrap();
    assert!(e <= built_in && e > built_in - 1e-6, "{e} vs {built_in}");
}

#[test]
fn the_origin_is_the_only_equilibrium_inside_a_box_short_of_the_upright_position() {
    let e = pendulum(0.1);
    assert!(e.only_critical_point_is_origin(&box_of(&[Some((-2.6, 2.6)), None])));
    assert!(!e.only_critical_point_is_origin(&box_of(&[Some((-3.5, 3.5)), None])));
    assert!(duffing().only_critical_point_is_origin(&StateBox::unbounded(2)));
}

#[test]
fn bad_models_are_refused_with_the_key_and_the_column() {
    let j = || m(&[&[0.0, 1.0], &[-1.0, 0.0]]);
    let r = || m(&[&[0.0, 0.0], &[0.0, 0.1]]);
    let g = || m(&[&[0.0], &[1.0]]);
    let e = build(&["q", "p"], "p^2/2 + 1 - cos(z)", &[], j(), r(), g()).unwrap_err();
    assert_eq!(e.key, "hamiltonian");
    assert!(
        e.message.starts_with("column 17: unknown name `z`"),
        "{}",
        e.message
    );
    let e = build(&["q", "p"], "p^2/2 + (1 - cos(q)", &[], j(), r(), g()).unwrap_err();
    assert!(
        e.message.starts_with("column 20: expected `)`"),
        "{}",
        e.message
    );
    let e = build(&["q", "p"], "p^2/2 + log(q^2)", &[], j(), r(), g()).unwrap_err();
    assert!(
        e.message.contains("singularity") && e.message.contains("column 9"),
        "{}",
        e.message
    );
    let e = build(&["q", "p"], "sqrt(q^2 + p^2)", &[], j(), r(), g()).unwrap_err();
    assert!(
        e.message.contains("∂H/∂q is NaN at the equilibrium 0"),
        "{}",
        e.message
    );
    let e = build(&["q", "p"], "(q - 1)^2 + p^2", &[], j(), r(), g()).unwrap_err();
    assert!(
        e.message.contains("not an equilibrium: ∂H/∂q = -2"),
        "{}",
        e.message
    );
    let e = build(
        &["q", "p"],
        "q^2 + p^2",
        &[],
        m(&[&[0.0, 1.0], &[1.0, 0.0]]),
        r(),
        g(),
    )
    .unwrap_err();
    assert_eq!(e.key, "j");
    let e = build(
        &["q", "p"],
        "q^2 + p^2",
        &[],
        j(),
        m(&[&[0.0, 0.0], &[0.0, -1.0]]),
        g(),
    )
    .unwrap_err();
    assert_eq!(e.key, "r");
    let e = build(&["q", "p"], "q^2 + p^2", &[], j(), r(), m(&[&[1.0]])).unwrap_err();
    assert_eq!(e.key, "g");
    let e = build(&["q", "p", "z"], "q^2 + p^2", &[], j(), r(), g()).unwrap_err();
    assert_eq!(e.key, "j");
    let e = build(&["q", "q"], "q^2", &[], j(), r(), g()).unwrap_err();
    assert_eq!(
        (e.key, e.message.as_str()),
        ("states", "`q` is named twice")
    );
    let e = build(&["q", "p"], "q^2 + p^2", &[("q", 1.0)], j(), r(), g()).unwrap_err();
    assert_eq!(e.key, "params");
}

#[test]
fn signed_zeros_and_tiny_energies_match_the_built_in_pendulum() {
    let e = pendulum(0.1);
    let b = Pendulum::new(0.1).unwrap();
    for x in [[1e-5, 1e-9], [0.0, -0.0], [-0.0, 0.0], [0.3, 0.1]] {
        for u in [0.0, -0.0, 1.0] {
            let (mut de, mut db) = ([0.0; 2], [0.0; 2]);
            let he = e.dynamics_and_energy(&x, &[u], &mut de);
            let hb = b.dynamics_and_energy(&x, &[u], &mut db);
            assert_eq!(he.to_bits(), hb.to_bits(), "H at {x:?}");
            assert_eq!(
                de.map(f64::to_bits),
                db.map(f64::to_bits),
                "ẋ at {x:?}, u = {u}"
            );
        }
    }
}

proptest! {
    #[test]
    fn the_pendulum_as_an_expression_moves_exactly_like_the_built_in_one(q in -10.0..10.0f64, p in -10.0..10.0f64, u in -10.0..10.0f64) {
        let e = pendulum(0.1);
        let b = Pendulum::new(0.1).unwrap();
        let (mut de, mut db) = ([0.0; 2], [0.0; 2]);
        let he = e.dynamics_and_energy(&[q, p], &[u], &mut de);
        let hb = b.dynamics_and_energy(&[q, p], &[u], &mut db);
        prop_assert_eq!(de.map(f64::to_bits), db.map(f64::to_bits));
        // p²/2 + 1 − cos q is evaluated as p²/2 + (1 − cos q), the built-in order.
        prop_assert_eq!(he.to_bits(), hb.to_bits());
        let (mut ye, mut yb) = ([0.0], [0.0]);
        e.output(&[q, p], &mut ye);
        b.output(&[q, p], &mut yb);
        prop_assert_eq!(ye.map(f64::to_bits), yb.map(f64::to_bits));
        prop_assert_eq!(e.hessian(&[q, p]), b.hessian(&[q, p]));
    }

    #[test]
    fn power_balance_holds_for_a_hardening_spring(x in -3.0..3.0f64, p in -3.0..3.0f64, u in -3.0..3.0f64) {
        let d = duffing();
        let (res, scale) = power_balance::residual(&d, &[x, p], &[u]);
        prop_assert!(res.abs() <= 1e-12 * scale);
        let fast = { let mut v = [0.0; 2]; d.dynamics(&[x, p], &[u], &mut v); v };
        let slow = crate::ph::matrix_form_dynamics(&d, &[x, p], &[u]);
        prop_assert!((fast[0] - slow[0]).abs() < 1e-12 && (fast[1] - slow[1]).abs() < 1e-12 * (1.0 + slow[1].abs()));
    }

    #[test]
    fn the_hessian_stays_inside_its_box_bounds(x in -2.0..2.0f64, p in -50.0..50.0f64) {
        let d = duffing();
        let b = d.hessian_bounds_in(&box_of(&[Some((-2.0, 2.0)), None]));
        let h = d.hessian(&[x, p]);
        for i in 0..2 { for k in 0..2 {
            prop_assert!(b.lower[(i, k)] <= h[(i, k)] && h[(i, k)] <= b.upper[(i, k)]);
        }}
    }
}
