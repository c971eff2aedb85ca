//! Scenario validation: every check names the dotted key it is about.

use super::{matrix, DelayKind, Field, LossConfig, Scenario, ScenarioError, TriggerKind};

/// Most grid steps T/dt a scenario may ask for (1e10: 116 days at dt = 1 ms, hours of
/// CPU): more is a typo, refused with the number before anything runs.
pub const MAX_GRID_STEPS: f64 = 1e10;
use crate::ph::{asymmetry, min_eigenvalue, Model, PortHamiltonian};

fn probability(key: impl std::fmt::Display, v: f64) -> Result<(), ScenarioError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key.to_string(),
            format!("must be a probability in [0, 1], got {v}"),
        ))
    }
}

/// The `values` of a `kind = "trace"` model at `at` (delay or loss): present (a `file` must
/// have been loaded by the binaries) and not empty.
fn trace_values<'a>(
    at: &str,
    values: Option<&'a [f64]>,
    file_given: bool,
    what: &str,
    example: &str,
) -> Result<&'a [f64], ScenarioError> {
    let Some(values) = values else {
        let problem = if file_given {
            format!("the {what} file was not loaded (only the binaries read files)")
        } else {
            format!("kind = \"trace\" needs `values = [{example}]` or `file = \"...\"`")
        };
        return Err(ScenarioError::new(format!("{at}.values"), problem));
    };
    if values.is_empty() {
        return Err(ScenarioError::new(
            format!("{at}.values"),
            "must not be empty",
        ));
    }
    Ok(values)
}

fn finite(key: impl std::fmt::Display, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key.to_string(),
            format!("must be finite, got {v}"),
        ))
    }
}

/// The checks of a trigger (`trigger` or `actuation`): h, σ, Ω (m×m, symmetric positive
/// definite) and the dynamic rule's parameters; keys are `{at}.h` etc.
fn validate_trigger(
    at: &str,
    trigger: &super::TriggerConfig,
    m: usize,
) -> Result<(), ScenarioError> {
    let t = trigger;
    finite(Field(at, "h"), t.h)?;
    if t.h <= 0.0 {
        return Err(ScenarioError::new(
            format!("{at}.h"),
            format!("must be > 0, got {}", t.h),
        ));
    }
    finite(Field(at, "sigma"), t.sigma)?;
    if t.sigma < 0.0 {
        return Err(ScenarioError::new(
            format!("{at}.sigma"),
            format!("must be ≥ 0, got {}", t.sigma),
        ));
    }
    let omega = matrix(Field(at, "omega"), &t.omega)?;
    if omega.nrows() != m || omega.ncols() != m {
        return Err(ScenarioError::new(
            format!("{at}.omega"),
            format!(
                "must be {m}×{m} (the port dimension m), got {}×{}",
                omega.nrows(),
                omega.ncols()
            ),
        ));
    }
    let asym = asymmetry(&omega, false);
    if asym > 1e-12 * (1.0 + omega.amax()) {
        return Err(ScenarioError::new(
            format!("{at}.omega"),
            format!("must be symmetric; |Ω − Ωᵀ| reaches {asym:e}"),
        ));
    }
    let lmin = min_eigenvalue(&omega);
    if lmin <= 0.0 {
        return Err(ScenarioError::new(
            format!("{at}.omega"),
            format!("must be positive definite; its smallest eigenvalue is {lmin}"),
        ));
    }

    if t.kind == TriggerKind::Dynamic {
        let lambda = t.lambda.ok_or_else(|| {
            ScenarioError::new(
                format!("{at}.lambda"),
                "kind = \"dynamic\" needs lambda (0 < lambda < 1)",
            )
        })?;
        if !(lambda > 0.0 && lambda < 1.0) {
            return Err(ScenarioError::new(
                format!("{at}.lambda"),
                format!("must satisfy 0 < lambda < 1, got {lambda}"),
            ));
        }
        let theta = t.theta.ok_or_else(|| {
            ScenarioError::new(
                format!("{at}.theta"),
                "kind = \"dynamic\" needs theta (theta·lambda ≥ 1)",
            )
        })?;
        finite(Field(at, "theta"), theta)?;
        if theta * lambda < 1.0 {
            return Err(ScenarioError::new(
                format!("{at}.theta"),
                format!(
                    "theta·lambda = {theta}·{lambda} = {} must be ≥ 1 (else η can go negative)",
                    theta * lambda
                ),
            ));
        }
        let eta0 = t.eta0.unwrap_or(0.0);
        finite(Field(at, "eta0"), eta0)?;
        if eta0 < 0.0 {
            return Err(ScenarioError::new(
                format!("{at}.eta0"),
                format!("must be ≥ 0, got {eta0}"),
            ));
        }
    }

    Ok(())
}

/// The checks of a loss model at `{at}` (`network.loss`, `actuation.loss`).
fn validate_loss(at: &str, loss: &LossConfig) -> Result<(), ScenarioError> {
    match loss {
        LossConfig::None => {}
        LossConfig::Bernoulli { p } => probability(Field(at, "p"), *p)?,
        LossConfig::GilbertElliott {
            p_good_bad,
            p_bad_good,
            loss_good,
            loss_bad,
        } => {
            probability(Field(at, "p_good_bad"), *p_good_bad)?;
            probability(Field(at, "p_bad_good"), *p_bad_good)?;
            probability(Field(at, "loss_good"), *loss_good)?;
            probability(Field(at, "loss_bad"), *loss_bad)?;
        }
        LossConfig::Trace { values, file } => {
            let values = trace_values(at, values.as_deref(), file.is_some(), "loss", "0, 1, ...")?;
            if let Some((i, v)) = values
                .iter()
                .enumerate()
                .find(|(_, v)| **v != 0.0 && **v != 1.0)
            {
                return Err(ScenarioError::new(
                    format!("{at}.values"),
                    format!("entry {i} is {v}; a loss trace holds only 0 (delivered) and 1 (lost)"),
                ));
            }
        }
    }

    Ok(())
}

/// The checks of a delay model at `{at}` (`network.delay`, `actuation.delay`).
pub(super) fn validate_delay(at: &str, delay: &super::DelayConfig) -> Result<(), ScenarioError> {
    let d = delay;
    finite(Field(at, "min"), d.min)?;
    finite(Field(at, "max"), d.max)?;
    if d.min < 0.0 {
        return Err(ScenarioError::new(
            format!("{at}.min"),
            format!("must be ≥ 0, got {}", d.min),
        ));
    }
    if d.max < d.min {
        return Err(ScenarioError::new(
            format!("{at}.max"),
            format!("τM = {} must be ≥ τm = {at}.min = {}", d.max, d.min),
        ));
    }
    if d.kind == DelayKind::Trace {
        let values = trace_values(at, d.values.as_deref(), d.file.is_some(), "trace", "...")?;
        if let Some((i, v)) = values
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite() || **v < 0.0)
        {
            return Err(ScenarioError::new(
                format!("{at}.values"),
                format!("entry {i} is {v}; delays must be finite and ≥ 0"),
            ));
        }
        if d.max > 0.0 {
            if let Some(v) = values.iter().find(|v| **v > d.max) {
                return Err(ScenarioError::new(
                    format!("{at}.max"),
                    format!("the trace has a delay {v} above τM = {}", d.max),
                ));
            }
        }
        if let Some(v) = values.iter().find(|v| **v < d.min) {
            return Err(ScenarioError::new(
                format!("{at}.min"),
                format!("the trace has a delay {v} below τm = {}", d.min),
            ));
        }
    }

    Ok(())
}

/// Every trace column has its own name: a state called `t`, `H1` or like a state of
/// the other side is refused, naming the `states` key the file can change (`named`:
/// whether plant and controller name their states, `kind = "ph"`).
fn check_columns(
    layout: &crate::sim::TraceLayout,
    n1: usize,
    n2: usize,
    named: (bool, bool),
) -> Result<(), ScenarioError> {
    // merged(): t, plant states (1..=n1), controller states, u1…, u2…, H1.
    let side = |i: usize| {
        if (1..=n1).contains(&i) {
            Some("plant.states")
        } else if (n1 + 1..=n1 + n2).contains(&i) {
            Some("controller.states")
        } else {
            None
        }
    };
    let cols = layout.merged();
    for (i, c) in cols.iter().enumerate() {
        let earlier = cols[..i].iter().position(|e| e == c);
        if c == "tick" || earlier.is_some() {
            let sides = [side(i), earlier.and_then(side)];
            let key = match named {
                (_, true) if sides.contains(&Some("controller.states")) => "controller.states",
                (true, _) if sides.contains(&Some("plant.states")) => "plant.states",
                _ => sides
                    .iter()
                    .flatten()
                    .next()
                    .copied()
                    .unwrap_or("plant.states"),
            };
            return Err(ScenarioError::new(
                key,
                format!(
                    "`{c}` would name two trace columns: states must differ from each other \
                     and from t, tick, u1, u2 and H1"
                ),
            ));
        }
    }
    Ok(())
}

impl Scenario {
    /// Checks everything a run relies on (models, port dimensions, h, σ, Ω, delays, x0,
    /// T, dt dividing h, the metric); the error names the offending dotted key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validated_models().map(|_| ())
    }

    /// [`Scenario::validate`], handing back the plant and controller it built to check
    /// them. Why: building a `kind = "ph"` model parses, differentiates and compiles its
    /// energy — a run that validates and then builds again pays that twice, and for a
    /// 20 s run of a small model that is a tenth of the run.
    pub fn validated_models(&self) -> Result<(Model, Model), ScenarioError> {
        let plant = self.build_plant()?;
        let controller = self.build_controller()?;
        let (n1, n2, m) = (plant.state_dim(), controller.state_dim(), plant.port_dim());
        if controller.port_dim() != m {
            return Err(ScenarioError::new(
                "controller",
                format!(
                    "has {} port(s) but the plant has {m}: u2 = ŷ1 and u1 = −y2 need equal port dimensions",
                    controller.port_dim()
                ),
            ));
        }

        let named = (
            matches!(self.plant, super::PlantConfig::Ph(_)),
            matches!(self.controller, super::ControllerConfig::Ph(_)),
        );
        // The built-in models' columns are distinct by construction (a test says so);
        // names from a file are checked.
        if named.0 || named.1 {
            check_columns(
                &crate::sim::TraceLayout::new(&plant, &controller),
                n1,
                n2,
                named,
            )?;
        }
        validate_trigger("trigger", &self.trigger, m)?;
        validate_loss("network.loss", &self.network.loss)?;
        validate_delay("network.delay", &self.network.delay)?;
        let e = &self.experiment;
        if e.x0.len() != n1 + n2 {
            return Err(ScenarioError::new(
                "experiment.x0",
                format!(
                    "must have {} entries (plant {n1} + controller {n2}), got {}",
                    n1 + n2,
                    e.x0.len()
                ),
            ));
        }
        if let Some(v) = e.x0.iter().find(|v| !v.is_finite()) {
            return Err(ScenarioError::new(
                "experiment.x0",
                format!("has a non-finite entry {v}"),
            ));
        }
        finite("experiment.duration", e.duration)?;
        if e.duration <= 0.0 {
            return Err(ScenarioError::new(
                "experiment.duration",
                format!("must be > 0, got {}", e.duration),
            ));
        }
        finite("experiment.dt", e.dt)?;
        if e.dt <= 0.0 {
            return Err(ScenarioError::new(
                "experiment.dt",
                format!("must be > 0, got {}", e.dt),
            ));
        }
        let steps = e.duration / e.dt;
        if steps > MAX_GRID_STEPS {
            return Err(ScenarioError::new(
                "experiment.duration",
                format!(
                    "T/dt = {steps:.3e} grid steps; at most {MAX_GRID_STEPS:.0e} are run \
                     (T = {:e} s, dt = {:e} s)",
                    e.duration, e.dt
                ),
            ));
        }
        let t = &self.trigger;
        let ratio = t.h / e.dt;
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 * ratio.max(1.0) {
            return Err(ScenarioError::new(
                "experiment.dt",
                format!(
                    "dt = {} must divide trigger.h = {} (h/dt = {ratio})",
                    e.dt, t.h
                ),
            ));
        }
        if let Some(a) = &self.actuation {
            validate_trigger("actuation", &a.trigger(m), m)?;
            validate_loss("actuation.loss", &a.loss)?;
            validate_delay("actuation.delay", &a.delay)?;
            let ratio = a.h / e.dt;
            if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 * ratio.max(1.0) {
                return Err(ScenarioError::new(
                    "actuation.h",
                    format!(
                        "must be a multiple of experiment.dt = {} (h/dt = {ratio})",
                        e.dt
                    ),
                ));
            }
        }
        self.region_box()?;
        self.metric_for(&plant)?;
        Ok((plant, controller))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ph::{LinearPh, Model, Pendulum};
    use nalgebra::DMatrix;

    fn linear(n: usize, m: usize) -> Model {
        let (zero, eye) = (DMatrix::zeros(n, n), DMatrix::identity(n, n));
        Model::Linear(
            LinearPh::new(zero.clone(), zero, DMatrix::from_element(n, m, 1.0), eye).unwrap(),
        )
    }

    /// Why `validated_models` checks the columns of file-named models only.
    #[test]
    fn the_built_in_models_never_name_two_columns_alike() {
        for m in 1..=3 {
            let mut plants: Vec<Model> = (1..=4).map(|n| linear(n, m)).collect();
            let mut controllers: Vec<Model> = (1..=4).map(|n| linear(n, m)).collect();
            if m == 1 {
                plants.push(Model::Pendulum(Pendulum::new(0.1).unwrap()));
                controllers.push(Model::Linear(LinearPh::spring_damper(3.0, 1.0).unwrap()));
            }
            for plant in &plants {
                for controller in &controllers {
                    let layout = crate::sim::TraceLayout::new(plant, controller);
                    let (n1, n2) = (plant.state_dim(), controller.state_dim());
                    assert!(
                        check_columns(&layout, n1, n2, (false, false)).is_ok(),
                        "{} ({n1} states) with {} ({n2} states), {m} port(s): {:?}",
                        plant.name(),
                        controller.name(),
                        layout.merged()
                    );
                }
            }
        }
    }
}
