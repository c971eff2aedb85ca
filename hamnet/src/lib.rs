//! hamnet core: port-Hamiltonian models, their networked interconnection, the periodic
//! event trigger, delay models, metrics, scenarios and the deterministic reference
//! simulator.
//!
//! Invariants: this crate does no IO (no files, no clock, no threads) and owns no
//! iceoryx2 node. Everything is a pure function of a [`scenario::Scenario`] and its seed,
//! so the simulator is the reference the distributed emulator is checked against.

pub mod delay;
pub mod expr;
pub mod falsify;
pub mod interconnection;
pub mod link;
pub mod loss;
pub mod medium;
pub mod metrics;
pub mod ph;
pub mod roles;
pub mod scenario;
pub mod sim;
pub mod tables;
pub mod trig;
pub mod trigger;

pub use scenario::{Condition, Scenario, ScenarioError, ScenarioHash};
pub use sim::{simulate, Integrator, SimOptions, SimResult};

/// The paper's pendulum scenario (scenarios/paper.toml), embedded so that table commands
/// and tests work from any directory.
pub const PAPER_SCENARIO: &str = include_str!("../../scenarios/paper.toml");
