use super::*;
use crate::PAPER_SCENARIO;

fn paper(overrides: &[&str]) -> Scenario {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(PAPER_SCENARIO, &o).unwrap()
}

#[test]
fn the_paper_loop_converges_by_sixty_seconds() {
    let s = paper(&["experiment.duration=60"]);
    for integ in [Integrator::Exact, Integrator::Grid] {
        let r = simulate(&s, SimOptions::with(integ)).unwrap();
        assert!(
            r.metrics.final_h1 < 1e-6,
            "{integ:?}: H1(60) = {}",
            r.metrics.final_h1
        );
    }
}

#[test]
fn grid_runs_are_bit_identical_for_the_same_seed() {
    let s = paper(&[]);
    let mut o = SimOptions::with(Integrator::Grid);
    o.trace = true;
    let a = simulate(&s, o).unwrap();
    let b = simulate(&s, o).unwrap();
    assert_eq!(a, b);
    let c = simulate(&paper(&["network.seed=2"]), o).unwrap();
    assert_ne!(a.metrics.ise.to_bits(), c.metrics.ise.to_bits());
}

#[test]
fn exact_agrees_with_an_independent_tolerance_1e_10_integration() {
    // DOP853 at tolerance 1e-10 vs RK4 at h/100 (different method, same
    // breakpoints): the indices agree to about 1e-6 when the event sequences agree.
    for o in [
        &["trigger.sigma=0.1"][..],
        &["network.delay.max=0.3", "network.seed=5"][..],
    ] {
        let s = paper(o);
        let a = simulate(&s, SimOptions::with(Integrator::Exact)).unwrap();
        let b = simulate(&s, SimOptions::with(Integrator::Rk4)).unwrap();
        assert_eq!(a.metrics.transmissions, b.metrics.transmissions);
        for (x, y) in [
            (a.metrics.ise, b.metrics.ise),
            (a.metrics.iae, b.metrics.iae),
            (a.metrics.itae, b.metrics.itae),
        ] {
            assert!((x - y).abs() < 1e-6, "{x} vs {y}");
        }
    }
}

#[test]
fn grid_agrees_with_exact_within_a_stated_tolerance_at_one_millisecond() {
    // The grid semantics differ from the continuous ones by O(dt): arrivals are moved to
    // the next grid time and each subsystem holds the other's output over a step.
    // At dt = 1 ms that is a relative difference of well under 1 % in the indices.
    let s = paper(&["network.delay.max=0.0"]);
    let a = simulate(&s, SimOptions::with(Integrator::Exact))
        .unwrap()
        .metrics;
    let b = simulate(&s, SimOptions::with(Integrator::Grid))
        .unwrap()
        .metrics;
    // Late trigger decisions (y1 ~ 1e-6) are decided by rounding-level differences, so
    // compare the event sequences only while the loop is far from rest.
    let ra = simulate(&s, SimOptions::with(Integrator::Exact))
        .unwrap()
        .packets;
    let rb = simulate(&s, SimOptions::with(Integrator::Grid))
        .unwrap()
        .packets;
    let early = |p: &Vec<PacketRecord>| -> Vec<u64> {
        p.iter()
            .filter(|p| p.t_sample < 8.0)
            .map(|p| p.sample_index)
            .collect()
    };
    assert_eq!(early(&ra), early(&rb));
    for (x, y) in [(a.ise, b.ise), (a.iae, b.iae), (a.itae, b.itae)] {
        assert!((x - y).abs() / x < 5e-3, "exact {x} vs grid {y}");
    }
}

#[test]
fn zero_sigma_transmits_every_sample() {
    let s = paper(&["trigger.sigma=0.0", "network.delay.max=0.0"]);
    let m = simulate(&s, SimOptions::default()).unwrap().metrics;
    assert_eq!(m.samples, 101);
    assert_eq!(m.transmissions, 101);
    assert_eq!(m.delivered, 101);
}

#[test]
fn stale_packets_are_dropped_only_with_long_delays() {
    let short = simulate(&paper(&["network.delay.max=0.15"]), SimOptions::default())
        .unwrap()
        .metrics;
    assert_eq!(short.dropped, 0);
    let long = paper(&["network.delay.max=0.6", "trigger.sigma=0.0"]);
    let m = simulate(&long, SimOptions::default()).unwrap().metrics;
    assert!(m.dropped > 0);
    // Packets still in flight at T are neither delivered nor dropped: at most ⌈τM/h⌉.
    let in_flight = m.transmissions - m.delivered - m.dropped;
    assert!(in_flight <= 3, "{in_flight} in flight");
}

#[test]
fn grid_arrivals_take_effect_at_the_next_grid_time() {
    assert_eq!(arrival_tick(200, 0.1, 0.001), 300);
    assert_eq!(arrival_tick(200, 0.1000001, 0.001), 301);
    assert_eq!(arrival_tick(200, 0.0, 0.001), 200);
    let mut o = SimOptions::with(Integrator::Grid);
    o.trace = true;
    let r = simulate(&paper(&[]), o).unwrap();
    for p in r.packets.iter().filter(|p| p.t_arrival <= 20.0) {
        let applied = p.t_applied.unwrap();
        assert!(applied >= p.t_arrival - 1e-12 && applied < p.t_arrival + 0.001 + 1e-12);
    }
}

#[test]
fn a_trace_has_the_documented_columns() {
    let o = SimOptions {
        trace: true,
        ..SimOptions::default()
    };
    let r = simulate(&paper(&[]), o).unwrap();
    let tr = r.trace.unwrap();
    assert_eq!(tr.columns, ["t", "q", "p", "x2", "u1", "u2", "H1"]);
    let t = tr.column("t").unwrap();
    assert_eq!(t[0], 0.0);
    assert_eq!(*t.last().unwrap(), 20.0);
    assert!(t.windows(2).all(|w| w[1] > w[0]));
    assert!(tr.to_csv().starts_with("t,q,p,x2,u1,u2,H1\n"));
}

#[test]
fn a_diverging_loop_is_reported_not_returned() {
    // Positive feedback through a negative damping is rejected by validation, so make the
    // loop diverge with a huge gain and a huge delay instead.
    let s = paper(&[
        "controller.k=1e6",
        "network.delay.kind=constant",
        "network.delay.max=0.2",
        "experiment.duration=200",
    ]);
    match simulate(&s, SimOptions::with(Integrator::Grid)) {
        Err(SimError::NonFinite { .. }) => {}
        other => panic!("expected a non-finite error, got {other:?}"),
    }
}

#[test]
fn an_exact_trace_is_on_the_dt_grid_and_matches_the_grid_run() {
    let mut o = SimOptions::with(Integrator::Exact);
    o.trace = true;
    let s = paper(&["network.delay.max=0.0"]);
    let a = simulate(&s, o).unwrap();
    o.integrator = Integrator::Grid;
    let b = simulate(&s, o).unwrap();
    let (ta, tb) = (a.trace.unwrap(), b.trace.unwrap());
    assert_eq!(ta.rows.len(), 20_001);
    assert_eq!(ta.rows.len(), tb.rows.len());
    let (qa, qb) = (ta.column("q").unwrap(), tb.column("q").unwrap());
    let worst = qa
        .iter()
        .zip(&qb)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst < 5e-3, "q differs by {worst}");
    // Tracing does not change the result.
    o.integrator = Integrator::Exact;
    o.trace = false;
    assert_eq!(simulate(&s, o).unwrap().metrics, a.metrics);
}

#[test]
fn every_integrator_runs_loss_and_the_dynamic_trigger_and_counts_what_was_lost() {
    let lossy = [
        "network.loss={kind=\"bernoulli\",p=0.3}",
        "network.ack=true",
        "trigger.kind=\"dynamic\"",
        "trigger.lambda=0.9",
        "trigger.theta=5.0",
    ];
    let s = paper(&lossy);
    let mut counts = Vec::new();
    for integ in [Integrator::Exact, Integrator::Rk4, Integrator::Grid] {
        let r = simulate(&s, SimOptions::with(integ)).unwrap();
        let m = &r.metrics;
        let lost = r.packets.iter().filter(|p| p.lost).count() as u64;
        assert_eq!(m.lost, lost, "{integ:?}");
        assert!(m.lost > 0, "{integ:?}: nothing lost at p = 0.3");
        assert!(r
            .packets
            .iter()
            .filter(|p| p.lost)
            .all(|p| p.t_applied.is_none()));
        let in_flight = m.transmissions - m.delivered - m.dropped - m.lost;
        assert!(in_flight <= 1, "{integ:?}: {in_flight} in flight");
        assert!(
            m.final_h1 < 1e-3,
            "{integ:?}: the loop still converges ({})",
            m.final_h1
        );
        counts.push((m.transmissions, m.lost));
    }
    // exact and rk4 take the same trigger decisions on this run.
    assert_eq!(counts[0], counts[1]);
}

#[test]
fn the_dynamic_trigger_sends_fewer_packets_than_the_static_rule_on_the_paper() {
    let st = simulate(&paper(&[]), SimOptions::default())
        .unwrap()
        .metrics;
    let dy = simulate(
        &paper(&[
            "trigger.kind=\"dynamic\"",
            "trigger.lambda=0.9",
            "trigger.theta=5.0",
        ]),
        SimOptions::default(),
    )
    .unwrap()
    .metrics;
    assert!(
        dy.transmissions < st.transmissions,
        "dynamic {} vs static {}",
        dy.transmissions,
        st.transmissions
    );
}

#[test]
fn every_integrator_runs_the_actuation_channel_and_the_direct_loop_is_unchanged_without_it() {
    let act = "actuation={h=0.05,sigma=0.01,delay={kind=\"uniform\",max=0.02}}";
    let s = paper(&[act]);
    let mut ises = Vec::new();
    for integ in [Integrator::Exact, Integrator::Rk4, Integrator::Grid] {
        let r = simulate(&s, SimOptions::with(integ)).unwrap();
        let a = r.metrics.actuation.expect("actuation counters");
        assert_eq!(a.samples, 401, "{integ:?}: T/h2 + 1 samples of y2");
        assert_eq!(r.actuation_packets.len() as u64, a.transmissions);
        assert!(
            r.metrics.final_h1 < 1e-3,
            "{integ:?}: {}",
            r.metrics.final_h1
        );
        ises.push(r.metrics.ise);
    }
    assert!((ises[0] - ises[2]).abs() / ises[0] < 5e-3, "{ises:?}");
    // A networked actuation with σ2 = 0 and no delay is close to the direct loop.
    let direct = simulate(&paper(&[]), SimOptions::default())
        .unwrap()
        .metrics;
    assert!(direct.actuation.is_none());
    let fast = simulate(
        &paper(&["actuation={h=0.001,sigma=0.0}", "experiment.dt=0.001"]),
        SimOptions::default(),
    )
    .unwrap()
    .metrics;
    assert!(
        (fast.ise - direct.ise).abs() / direct.ise < 1e-2,
        "{} vs {}",
        fast.ise,
        direct.ise
    );
}

#[test]
fn actuation_keys_are_validated_with_their_names() {
    let key = |o: &str| {
        Scenario::from_toml_str(crate::PAPER_SCENARIO, &[o.to_string()])
            .unwrap_err()
            .key
    };
    assert_eq!(key("actuation={h=0.0505}"), "actuation.h");
    assert_eq!(key("actuation={h=0.05,sigma=-1}"), "actuation.sigma");
    assert_eq!(
        key("actuation={h=0.05,loss={kind=\"bernoulli\",p=2}}"),
        "actuation.loss.p"
    );
    assert_eq!(
        key("actuation={h=0.05,kind=\"dynamic\",lambda=0.5,theta=1}"),
        "actuation.theta"
    );
    assert_eq!(
        key("actuation={h=0.05,delay={kind=\"uniform\",min=-1}}"),
        "actuation.delay.min"
    );
}

#[test]
fn a_state_that_decays_below_the_smallest_normal_float_becomes_zero_not_subnormal() {
    // The paper's pendulum passes 1e-308 at about t = 1100 s.
    let s = paper(&["experiment.duration=1500"]);
    for integ in [Integrator::Exact, Integrator::Grid] {
        let r = simulate(&s, SimOptions::with(integ)).unwrap();
        for v in &r.metrics.final_state {
            assert!(
                *v == 0.0 || v.is_normal(),
                "{integ:?}: final state {:?} holds a subnormal",
                r.metrics.final_state
            );
        }
        assert!(r.metrics.final_state.contains(&0.0));
    }
    let mut x = [1e-300, -1e-310, 5e-324, -0.0, f64::MIN_POSITIVE, f64::NAN];
    closed_loop::flush_subnormals(&mut x);
    assert_eq!(x[..5], [1e-300, -0.0, 0.0, -0.0, f64::MIN_POSITIVE]);
    assert!(x[1].is_sign_negative() && x[5].is_nan());
}

/// `exact` takes Taylor steps on the built-in models, `dop853` DOP853 steps on the same
/// pieces: `exact` at its tolerance (1e-10) is within 1e-9 of `dop853` at 1e-13, for the
/// paper's loop, a start far out, a state as the signal (|q| changes sign: the IAE's
/// split at the roots; there `dop853` at 1e-10 is off by 2.4e-8 in the ITAE, `exact` by
/// 1.7e-11), the total energy, and a networked actuation.
#[test]
fn taylor_and_dop853_steps_agree_on_the_metrics_and_the_final_state() {
    let cases: [&[&str]; 5] = [
        &[],
        &["experiment.x0=[2.8,-1.0,0.5]"],
        &["experiment.metric=\"q\""],
        &["experiment.metric=\"H\""],
        &["actuation={h=0.05,sigma=0.01,delay={kind=\"uniform\",max=0.02}}"],
    ];
    for overrides in cases {
        let s = paper(overrides);
        let a = simulate(&s, SimOptions::with(Integrator::Exact)).unwrap();
        let mut tight = SimOptions::with(Integrator::Dop853);
        tight.tolerance = 1e-13;
        let b = simulate(&s, tight).unwrap();
        let (ma, mb) = (&a.metrics, &b.metrics);
        assert!(a.steps.taylor > 0, "{overrides:?}: {:?}", a.steps);
        assert_eq!(
            (a.steps.taylor_fallbacks, a.steps.dop853),
            (0, 0),
            "{overrides:?}"
        );
        assert!(b.steps.dop853 > 0 && b.steps.taylor == 0, "{:?}", b.steps);
        assert_eq!(ma.integrator, "exact");
        assert_eq!(mb.integrator, "dop853");
        assert_eq!(ma.transmissions, mb.transmissions, "{overrides:?}");
        for (x, y) in [(ma.ise, mb.ise), (ma.iae, mb.iae), (ma.itae, mb.itae)] {
            assert!(
                (x - y).abs() <= 1e-9 * (1.0 + y.abs()),
                "{overrides:?}: {x} vs {y}"
            );
        }
        for (x, y) in ma.final_state.iter().zip(&mb.final_state) {
            assert!((x - y).abs() <= 1e-8, "{overrides:?}: {x} vs {y}");
        }
    }
}

/// A traced `exact` run's rows come from each Taylor step's polynomial: they match the
/// rows DOP853's interpolant gives, and tracing changes no metric.
#[test]
fn the_rows_of_a_traced_taylor_run_match_dop853s_and_tracing_changes_no_metric() {
    let s = paper(&[]);
    let traced = |integrator| {
        let mut o = SimOptions::with(integrator);
        o.trace = true;
        simulate(&s, o).unwrap()
    };
    let (a, b) = (traced(Integrator::Exact), traced(Integrator::Dop853));
    assert!(a.steps.taylor > 0 && a.steps.taylor_fallbacks == 0 && a.steps.dop853 == 0);
    let untraced = simulate(&s, SimOptions::with(Integrator::Exact)).unwrap();
    assert_eq!(a.metrics, untraced.metrics);
    let (ta, tb) = (a.trace.unwrap(), b.trace.unwrap());
    assert_eq!(ta.rows.len(), tb.rows.len());
    assert_eq!(ta.rows.len() as u64, s.ticks() + 1);
    let worst = ta
        .rows
        .iter()
        .zip(&tb.rows)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0f64, f64::max);
    assert!(worst < 1e-8, "largest difference between the rows: {worst}");
}

/// `exact`'s Taylor steps span sampling instants: a sample reads y1 from the step's series
/// and a packet it sends ends the step at its arrival. The samples (and so every packet)
/// agree with `dop853`'s, which ends a piece at every sample, and there are fewer steps
/// than samples and arrivals together.
#[test]
fn taylor_steps_read_the_samples_inside_them_as_dop853_does_at_its_breakpoints() {
    for overrides in [
        &[][..],
        &["trigger.sigma=0.01"][..],
        &["trigger.h=0.05"][..],
    ] {
        let s = paper(overrides);
        let a = simulate(&s, SimOptions::with(Integrator::Exact)).unwrap();
        let mut tight = SimOptions::with(Integrator::Dop853);
        tight.tolerance = 1e-13;
        let b = simulate(&s, tight).unwrap();
        assert_eq!(a.packets.len(), b.packets.len(), "{overrides:?}");
        for (p, q) in a.packets.iter().zip(&b.packets) {
            assert_eq!((p.seq, p.sample_index), (q.seq, q.sample_index));
            assert_eq!((p.t_arrival, p.t_applied), (q.t_arrival, q.t_applied));
            assert!(
                (p.y[0] - q.y[0]).abs() <= 1e-9,
                "{overrides:?}: {p:?} vs {q:?}"
            );
        }
        let breakpoints = a.metrics.samples + a.metrics.delivered;
        assert!(
            a.steps.taylor < breakpoints,
            "{overrides:?}: {} steps for {breakpoints} samples and arrivals",
            a.steps.taylor
        );
    }
}
