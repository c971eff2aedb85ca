//! `kind = "ph"` models from scenario files: the pendulum written as an expression
//! reproduces the built-in one, and every example scenario keeps the power balance.

use hamnet::ph::PortHamiltonian;
use hamnet::sim::{simulate, Integrator, SimOptions};
use hamnet::{tables, Scenario, PAPER_SCENARIO};

const PENDULUM_PH: &str = include_str!("../../scenarios/pendulum-ph.toml");

const EXAMPLES: [(&str, &str); 5] = [
    ("pendulum-ph", PENDULUM_PH),
    ("duffing", include_str!("../../scenarios/duffing.toml")),
    (
        "coupled-pendulums",
        include_str!("../../scenarios/coupled-pendulums.toml"),
    ),
    ("rlc", include_str!("../../scenarios/rlc.toml")),
    (
        "saturating-controller",
        include_str!("../../scenarios/saturating-controller.toml"),
    ),
];

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

fn opts(integrator: Integrator) -> SimOptions {
    SimOptions {
        trace: true,
        ..SimOptions::with(integrator)
    }
}

#[test]
fn the_pendulum_as_an_expression_reproduces_the_built_in_pendulum() {
    let built_in = Scenario::from_toml_str(PAPER_SCENARIO, &[]).unwrap();
    let expr = Scenario::from_toml_str(PENDULUM_PH, &[]).unwrap();
    // dop853, not exact: exact sums the built-in pendulum's hand-written series and the
    // expression's tape in Taylor mode, the same terms in another order, which can end a
    // step at another degree: they agree to the tolerance, not to 1e-12 (checked below).
    for integrator in [Integrator::Dop853, Integrator::Rk4, Integrator::Grid] {
        let a = simulate(&built_in, opts(integrator)).unwrap();
        let b = simulate(&expr, opts(integrator)).unwrap();
        let (ma, mb) = (&a.metrics, &b.metrics);
        assert_eq!(ma.transmissions, mb.transmissions, "{integrator:?}");
        assert_eq!((ma.delivered, ma.dropped), (mb.delivered, mb.dropped));
        for (x, y) in [(ma.ise, mb.ise), (ma.iae, mb.iae), (ma.itae, mb.itae)] {
            assert!(close(x, y), "{integrator:?}: {x} vs {y}");
        }
        assert_eq!(a.packets.len(), b.packets.len(), "{integrator:?}");
        for (p, q) in a.packets.iter().zip(&b.packets) {
            assert_eq!(
                (p.seq, p.sample_index, p.t_applied),
                (q.seq, q.sample_index, q.t_applied),
                "{integrator:?}"
            );
        }
        let (ta, tb) = (a.trace.unwrap(), b.trace.unwrap());
        assert_eq!(
            ta.columns, tb.columns,
            "same trace columns (q, p named by the file)"
        );
        assert_eq!(ta.rows.len(), tb.rows.len());
        for (ra, rb) in ta.rows.iter().zip(&tb.rows) {
            for (x, y) in ra.iter().zip(rb) {
                assert!(close(*x, *y), "{integrator:?}: trace {x} vs {y}");
            }
        }
    }
    let a = simulate(&built_in, opts(Integrator::Exact))
        .unwrap()
        .metrics;
    let b = simulate(&expr, opts(Integrator::Exact)).unwrap().metrics;
    assert_eq!(a.transmissions, b.transmissions);
    for (x, y) in [(a.ise, b.ise), (a.iae, b.iae), (a.itae, b.itae)] {
        assert!((x - y).abs() <= 1e-9 * (1.0 + y), "exact: {x} vs {y}");
    }
}

#[test]
fn the_pendulum_as_an_expression_gives_the_papers_table_numbers() {
    let o = SimOptions::with(Integrator::Rk4);
    let a = tables::table2(PAPER_SCENARIO, o).unwrap();
    let b = tables::table2(PENDULUM_PH, o).unwrap();
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.transmissions, y.transmissions);
        assert!(close(x.ise, y.ise) && close(x.iae, y.iae) && close(x.itae, y.itae));
    }
    let a = tables::table3(PAPER_SCENARIO, o, 3).unwrap();
    let b = tables::table3(PENDULUM_PH, o, 3).unwrap();
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.transmissions, y.transmissions);
        assert!(close(x.ise.mean, y.ise.mean) && close(x.itae.max, y.itae.max));
    }
}

/// H1(T) − H1(0) = ∫ (y1ᵀu1 − ∇H1ᵀR1∇H1) dt along the simulated trajectory (trapezoid on
/// the trace grid of the exact integrator, where u1 = −y2 is continuous: the grid
/// integrator holds u1 over each dt step instead).
#[test]
fn every_example_keeps_the_power_balance_along_its_trajectory() {
    for (name, text) in EXAMPLES {
        let s = Scenario::from_toml_str(text, &["experiment.duration=5.0".into()]).unwrap();
        let plant = s.build_plant().unwrap();
        let (n, m) = (plant.state_dim(), plant.port_dim());
        let trace = simulate(&s, opts(Integrator::Exact))
            .unwrap()
            .trace
            .unwrap();
        let u_at = trace
            .columns
            .iter()
            .position(|k| k.starts_with("u1"))
            .unwrap();
        let h_at = trace.columns.iter().position(|k| k == "H1").unwrap();
        let r = plant.dissipation(&vec![0.0; n]);
        let rate = |row: &[f64]| {
            let x = &row[1..1 + n];
            let u = &row[u_at..u_at + m];
            let mut g = vec![0.0; n];
            let mut y = vec![0.0; m];
            plant.gradient(x, &mut g);
            plant.output(x, &mut y);
            let supplied: f64 = y.iter().zip(u).map(|(a, b)| a * b).sum();
            let dissipated: f64 = (0..n)
                .flat_map(|i| (0..n).map(move |k| (i, k)))
                .map(|(i, k)| g[i] * r[(i, k)] * g[k])
                .sum();
            supplied - dissipated
        };
        let mut integral = 0.0;
        for w in trace.rows.windows(2) {
            integral += 0.5 * (w[1][0] - w[0][0]) * (rate(&w[0]) + rate(&w[1]));
        }
        let first = &trace.rows[0];
        let last = trace.rows.last().unwrap();
        let change = last[h_at] - first[h_at];
        let scale = first[h_at].abs().max(1e-3);
        assert!(
            (change - integral).abs() <= 1e-6 * scale,
            "{name}: ΔH1 = {change}, ∫(yᵀu − ∇HᵀR∇H) = {integral}"
        );
    }
}

/// Every example's `exact` run is Taylor steps throughout (the expression tapes in Taylor
/// mode, an expression controller's output and dynamics from one tape run per order) and
/// agrees with DOP853 at a far tighter tolerance.
#[test]
fn every_example_runs_in_taylor_steps_and_agrees_with_a_tight_dop853() {
    for (name, text) in EXAMPLES {
        let s = Scenario::from_toml_str(text, &["experiment.duration=5.0".into()]).unwrap();
        let a = simulate(&s, SimOptions::with(Integrator::Exact)).unwrap();
        let mut tight = SimOptions::with(Integrator::Dop853);
        tight.tolerance = 1e-13;
        let b = simulate(&s, tight).unwrap();
        assert!(
            a.steps.taylor > 0 && a.steps.taylor_fallbacks == 0 && a.steps.dop853 == 0,
            "{name}: {:?}",
            a.steps
        );
        assert_eq!(a.metrics.transmissions, b.metrics.transmissions, "{name}");
        for (x, y) in [
            (a.metrics.ise, b.metrics.ise),
            (a.metrics.iae, b.metrics.iae),
            (a.metrics.itae, b.metrics.itae),
        ] {
            assert!(
                (x - y).abs() <= 1e-9 * (1.0 + y.abs()),
                "{name}: {x} vs {y}"
            );
        }
        for (x, y) in a.metrics.final_state.iter().zip(&b.metrics.final_state) {
            assert!((x - y).abs() <= 1e-8, "{name}: {x} vs {y}");
        }
    }
}

/// An energy that is smooth but not analytic — |q − ½|³ written as ((q − ½)²)^1.5, with
/// 0.75q so that 0 stays the equilibrium — has a series on one side of its kink that
/// continues analytically as (q − ½)³ on the other: a Taylor step across q = ½ (which the
/// loop started at q = 1 crosses) would sum the wrong function without any coefficient
/// blowing up (it did: the ISE 9e-4 relative off). `exact` must stop its steps short of
/// the zero of a √, log or aᵇ argument, cross the kink in DOP853 steps (which evaluate the
/// real function at every stage) and be as close to a tight DOP853 as DOP853 at its own
/// tolerance — across a kink that is not 1e-9: the third derivative jumps there, and
/// DOP853 at 1e-10 is ~5e-9 relative off in the ISE. The same for a controller whose
/// energy has a kink its state crosses (its series computed ahead by its output), with
/// the metric reading its energy too.
#[test]
fn exact_does_not_carry_a_series_across_the_kink_of_a_non_analytic_energy() {
    let controller = "controller={kind=\"ph\",states=[\"xc\"],\
        hamiltonian=\"1.5*xc^2 + ((xc + 0.5)^2)^1.5 - 0.75*xc - 0.125\",\
        j=[[0.0]],r=[[1.0]],g=[[1.0]]}";
    let kinked: [&[&str]; 3] = [
        &["plant.hamiltonian=\"p^2/2 + 1 - cos(q) + ((q - 0.5)^2)^1.5 + 0.75*q - 0.125\""],
        &["plant.hamiltonian=\"p^2/2 + 1 - cos(q) + sqrt((q - 0.5)^2)^3 + 0.75*q - 0.125\""],
        &[
            controller,
            "experiment.x0=[1.0, 1.0, -1.0]",
            "experiment.metric=\"H\"",
        ],
    ];
    for sets in kinked {
        let set = sets.join(" ");
        let overrides: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let s = Scenario::from_toml_str(PENDULUM_PH, &overrides).unwrap();
        let a = simulate(&s, SimOptions::with(Integrator::Exact)).unwrap();
        let mut tight = SimOptions::with(Integrator::Dop853);
        tight.tolerance = 1e-13;
        let b = simulate(&s, tight).unwrap();
        let d = simulate(&s, SimOptions::with(Integrator::Dop853)).unwrap();
        assert!(a.steps.taylor > 0, "{set}: {:?}", a.steps);
        assert!(
            a.steps.taylor_fallbacks > 0,
            "{set}: the kink crossed in Taylor steps"
        );
        assert_eq!(a.metrics.transmissions, b.metrics.transmissions, "{set}");
        let [ma, mb, md] = [&a.metrics, &b.metrics, &d.metrics];
        for (x, y, z) in [
            (ma.ise, mb.ise, md.ise),
            (ma.iae, mb.iae, md.iae),
            (ma.itae, mb.itae, md.itae),
        ] {
            let dop853s = (z - y).abs().max(1e-9 * (1.0 + y.abs()));
            assert!(
                (x - y).abs() <= 2.0 * dop853s,
                "{set}: {x} vs {y} (DOP853 at 1e-10: {z}; {:?})",
                a.steps
            );
        }
        for (x, y) in ma.final_state.iter().zip(&mb.final_state) {
            assert!((x - y).abs() <= 1e-7, "{set}: {x} vs {y}");
        }
    }
}
