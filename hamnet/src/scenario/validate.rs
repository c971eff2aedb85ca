//! Scenario validation: every check names the dotted key it is about.

use super::{matrix, DelayKind, LossConfig, Scenario, ScenarioError, TriggerKind};

/// Most grid steps T/dt a scenario may ask for (1e10: 116 days at dt = 1 ms, hours of
/// CPU): more is a typo, refused with the number before anything runs.
pub const MAX_GRID_STEPS: f64 = 1e10;
use crate::ph::{asymmetry, min_eigenvalue, PortHamiltonian};

fn probability(key: &str, v: f64) -> Result<(), ScenarioError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            key,
            format!("must be a probability in [0, 1], got {v}"),
        ))
    }
}

fn finite(key: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::new(key, format!("must be finite, got {v}")))
    }
}

impl Scenario {
    /// Checks everything a run relies on (models, port dimensions, h, σ, Ω, delays, x0,
    /// T, dt dividing h, the metric); the error names the offending dotted key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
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

        let t = &self.trigger;
        finite("trigger.h", t.h)?;
        if t.h <= 0.0 {
            return Err(ScenarioError::new(
                "trigger.h",
                format!("must be > 0, got {}", t.h),
            ));
        }
        finite("trigger.sigma", t.sigma)?;
        if t.sigma < 0.0 {
            return Err(ScenarioError::new(
                "trigger.sigma",
                format!("must be ≥ 0, got {}", t.sigma),
            ));
        }
        let omega = matrix("trigger.omega", &t.omega)?;
        if omega.nrows() != m || omega.ncols() != m {
            return Err(ScenarioError::new(
                "trigger.omega",
                format!(
                    "must be {m}×{m} (the dimension of y1), got {}×{}",
                    omega.nrows(),
                    omega.ncols()
                ),
            ));
        }
        let asym = asymmetry(&omega, false);
        if asym > 1e-12 * (1.0 + omega.amax()) {
            return Err(ScenarioError::new(
                "trigger.omega",
                format!("must be symmetric; |Ω − Ωᵀ| reaches {asym:e}"),
            ));
        }
        let lmin = min_eigenvalue(&omega);
        if lmin <= 0.0 {
            return Err(ScenarioError::new(
                "trigger.omega",
                format!("must be positive definite; its smallest eigenvalue is {lmin}"),
            ));
        }

        if t.kind == TriggerKind::Dynamic {
            let lambda = t.lambda.ok_or_else(|| {
                ScenarioError::new(
                    "trigger.lambda",
                    "kind = \"dynamic\" needs lambda (0 < lambda < 1)",
                )
            })?;
            if !(lambda > 0.0 && lambda < 1.0) {
                return Err(ScenarioError::new(
                    "trigger.lambda",
                    format!("must satisfy 0 < lambda < 1, got {lambda}"),
                ));
            }
            let theta = t.theta.ok_or_else(|| {
                ScenarioError::new(
                    "trigger.theta",
                    "kind = \"dynamic\" needs theta (theta·lambda ≥ 1)",
                )
            })?;
            finite("trigger.theta", theta)?;
            if theta * lambda < 1.0 {
                return Err(ScenarioError::new(
                    "trigger.theta",
                    format!(
                        "theta·lambda = {theta}·{lambda} = {} must be ≥ 1 (else η can go negative)",
                        theta * lambda
                    ),
                ));
            }
            let eta0 = t.eta0.unwrap_or(0.0);
            finite("trigger.eta0", eta0)?;
            if eta0 < 0.0 {
                return Err(ScenarioError::new(
                    "trigger.eta0",
                    format!("must be ≥ 0, got {eta0}"),
                ));
            }
        }

        match &self.network.loss {
            LossConfig::None => {}
            LossConfig::Bernoulli { p } => probability("network.loss.p", *p)?,
            LossConfig::GilbertElliott {
                p_good_bad,
                p_bad_good,
                loss_good,
                loss_bad,
            } => {
                probability("network.loss.p_good_bad", *p_good_bad)?;
                probability("network.loss.p_bad_good", *p_bad_good)?;
                probability("network.loss.loss_good", *loss_good)?;
                probability("network.loss.loss_bad", *loss_bad)?;
            }
            LossConfig::Trace { values, file } => {
                let Some(values) = values else {
                    let problem = if file.is_some() {
                        "the loss file was not loaded (only the binaries read files)"
                    } else {
                        "kind = \"trace\" needs `values = [0, 1, ...]` or `file = \"...\"`"
                    };
                    return Err(ScenarioError::new("network.loss.values", problem));
                };
                if values.is_empty() {
                    return Err(ScenarioError::new(
                        "network.loss.values",
                        "must not be empty",
                    ));
                }
                if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !matches!(v, 0 | 1)) {
                    return Err(ScenarioError::new(
                        "network.loss.values",
                        format!(
                            "entry {i} is {v}; a loss trace holds only 0 (delivered) and 1 (lost)"
                        ),
                    ));
                }
            }
        }

        let d = &self.network.delay;
        finite("network.delay.min", d.min)?;
        finite("network.delay.max", d.max)?;
        if d.min < 0.0 {
            return Err(ScenarioError::new(
                "network.delay.min",
                format!("must be ≥ 0, got {}", d.min),
            ));
        }
        if d.max < d.min {
            return Err(ScenarioError::new(
                "network.delay.max",
                format!(
                    "τM = {} must be ≥ τm = network.delay.min = {}",
                    d.max, d.min
                ),
            ));
        }
        if d.kind == DelayKind::Trace {
            let Some(values) = &d.values else {
                let problem = if d.file.is_some() {
                    "the trace file was not loaded (only the binaries read files)"
                } else {
                    "kind = \"trace\" needs `values = [...]` or `file = \"...\"`"
                };
                return Err(ScenarioError::new("network.delay.values", problem));
            };
            if values.is_empty() {
                return Err(ScenarioError::new(
                    "network.delay.values",
                    "must not be empty",
                ));
            }
            if let Some((i, v)) = values
                .iter()
                .enumerate()
                .find(|(_, v)| !v.is_finite() || **v < 0.0)
            {
                return Err(ScenarioError::new(
                    "network.delay.values",
                    format!("entry {i} is {v}; delays must be finite and ≥ 0"),
                ));
            }
            if d.max > 0.0 {
                if let Some(v) = values.iter().find(|v| **v > d.max) {
                    return Err(ScenarioError::new(
                        "network.delay.max",
                        format!("the trace has a delay {v} above τM = {}", d.max),
                    ));
                }
            }
            if let Some(v) = values.iter().find(|v| **v < d.min) {
                return Err(ScenarioError::new(
                    "network.delay.min",
                    format!("the trace has a delay {v} below τm = {}", d.min),
                ));
            }
        }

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
        let states = crate::sim::TraceLayout::plant_state_names(&plant);
        e.metric
            .resolve(&states)
            .map_err(|problem| ScenarioError::new("experiment.metric", problem))?;
        Ok(())
    }
}
