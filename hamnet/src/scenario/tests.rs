use super::*;

pub(crate) const PAPER: &str = include_str!("../../../scenarios/paper.toml");

fn with(overrides: &[&str]) -> Result<Scenario, ScenarioError> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(PAPER, &o)
}

fn key_of(overrides: &[&str]) -> String {
    with(overrides).expect_err("should be rejected").key
}

#[test]
fn the_paper_scenario_parses() {
    let s = with(&[]).unwrap();
    assert_eq!(s.trigger.h, 0.2);
    assert_eq!(s.experiment.x0, vec![1.0, 1.0, 0.0]);
    assert_eq!(s.certify.condition, Condition::Global);
    assert!((s.delta_max() - 0.3).abs() < 1e-12);
    assert_eq!(s.steps_per_sample(), 200);
}

#[test]
fn overrides_switch_kinds_and_values() {
    let s = with(&[
        "trigger.sigma=0.5",
        "network.delay.kind=constant",
        "experiment.x0=[0.5,0.0,0.0]",
    ])
    .unwrap();
    assert_eq!(s.trigger.sigma, 0.5);
    assert_eq!(s.delay_model(), crate::delay::DelayModel::Constant(0.1));
    assert_eq!(s.experiment.x0[0], 0.5);
    let s = with(&[
        "network.delay.kind=trace",
        "network.delay.values=[0.01,0.02]",
    ])
    .unwrap();
    assert_eq!(s.delay_bounds(), (0.01, 0.02));
}

#[test]
fn every_validation_error_names_its_key() {
    assert_eq!(key_of(&["trigger.h=0"]), "trigger.h");
    assert_eq!(key_of(&["trigger.h=-0.1"]), "trigger.h");
    assert_eq!(key_of(&["trigger.sigma=-1"]), "trigger.sigma");
    assert_eq!(key_of(&["trigger.omega=[[0.0]]"]), "trigger.omega");
    assert_eq!(
        key_of(&["trigger.omega=[[1.0,0.0],[0.0,1.0]]"]),
        "trigger.omega"
    );
    assert_eq!(
        key_of(&["network.delay.max=0.05", "network.delay.min=0.1"]),
        "network.delay.max"
    );
    assert_eq!(key_of(&["network.delay.min=-1"]), "network.delay.min");
    assert_eq!(
        key_of(&["network.delay.kind=trace"]),
        "network.delay.values"
    );
    assert_eq!(
        key_of(&["network.delay.kind=trace", "network.delay.values=[0.5]"]),
        "network.delay.max"
    );
    assert_eq!(
        key_of(&["network.delay.kind=trace", "network.delay.values=[]"]),
        "network.delay.values"
    );
    assert_eq!(key_of(&["experiment.x0=[1.0,0.0]"]), "experiment.x0");
    assert_eq!(key_of(&["experiment.dt=0.0007"]), "experiment.dt");
    assert_eq!(key_of(&["experiment.dt=0"]), "experiment.dt");
    assert_eq!(key_of(&["experiment.dt=0.5"]), "experiment.dt");
    assert_eq!(key_of(&["experiment.duration=0"]), "experiment.duration");
    assert_eq!(key_of(&["plant.zeta=-0.1"]), "plant.zeta");
    assert_eq!(key_of(&["controller.k=0"]), "controller.k");
    assert_eq!(key_of(&["controller.zeta_c=-1"]), "controller.zeta_c");
}

#[test]
fn unknown_keys_and_wrong_types_name_their_path() {
    assert_eq!(key_of(&["trigger.sigmaa=0.1"]), "trigger.sigmaa");
    assert_eq!(key_of(&["trigger.sigma=high"]), "trigger.sigma");
    assert_eq!(key_of(&["plant.kind=rocket"]), "plant.kind");
    assert_eq!(key_of(&["experiment.metric=energy"]), "experiment.metric");
    assert!(with(&["trigger.sigmaa=0.1"])
        .unwrap_err()
        .problem
        .contains("sigmaa"));
    let e = Scenario::from_toml_str("[plant\n", &[]).unwrap_err();
    assert_eq!(e.key, "<file>");
}

#[test]
fn linear_plants_are_validated_as_ph_systems() {
    let base = [
        "plant.kind=linear",
        "plant.j=[[0.0,1.0],[-1.0,0.0]]",
        "plant.r=[[0.0,0.0],[0.0,0.5]]",
        "plant.g=[[0.0],[1.0]]",
        "plant.m=[[2.0,0.0],[0.0,1.0]]",
    ];
    let mut ok: Vec<&str> = base.to_vec();
    ok.push("plant.zeta=0.1");
    // `zeta` does not belong to a linear plant.
    assert_eq!(with(&ok).unwrap_err().key, "plant");
    let mut t: toml::Table = PAPER.parse().unwrap();
    t["plant"].as_table_mut().unwrap().remove("zeta");
    for o in base {
        let (k, v) = parse_override(o).unwrap();
        apply_override(&mut t, &k, v).unwrap();
    }
    assert!(Scenario::from_table(t.clone()).is_ok());
    let (k, v) = parse_override("plant.j=[[0.0,1.0],[1.0,0.0]]").unwrap();
    apply_override(&mut t, &k, v).unwrap();
    let e = Scenario::from_table(t).unwrap_err();
    assert_eq!(e.key, "plant");
    assert!(e.problem.contains("skew"), "{}", e.problem);
}

#[test]
fn the_hash_follows_the_resolved_content() {
    assert_eq!(with(&[]).unwrap().hash(), with(&[]).unwrap().hash());
    assert_ne!(
        with(&[]).unwrap().hash(),
        with(&["trigger.sigma=0.2"]).unwrap().hash()
    );
    assert_eq!(with(&[]).unwrap().hash().to_string().len(), 64);
}

#[test]
fn a_trace_file_is_read_through_the_callers_reader() {
    let o: Vec<String> = ["network.delay.kind=trace", "network.delay.file=d.txt"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let s = Scenario::from_toml_str_with_files(PAPER, &o, &|p| {
        assert_eq!(p, "d.txt");
        Ok("0.01\n0.05 # slow\n".into())
    })
    .unwrap();
    assert_eq!(s.network.delay.values, Some(vec![0.01, 0.05]));
    let e = Scenario::from_toml_str_with_files(PAPER, &o, &|_| Err("gone".into())).unwrap_err();
    assert_eq!(e.key, "network.delay.file");
    let e = Scenario::from_toml_str_with_files(PAPER, &o, &|_| Ok("x".into())).unwrap_err();
    assert_eq!(e.key, "network.delay.file");
}

mod fuzz {
    //! Random mutations of the paper scenario, through the two ways a user changes one:
    //! `--set key=value` with any value, and edits of the TOML text itself. Never a panic;
    //! either a scenario that builds (models, metric) or an error that names a key.

    use super::*;
    use proptest::prelude::*;

    /// Every dotted key of the paper scenario, and some that are not in it.
    const KEYS: &[&str] = &[
        "plant.kind",
        "plant.zeta",
        "controller.kind",
        "controller.k",
        "controller.zeta_c",
        "trigger.h",
        "trigger.sigma",
        "trigger.omega",
        "network.delay",
        "network.delay.kind",
        "network.delay.min",
        "network.delay.max",
        "network.delay.values",
        "network.seed",
        "network.first_packet_undelayed",
        "network.drop_stale",
        "experiment.x0",
        "experiment.duration",
        "experiment.metric",
        "experiment.dt",
        "certify.condition",
        "plant",
        "experiment",
        "network.bogus",
        "trigger.omega.0",
    ];

    /// TOML values a user might write, sensible or not.
    const VALUES: &[&str] = &[
        "0",
        "-1",
        "1",
        "0.2",
        "1e-300",
        "1e300",
        "nan",
        "inf",
        "-inf",
        "1e-3",
        "20",
        "true",
        "\"x\"",
        "\"linear\"",
        "\"uniform\"",
        "\"trace\"",
        "\"H\"",
        "\"q\"",
        "[]",
        "[1.0]",
        "[[1.0]]",
        "[[1.0, 0.0], [0.0, 2.0]]",
        "[1e200, 0.0, 0.0]",
        "[0.0, 0.0, 0.0, 0.0]",
        "{kind = \"constant\", max = 0.5}",
        "{}",
        "[",
        "1 2",
        "18446744073709551616",
        "-9223372036854775808",
    ];

    fn outcome_is_sound(r: Result<Scenario, ScenarioError>) -> Result<(), TestCaseError> {
        match r {
            Ok(s) => {
                // A scenario that parses is one the simulator can build.
                prop_assert!(s.build_plant().is_ok());
                prop_assert!(s.build_controller().is_ok());
                prop_assert!(s.metric().is_ok());
                prop_assert!(s.ticks() >= 1 || s.experiment.duration / s.experiment.dt < 0.5);
            }
            Err(e) => {
                prop_assert!(!e.key.is_empty(), "no key: {e}");
                prop_assert!(!e.to_string().contains('\n'), "two lines: {e}");
            }
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        #[test]
        fn any_override_of_any_key_parses_or_names_a_key(
            picks in proptest::collection::vec((0..KEYS.len(), 0..VALUES.len()), 1..4),
        ) {
            let sets: Vec<String> = picks
                .iter()
                .map(|(k, v)| format!("{}={}", KEYS[*k], VALUES[*v]))
                .collect();
            outcome_is_sound(Scenario::from_toml_str(PAPER, &sets))?;
        }

        #[test]
        fn any_edit_of_the_text_parses_or_names_a_key(
            cuts in proptest::collection::vec((0usize..2000, 0usize..40, 0..VALUES.len()), 1..4),
        ) {
            let mut text = PAPER.to_string();
            for (at, len, v) in cuts {
                let at = at % text.len().max(1);
                let end = (at + len).min(text.len());
                if text.is_char_boundary(at) && text.is_char_boundary(end) {
                    text.replace_range(at..end, VALUES[v]);
                }
            }
            outcome_is_sound(Scenario::from_toml_str(&text, &[]))?;
        }
    }
}

#[test]
fn loss_and_dynamic_trigger_keys_are_validated_with_their_names() {
    assert_eq!(
        key_of(&["network.loss={kind=\"bernoulli\",p=1.5}"]),
        "network.loss.p"
    );
    assert_eq!(
        key_of(&["network.loss={kind=\"gilbert-elliott\",p_good_bad=0.1,p_bad_good=-0.1}"]),
        "network.loss.p_bad_good"
    );
    assert_eq!(
        key_of(&["network.loss={kind=\"trace\",values=[0,2,1]}"]),
        "network.loss.values"
    );
    assert_eq!(
        key_of(&["network.loss={kind=\"trace\"}"]),
        "network.loss.values"
    );
    assert_eq!(
        key_of(&[
            "trigger.kind=\"dynamic\"",
            "trigger.lambda=0.9",
            "trigger.theta=1.0"
        ]),
        "trigger.theta"
    );
    assert_eq!(
        key_of(&[
            "trigger.kind=\"dynamic\"",
            "trigger.lambda=1.0",
            "trigger.theta=5.0"
        ]),
        "trigger.lambda"
    );
    assert_eq!(
        key_of(&["trigger.kind=\"dynamic\"", "trigger.theta=5.0"]),
        "trigger.lambda"
    );
    assert_eq!(
        key_of(&[
            "trigger.kind=\"dynamic\"",
            "trigger.lambda=0.9",
            "trigger.theta=5.0",
            "trigger.eta0=-1"
        ]),
        "trigger.eta0"
    );
    let e = with(&[
        "trigger.kind=\"dynamic\"",
        "trigger.lambda=0.5",
        "trigger.theta=1.5",
    ])
    .unwrap_err();
    assert!(e.problem.contains("must be ≥ 1"), "{e}");
}

#[test]
fn loss_models_and_the_dynamic_rule_are_built_from_their_keys() {
    let s = with(&[
        "network.loss={kind=\"gilbert-elliott\",p_good_bad=0.05,p_bad_good=0.4}",
        "network.ack=true",
        "trigger.kind=\"dynamic\"",
        "trigger.lambda=0.9",
        "trigger.theta=5.0",
    ])
    .unwrap();
    assert_eq!(
        s.loss_model(),
        crate::loss::LossModel::GilbertElliott {
            p_good_bad: 0.05,
            p_bad_good: 0.4,
            loss_good: 0.0,
            loss_bad: 1.0
        }
    );
    assert!(s.network.ack);
    assert_eq!(
        s.trigger_rule(),
        crate::trigger::TriggerRule::Dynamic {
            lambda: 0.9,
            theta: 5.0,
            eta0: 0.0
        }
    );
    let s = with(&["network.loss={kind=\"trace\",values=[0,0,1]}"]).unwrap();
    assert_eq!(
        s.loss_model(),
        crate::loss::LossModel::Replay(vec![false, false, true])
    );
}

#[test]
fn a_loss_file_is_read_through_the_callers_file_access() {
    let text = PAPER.replace(
        "[network]",
        "[network]\nloss = { kind = \"trace\", file = \"loss.txt\" }",
    );
    let s = Scenario::from_toml_str_with_files(&text, &[], &|path| {
        assert_eq!(path, "loss.txt");
        Ok("0\n1\n# c\n0\n".into())
    })
    .unwrap();
    assert_eq!(
        s.loss_model(),
        crate::loss::LossModel::Replay(vec![false, true, false])
    );
    let e = Scenario::from_toml_str_with_files(&text, &[], &|_| Ok("0\n3\n".into())).unwrap_err();
    assert_eq!(e.key, "network.loss.file");
}

#[test]
fn new_keys_left_at_their_defaults_do_not_change_the_scenario_hash() {
    // Certificates of scenarios written before loss and the dynamic rule stay valid.
    let s = with(&[]).unwrap();
    let t = s.to_canonical_toml();
    assert!(
        !t.contains("loss") && !t.contains("ack =") && !t.contains("kind = \"static\""),
        "{t}"
    );
    let explicit = with(&[
        "network.loss={kind=\"none\"}",
        "network.ack=false",
        "trigger.kind=\"static\"",
    ])
    .unwrap();
    assert_eq!(explicit.hash(), s.hash());
}

#[test]
fn a_loss_trace_entry_that_is_not_0_or_1_is_named_by_its_key() {
    for bad in ["[0.5]", "[0, 2]", "[-1]"] {
        let e = with(&[&format!("network.loss={{kind=\"trace\",values={bad}}}")]).unwrap_err();
        assert_eq!(e.key, "network.loss.values", "{bad}: {e}");
    }
    let e = with(&["actuation={h=0.05,delay={kind=\"uniform\",min=0.05,max=0.01}}"]).unwrap_err();
    assert_eq!(e.key, "actuation.delay.max");
    assert!(e.problem.contains("actuation.delay.min"), "{e}");
}

const PENDULUM_PH: &str = include_str!("../../../scenarios/pendulum-ph.toml");

fn ph_error(overrides: &[&str]) -> ScenarioError {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml_str(PENDULUM_PH, &o).expect_err("should be rejected")
}

#[test]
fn expression_models_name_the_key_and_the_column_of_what_is_wrong() {
    let e = ph_error(&["plant.hamiltonian=\"p^2/2 + 1 - cos(qq)\""]);
    assert_eq!(e.key, "plant.hamiltonian");
    assert!(
        e.problem.starts_with("column 17: unknown name `qq`"),
        "{}",
        e.problem
    );
    let e = ph_error(&["plant.hamiltonian=\"p^2/2 + 1 - cos q\""]);
    assert!(e.problem.contains("is a function"), "{}", e.problem);
    let e = ph_error(&["plant.hamiltonian=\"p^2/2 - log(1 - cos(q))\""]);
    assert!(e.problem.contains("singularity"), "{}", e.problem);
    assert_eq!(ph_error(&["plant.j=[[0.0,1.0],[1.0,0.0]]"]).key, "plant.j");
    assert_eq!(ph_error(&["plant.r=[[0.0,0.0],[0.0,-0.1]]"]).key, "plant.r");
    assert_eq!(ph_error(&["plant.g=[[1.0]]"]).key, "plant.g");
    assert_eq!(ph_error(&["plant.j=[[0.0,1.0],[-1.0]]"]).key, "plant.j");
    assert_eq!(ph_error(&["plant.states=[\"q\"]"]).key, "plant.j");
    assert_eq!(ph_error(&["plant.units=[\"rad\"]"]).key, "plant.units");
    assert_eq!(ph_error(&["plant.params={p=1.0}"]).key, "plant.params");
    assert_eq!(ph_error(&["plant.spin=1"]).key, "plant");
    // A state that would share a trace column with time or with the controller.
    let e = ph_error(&[
        "plant.states=[\"t\",\"p\"]",
        "plant.hamiltonian=\"p^2/2 + 1 - cos(t)\"",
    ]);
    assert_eq!(e.key, "plant.states", "{}", e.problem);
    let e = ph_error(&[
        "plant.states=[\"x2\",\"p\"]",
        "plant.hamiltonian=\"p^2/2 + 1 - cos(x2)\"",
    ]);
    // The spring-damper's state is x2: the plant, which names its states, must change.
    assert_eq!(e.key, "plant.states", "{}", e.problem);
}

#[test]
fn an_expression_controller_is_built_with_its_own_state_names() {
    let s = with(&[
        "controller={kind=\"ph\",states=[\"xc\"],hamiltonian=\"k*log(cosh(xc))\",params={k=3.0},j=[[0.0]],r=[[1.0]],g=[[1.0]]}",
    ])
    .unwrap();
    let c = s.build_controller().unwrap();
    assert_eq!(
        crate::sim::TraceLayout::new(&s.build_plant().unwrap(), &c).merged()[3],
        "xc"
    );
}
