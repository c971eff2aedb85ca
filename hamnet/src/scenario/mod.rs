//! One TOML file describes a whole experiment. Parsing is serde with
//! `deny_unknown_fields` everywhere; `--set key=value` overrides are applied to the TOML
//! tree before deserialisation, so an override of a misspelt key fails like a misspelt key
//! in the file. Validation errors name the dotted key and the problem.

mod hash;
pub mod multi;
mod overrides;
mod validate;

pub use hash::{BadScenarioHash, ScenarioHash};
pub use multi::{is_multi_loop, LoopEntry, MediumKind, MultiScenario, MAX_LOOPS};
pub use overrides::{apply_override, parse_override};

use crate::delay::DelayModel;
use crate::loss::LossModel;
use crate::metrics::MetricSignal;
use crate::ph::{ExpressionPh, ExpressionSpec, LinearPh, Model, Pendulum};
use crate::trigger::TriggerRule;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// A problem with a scenario, naming the dotted key it is about.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {problem}")]
pub struct ScenarioError {
    /// The dotted key (`trigger.h`), or `<file>` for the file as a whole.
    pub key: String,
    /// What is wrong with it.
    pub problem: String,
}

impl ScenarioError {
    /// A `problem` with the value at dotted `key`, on one line (parsers' multi-line
    /// messages are folded; their trailing "in `key`" repeats the key and goes).
    pub fn new(key: impl Into<String>, problem: impl Into<String>) -> Self {
        let key = key.into();
        let problem: String = problem.into();
        let mut one = problem.split_whitespace().collect::<Vec<_>>().join(" ");
        if let Some(stripped) = one.strip_suffix(&format!(" in `{key}`")) {
            one = stripped.to_string();
        }
        Self { key, problem: one }
    }
}

/// A whole experiment, as one scenario file describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The plant Σ1 (`[plant]`).
    pub plant: PlantConfig,
    /// The controller Σ2 (`[controller]`).
    pub controller: ControllerConfig,
    /// Sampling period h and trigger parameters σ, Ω (`[trigger]`).
    pub trigger: TriggerConfig,
    /// Delay model and packet handling (`[network]`).
    pub network: NetworkConfig,
    /// Initial state, horizon T, metric and grid step dt (`[experiment]`).
    pub experiment: ExperimentConfig,
    /// Which stability condition gates a launch (`[certify]`, optional).
    #[serde(default)]
    pub certify: CertifyConfig,
    /// The controller→plant link through the network too (`[actuation]`, optional; the
    /// paper's Remark 1). Without it u1 = −y2 is direct and continuous.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuation: Option<ActuationConfig>,
}

/// The actuation channel: y2 sampled every `h`, event-triggered, delayed and possibly lost
/// on its way to the plant, which holds u1 = −ŷ2 from the last arrival. Its delay and
/// loss draws come from their own streams of `network.seed`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuationConfig {
    /// Sampling period of y2 (a multiple of `experiment.dt`).
    pub h: f64,
    /// Trigger threshold σ ≥ 0 (0: every sample is sent).
    #[serde(default)]
    pub sigma: f64,
    /// Trigger weight Ω ≻ 0 (rows; default the identity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<Vec<Vec<f64>>>,
    /// The trigger rule (default static).
    #[serde(default, skip_serializing_if = "TriggerKind::is_static")]
    pub kind: TriggerKind,
    /// Dynamic rule: λ, 0 < λ < 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// Dynamic rule: θ with θλ ≥ 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// Dynamic rule: η0 ≥ 0 (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta0: Option<f64>,
    /// The delay of the channel (default none).
    #[serde(default = "no_delay")]
    pub delay: DelayConfig,
    /// Packet loss of the channel (default none).
    #[serde(default, skip_serializing_if = "LossConfig::is_none")]
    pub loss: LossConfig,
    /// The controller side learns each packet's fate before its next sample.
    #[serde(default, skip_serializing_if = "is_false")]
    pub ack: bool,
    /// The first packet (t = 0) arrives undelayed and draws neither delay nor loss
    /// (default true).
    #[serde(default = "default_true")]
    pub first_packet_undelayed: bool,
    /// Drop a packet overtaken by a newer one already applied (default true).
    #[serde(default = "default_true")]
    pub drop_stale: bool,
}

impl ActuationConfig {
    /// The channel's trigger as a [`TriggerConfig`] (Ω defaulted to the identity of
    /// dimension `m`), so that one validation and one builder serve both channels.
    pub fn trigger(&self, m: usize) -> TriggerConfig {
        TriggerConfig {
            h: self.h,
            sigma: self.sigma,
            omega: self.omega.clone().unwrap_or_else(|| {
                (0..m)
                    .map(|i| (0..m).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
                    .collect()
            }),
            kind: self.kind,
            lambda: self.lambda,
            theta: self.theta,
            eta0: self.eta0,
        }
    }
}

fn no_delay() -> DelayConfig {
    DelayConfig {
        kind: DelayKind::Constant,
        min: 0.0,
        max: 0.0,
        file: None,
        values: None,
    }
}

/// Σ1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PlantConfig {
    /// The damped pendulum, damping `zeta`.
    Pendulum {
        /// Damping ζ ≥ 0.
        zeta: f64,
    },
    /// A linear pH system with H = ½xᵀmx.
    Linear(LinearConfig),
    /// A pH system with constant J, R, G and H as an expression over named states.
    Ph(PhConfig),
}

/// Σ2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ControllerConfig {
    /// H2 = k/2·x², R2 = zeta_c, G2 = 1.
    SpringDamper {
        /// Stiffness k > 0.
        k: f64,
        /// Damping ζc ≥ 0.
        zeta_c: f64,
    },
    /// A linear pH controller with H = ½xᵀmx.
    Linear(LinearConfig),
    /// A pH controller with constant J, R, G and H as an expression over named states.
    Ph(PhConfig),
}

/// A pH system from the file: state names, H as an expression over them (and named
/// parameters), constant J, R, G (the paper's Assumption 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhConfig {
    /// State names, in the order of x (trace columns, `experiment.x0`, `certify.region`).
    pub states: Vec<String>,
    /// H(x), e.g. `"p^2/2 + 1 - cos(q)"`: + − * / ^ (or **), parentheses, sin cos exp
    /// log sqrt tanh sinh cosh atan, the constant pi, the states and `params`.
    pub hamiltonian: String,
    /// Named constants the Hamiltonian may use (`params = { k = 3.0 }`).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub params: std::collections::BTreeMap<String, f64>,
    /// Structure matrix J (n × n, skew-symmetric).
    pub j: Vec<Vec<f64>>,
    /// Dissipation matrix R (n × n, symmetric positive semidefinite).
    pub r: Vec<Vec<f64>>,
    /// Input matrix G (n × m).
    pub g: Vec<Vec<f64>>,
    /// Units of the states, for traces and figures (optional; one per state).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub units: Vec<String>,
    /// Unit of the output y (optional).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub output_unit: String,
    /// Unit of H (optional).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub energy_unit: String,
}

/// Matrices of a linear pH system, as lists of rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearConfig {
    /// Structure matrix J (n × n, skew-symmetric).
    pub j: Vec<Vec<f64>>,
    /// Dissipation matrix R (n × n, symmetric positive semidefinite).
    pub r: Vec<Vec<f64>>,
    /// Input matrix G (n × m).
    pub g: Vec<Vec<f64>>,
    /// Energy matrix M of H = ½xᵀMx (n × n, symmetric positive definite).
    pub m: Vec<Vec<f64>>,
}

/// The periodic event trigger: sample y1 every h, transmit iff eᵀΩe ≥ σ yᵀΩy (static)
/// or iff η + θ(σ yᵀΩy − eᵀΩe) ≤ 0 (dynamic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerConfig {
    /// Sampling period h.
    pub h: f64,
    /// Threshold σ ≥ 0.
    pub sigma: f64,
    /// Weighting matrix Ω ≻ 0 (rows).
    pub omega: Vec<Vec<f64>>,
    /// The rule (default static, the paper's).
    #[serde(default, skip_serializing_if = "TriggerKind::is_static")]
    pub kind: TriggerKind,
    /// Dynamic rule: the filter rate λ of η, 0 < λ < 1 (accepted and unused by `static`,
    /// so that `--set trigger.kind=...` switches a file either way).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// Dynamic rule: θ, with θλ ≥ 1 (then η never goes negative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// Dynamic rule: η at the first sample, ≥ 0 (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta0: Option<f64>,
}

/// Which trigger rule a [`TriggerConfig`] describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TriggerKind {
    /// The paper's rule.
    #[default]
    Static,
    /// Girard's dynamic rule.
    Dynamic,
}

impl TriggerKind {
    pub(crate) fn is_static(&self) -> bool {
        *self == TriggerKind::Static
    }

    /// The name scenarios use.
    pub fn name(self) -> &'static str {
        match self {
            TriggerKind::Static => "static",
            TriggerKind::Dynamic => "dynamic",
        }
    }
}

/// Packet loss of the channel (`network.loss`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum LossConfig {
    /// Nothing is lost (the default).
    #[default]
    None,
    /// Each packet lost independently with probability `p`.
    Bernoulli {
        /// Loss probability in [0, 1].
        p: f64,
    },
    /// Bursty loss: a good/bad Markov chain with a loss probability per state.
    GilbertElliott {
        /// P(good → bad) per packet, in [0, 1].
        p_good_bad: f64,
        /// P(bad → good) per packet, in [0, 1].
        p_bad_good: f64,
        /// Loss probability in the good state (default 0).
        #[serde(default)]
        loss_good: f64,
        /// Loss probability in the bad state (default 1).
        #[serde(default = "default_one")]
        loss_bad: f64,
    },
    /// A recorded pattern, 1 = lost, 0 = delivered, replayed cyclically.
    Trace {
        /// The pattern (0 or 1 each; read as numbers so that a wrong one is named by
        /// validation); filled in from `file` when absent.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        values: Option<Vec<f64>>,
        /// A loss list file (0/1 per line), relative to the scenario file.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        file: Option<String>,
    },
}

impl LossConfig {
    pub(crate) fn is_none(&self) -> bool {
        *self == LossConfig::None
    }
}

/// The network between the plant's sampler and the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// The delay τ of transmitted packets.
    pub delay: DelayConfig,
    /// Seed of the delay stream (default 1).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The first packet arrives undelayed and draws no τ (default true).
    #[serde(default = "default_true")]
    pub first_packet_undelayed: bool,
    /// Drop a packet overtaken by a newer one already applied (default true).
    #[serde(default = "default_true")]
    pub drop_stale: bool,
    /// Packet loss (default none).
    #[serde(default, skip_serializing_if = "LossConfig::is_none")]
    pub loss: LossConfig,
    /// The sensor learns each packet's fate before its next sample and triggers against the
    /// last delivered value (default false: UDP-like, it triggers against the last sent).
    #[serde(default, skip_serializing_if = "is_false")]
    pub ack: bool,
}

/// Which delay model a [`DelayConfig`] describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DelayKind {
    /// Every packet delayed by τ = `max`.
    Constant,
    /// τ uniform on (`min`, `max`] (no delay when `max = 0`).
    Uniform,
    /// Replay of recorded delays (`values`, or `file`), cycling when exhausted.
    Trace,
}

/// The delay model. `min` and `max` are accepted for every kind so that switching the
/// kind with `--set` never breaks a file; `constant` uses `max`; `max = 0` is no delay.
/// `trace` replays `values` (or the file `file`, which the binaries read, relative to the
/// scenario file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelayConfig {
    /// Which model.
    pub kind: DelayKind,
    /// Smallest delay τm (s), default 0.
    #[serde(default)]
    pub min: f64,
    /// Largest delay τM (s), default 0.
    #[serde(default)]
    pub max: f64,
    /// Delay list file of a `trace` (one delay in seconds per line).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Recorded delays (s) of a `trace`; filled in from `file` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<f64>>,
}

/// The run: initial state, horizon, metric signal and grid step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Initial state (x1, x2).
    pub x0: Vec<f64>,
    /// Horizon T in seconds.
    pub duration: f64,
    /// Signal of the ISE/IAE/ITAE indices (default H1).
    #[serde(default)]
    pub metric: MetricSignal,
    /// Step of the grid integrator and of the distributed emulator.
    #[serde(default = "default_dt")]
    pub dt: f64,
}

/// Which LMI condition gates a launch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Condition {
    /// Hessian at the equilibrium only: local asymptotic stability (Theorem 1).
    Local,
    /// Every vertex of the Hessian polytope over a box of the plant's state
    /// (`certify.region`, or one searched for around x0): a certified region of attraction
    /// {V ≤ c} inside the box, and whether x0 is in it.
    Region,
    /// Every vertex of the Hessian polytope (Theorem 2, the all-vertex condition): global
    /// asymptotic stability when H is radially unbounded with a unique minimum, otherwise
    /// convergence of every trajectory to the set {∇H = 0}.
    #[default]
    Global,
}

impl Condition {
    /// The name scenarios and reports use ("local", "global").
    pub fn name(self) -> &'static str {
        match self {
            Condition::Local => "local",
            Condition::Region => "region",
            Condition::Global => "global",
        }
    }
}

/// What certification checks before a launch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CertifyConfig {
    /// The LMI condition that must hold (default global).
    #[serde(default)]
    pub condition: Condition,
    /// With loss and `network.ack = true`: the most consecutive lost transmissions the
    /// certificate assumes (δ_M = (d+1)h + τM). Absent: taken from a loss trace, and any
    /// other lossy model is not covered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_consecutive_losses: Option<u64>,
    /// The same for the actuation channel (with `actuation.loss` and `actuation.ack`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuation_max_consecutive_losses: Option<u64>,
    /// `condition = "region"`: the box of the plant's state the Hessian is bounded over,
    /// as state name → [lo, hi] with lo < 0 < hi (`region = { q = [-1.9, 1.9] }`). Absent:
    /// certify searches for a box around x0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<std::collections::BTreeMap<String, [f64; 2]>>,
}

fn default_seed() -> u64 {
    1
}
fn default_true() -> bool {
    true
}
fn default_one() -> f64 {
    1.0
}
fn is_false(b: &bool) -> bool {
    !*b
}
fn default_dt() -> f64 {
    0.001
}

/// The dotted key `{at}.{field}`, formatted only when a check fails: a run validates its
/// scenario before it starts, and the keys built for every check that passed were two
/// fifths of the validation of the paper's scenario (9.7 k of its instructions: 5.8 k).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Field<'a>(pub(crate) &'a str, pub(crate) &'static str);

impl std::fmt::Display for Field<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.0, self.1)
    }
}

/// A config matrix (a list of rows): non-empty, rectangular and finite, or an error
/// naming `key`.
pub(crate) fn matrix(
    key: impl std::fmt::Display,
    rows: &[Vec<f64>],
) -> Result<DMatrix<f64>, ScenarioError> {
    let nrows = rows.len();
    let ncols = rows.first().map_or(0, Vec::len);
    if nrows == 0 || ncols == 0 {
        return Err(ScenarioError::new(
            key.to_string(),
            "must be a non-empty matrix (a list of rows)",
        ));
    }
    if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != ncols) {
        return Err(ScenarioError::new(
            key.to_string(),
            format!("row {i} has {} entries, row 0 has {ncols}", r.len()),
        ));
    }
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err(ScenarioError::new(
            key.to_string(),
            "has a non-finite entry",
        ));
    }
    Ok(DMatrix::from_fn(nrows, ncols, |i, j| rows[i][j]))
}

fn linear(key: &str, c: &LinearConfig) -> Result<LinearPh, ScenarioError> {
    LinearPh::new(
        matrix(Field(key, "j"), &c.j)?,
        matrix(Field(key, "r"), &c.r)?,
        matrix(Field(key, "g"), &c.g)?,
        matrix(Field(key, "m"), &c.m)?,
    )
    .map_err(|e| ScenarioError::new(key, e.to_string()))
}

fn expression(key: &str, role: &'static str, c: &PhConfig) -> Result<ExpressionPh, ScenarioError> {
    let spec = ExpressionSpec {
        role,
        states: &c.states,
        hamiltonian: &c.hamiltonian,
        params: &c.params,
        j: matrix(Field(key, "j"), &c.j)?,
        r: matrix(Field(key, "r"), &c.r)?,
        g: matrix(Field(key, "g"), &c.g)?,
        units: &c.units,
        output_unit: &c.output_unit,
        energy_unit: &c.energy_unit,
    };
    ExpressionPh::new(&spec).map_err(|e| ScenarioError::new(format!("{key}.{}", e.key), e.message))
}

/// A delay list file as the TOML array of a trace's `values`.
fn delay_values(text: &str) -> Result<toml::Value, String> {
    let v = crate::delay::parse_delay_list(text).map_err(|e| e.to_string())?;
    Ok(toml::Value::Array(
        v.into_iter().map(toml::Value::Float).collect(),
    ))
}

/// A loss list file as the TOML array of a trace's `values` (0/1 integers).
fn loss_values(text: &str) -> Result<toml::Value, String> {
    let v = crate::loss::parse_loss_list(text).map_err(|e| e.to_string())?;
    Ok(toml::Value::Array(
        v.into_iter()
            .map(|l| toml::Value::Integer(i64::from(l)))
            .collect(),
    ))
}

impl Scenario {
    /// Parses TOML text, applies `key=value` overrides, deserialises and validates.
    pub fn from_toml_str(text: &str, overrides: &[String]) -> Result<Self, ScenarioError> {
        Self::from_toml_str_with_files(text, overrides, &|path| {
            Err(format!("no file access here (asked for `{path}`)"))
        })
    }

    /// Like [`Scenario::from_toml_str`], and a `trace` delay with a `file` gets its
    /// `values` from `read_file(path)` (the caller does the IO; paths are as written).
    pub fn from_toml_str_with_files(
        text: &str,
        overrides: &[String],
        read_file: &dyn Fn(&str) -> Result<String, String>,
    ) -> Result<Self, ScenarioError> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            ScenarioError::new("<file>", e.to_string().trim().replace('\n', " "))
        })?;
        if is_multi_loop(&table) {
            return Err(ScenarioError::new(
                "<file>",
                "this is a multi-loop scenario ([medium], [[loops]]); `hamnet sim` and \
                 `certify check` run it, this command takes a single loop",
            ));
        }
        for o in overrides {
            let (key, value) = parse_override(o)?;
            apply_override(&mut table, &key, value)?;
        }
        for table_key in ["network", "actuation"] {
            for (model, values_of) in [
                (
                    "delay",
                    &delay_values as &dyn Fn(&str) -> Result<toml::Value, String>,
                ),
                ("loss", &loss_values),
            ] {
                let Some(d) = table
                    .get_mut(table_key)
                    .and_then(|n| n.get_mut(model))
                    .and_then(|d| d.as_table_mut())
                else {
                    continue;
                };
                let is_trace = d.get("kind").and_then(|k| k.as_str()) == Some("trace");
                if !is_trace || d.contains_key("values") {
                    continue;
                }
                let Some(path) = d.get("file").and_then(|f| f.as_str()).map(str::to_string) else {
                    continue;
                };
                let key = format!("{table_key}.{model}.file");
                let text = read_file(&path)
                    .map_err(|e| ScenarioError::new(&key, format!("cannot read `{path}`: {e}")))?;
                let values = values_of(&text)
                    .map_err(|e| ScenarioError::new(&key, format!("`{path}`: {e}")))?;
                d.insert("values".into(), values);
            }
        }
        Self::from_table(table)
    }

    /// Deserialises an already-merged TOML tree and validates it.
    pub fn from_table(table: toml::Table) -> Result<Self, ScenarioError> {
        let value = toml::Value::Table(table);
        let scenario: Scenario = serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            let key = if path == "." || path.is_empty() {
                "<file>".to_string()
            } else {
                path
            };
            ScenarioError::new(key, e.into_inner().to_string())
        })?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// The plant model Σ1 the scenario names.
    pub fn build_plant(&self) -> Result<Model, ScenarioError> {
        Ok(match &self.plant {
            PlantConfig::Pendulum { zeta } => Model::Pendulum(
                Pendulum::new(*zeta)
                    .map_err(|e| ScenarioError::new("plant.zeta", e.to_string()))?,
            ),
            PlantConfig::Linear(c) => Model::Linear(linear("plant", c)?),
            PlantConfig::Ph(c) => Model::Expression(expression("plant", "Plant", c)?),
        })
    }

    /// The controller model Σ2 the scenario names.
    pub fn build_controller(&self) -> Result<Model, ScenarioError> {
        Ok(match &self.controller {
            ControllerConfig::SpringDamper { k, zeta_c } => {
                Model::Linear(LinearPh::spring_damper(*k, *zeta_c).map_err(|e| {
                    let key = if e.to_string().starts_with("k ") {
                        "controller.k"
                    } else {
                        "controller.zeta_c"
                    };
                    ScenarioError::new(key, e.to_string())
                })?)
            }
            ControllerConfig::Linear(c) => Model::Linear(linear("controller", c)?),
            ControllerConfig::Ph(c) => {
                Model::Expression(expression("controller", "Controller", c)?)
            }
        })
    }

    /// The trigger's weighting matrix Ω (m × m).
    pub fn omega(&self) -> DMatrix<f64> {
        DMatrix::from_fn(
            self.trigger.omega.len(),
            self.trigger.omega.len(),
            |i, j| self.trigger.omega[i][j],
        )
    }

    /// The delay model; a `trace` must have had its `values` filled in (from `file` by
    /// the binaries) before this is called, which validation guarantees.
    pub fn delay_model(&self) -> DelayModel {
        self.network.delay.model()
    }
}

impl DelayConfig {
    /// The delay model; a `trace` must have had its `values` filled in.
    pub fn model(&self) -> DelayModel {
        let d = self;
        match d.kind {
            DelayKind::Constant => DelayModel::Constant(d.max),
            DelayKind::Uniform if d.max == 0.0 => DelayModel::Constant(0.0),
            DelayKind::Uniform => DelayModel::Uniform {
                min: d.min,
                max: d.max,
            },
            DelayKind::Trace => DelayModel::Replay(d.values.clone().unwrap_or_default()),
        }
    }
}

impl Scenario {
    /// The loss model; a `trace` must have had its `values` filled in (validation
    /// guarantees it).
    pub fn loss_model(&self) -> LossModel {
        self.network.loss.model()
    }

    /// The trigger rule (static, or dynamic with its validated parameters).
    pub fn trigger_rule(&self) -> TriggerRule {
        self.trigger.rule()
    }

    /// The actuation channel's delay model, loss model and trigger rule, when it is
    /// networked.
    pub fn actuation_models(&self) -> Option<(DelayModel, LossModel, TriggerRule)> {
        let a = self.actuation.as_ref()?;
        Some((a.delay.model(), a.loss.model(), a.trigger(1).rule()))
    }

    /// Number of grid steps per actuation sampling period (validated to be an integer).
    pub fn steps_per_actuation(&self) -> Option<u64> {
        let a = self.actuation.as_ref()?;
        Some((a.h / self.experiment.dt).round() as u64)
    }

    /// Index of the last actuation sampling instant in [0, T].
    pub fn last_actuation_sample(&self) -> Option<u64> {
        let a = self.actuation.as_ref()?;
        Some((self.experiment.duration / a.h + 1e-9).floor() as u64)
    }

    /// The actuation trigger's Ω (identity when not given).
    pub fn actuation_omega(&self) -> Option<DMatrix<f64>> {
        let a = self.actuation.as_ref()?;
        let m = self.trigger.omega.len();
        let o = a.trigger(m).omega;
        Some(DMatrix::from_fn(o.len(), o.len(), |i, j| o[i][j]))
    }
}

impl LossConfig {
    /// The loss model; a `trace` must have had its `values` filled in (validation
    /// guarantees it).
    pub fn model(&self) -> LossModel {
        match self {
            LossConfig::None => LossModel::None,
            LossConfig::Bernoulli { p } => LossModel::Bernoulli { p: *p },
            LossConfig::GilbertElliott {
                p_good_bad,
                p_bad_good,
                loss_good,
                loss_bad,
            } => LossModel::GilbertElliott {
                p_good_bad: *p_good_bad,
                p_bad_good: *p_bad_good,
                loss_good: *loss_good,
                loss_bad: *loss_bad,
            },
            LossConfig::Trace { values, .. } => {
                LossModel::Replay(values.iter().flatten().map(|&v| v == 1.0).collect())
            }
        }
    }
}

impl TriggerConfig {
    /// The trigger rule (static, or dynamic with its validated parameters).
    pub fn rule(&self) -> TriggerRule {
        match self.kind {
            TriggerKind::Static => TriggerRule::Static,
            TriggerKind::Dynamic => TriggerRule::Dynamic {
                lambda: self.lambda.unwrap_or(f64::NAN),
                theta: self.theta.unwrap_or(f64::NAN),
                eta0: self.eta0.unwrap_or(0.0),
            },
        }
    }
}

impl Scenario {
    /// (τm, τM) of the delay model: what certification uses.
    pub fn delay_bounds(&self) -> (f64, f64) {
        self.delay_model().bounds()
    }

    /// δ_M = h + τM.
    pub fn delta_max(&self) -> f64 {
        self.trigger.h + self.delay_bounds().1
    }

    /// Number of grid steps per sampling period (h / dt, validated to be an integer).
    pub fn steps_per_sample(&self) -> u64 {
        (self.trigger.h / self.experiment.dt).round() as u64
    }

    /// The box of `certify.region` over the plant's states (`None` without one).
    pub fn region_box(&self) -> Result<Option<crate::ph::StateBox>, ScenarioError> {
        let Some(region) = &self.certify.region else {
            return Ok(None);
        };
        let plant = self.build_plant()?;
        let names = crate::sim::TraceLayout::plant_state_names(&plant);
        let mut b = crate::ph::StateBox::unbounded(names.len());
        for (name, [lo, hi]) in region {
            let key = format!("certify.region.{name}");
            let i = names.iter().position(|n| n == name).ok_or_else(|| {
                ScenarioError::new(
                    &key,
                    format!("`{name}` is not a plant state ({})", names.join(", ")),
                )
            })?;
            if !(lo.is_finite() && hi.is_finite() && *lo < 0.0 && *hi > 0.0) {
                return Err(ScenarioError::new(
                    &key,
                    format!("must be [lo, hi] with lo < 0 < hi, got [{lo}, {hi}]"),
                ));
            }
            b.0[i] = Some((*lo, *hi));
        }
        Ok(Some(b))
    }

    /// The metric signal resolved against the plant's states.
    pub fn metric(&self) -> Result<crate::metrics::Metric, ScenarioError> {
        self.metric_for(&self.build_plant()?)
    }

    /// The metric signal resolved against `plant` (the scenario's, already built).
    pub fn metric_for(
        &self,
        plant: &dyn crate::ph::PortHamiltonian,
    ) -> Result<crate::metrics::Metric, ScenarioError> {
        self.experiment
            .metric
            .resolve_for(plant)
            .map_err(|problem| ScenarioError::new("experiment.metric", problem))
    }

    /// Index of the last grid tick (the tick at T): ticks run 0 ..= `ticks()`.
    pub fn ticks(&self) -> u64 {
        (self.experiment.duration / self.experiment.dt).round() as u64
    }

    /// Index of the last sampling instant ℓh in [0, T] (a 1e-9 guard absorbs rounding of T/h).
    pub fn last_sample(&self) -> u64 {
        (self.experiment.duration / self.trigger.h + 1e-9).floor() as u64
    }

    /// Canonical TOML of the resolved scenario (overrides applied).
    pub fn to_canonical_toml(&self) -> String {
        toml::to_string(self).expect("a validated scenario serialises")
    }

    /// SHA-256 of the canonical TOML: what certificates and peers compare.
    pub fn hash(&self) -> ScenarioHash {
        ScenarioHash::of(&self.to_canonical_toml())
    }
}

#[cfg(test)]
mod tests;
