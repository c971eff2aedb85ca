//! The three roles of the loop as small state machines: [`PlantRole`], [`NetworkRole`]
//! and [`ControllerRole`]. A role knows nothing about clocks, processes or iceoryx2: it
//! is driven tick by tick through [`TickRole`] by a scheduler — the in-process one here
//! (the `grid` simulator), or the lock-step and realtime schedulers of `transport` that
//! run it as an OS process. The network can also be driven by events
//! ([`EventRole`]: a realtime network sleeps until its next delivery instead of waking
//! every tick). The same role code runs under every scheduler, which is why a lock-step
//! run is bit-identical to the grid simulation.
//!
//! One tick k of a role, as every scheduler runs it:
//! 1. [`TickRole::begin`]: emit what depends on the state at k only (the plant's sample,
//!    the controller's y2(k)).
//! 2. Inputs are accepted ([`TickRole::accept`]); a lock-step scheduler first waits until
//!    [`TickRole::ready`], telling its peers its [`TickRole::progress`] before it blocks.
//! 3. [`TickRole::apply`]: take the inputs for tick k (and emit what they cause).
//! 4. The scheduler records the role's trace row, then [`TickRole::step`] advances to k+1
//!    (not after the last tick).

mod controller;
mod in_process;
mod messages;
mod multi_in_process;
mod network;
mod plant;
mod shared_network;

pub use controller::ControllerRole;
pub use in_process::{run_in_process, InProcessRun};
pub use messages::{Delivery, NetEvent, NetInput, Output, PlantInput, Port, Sample, MAX_PORT};
pub use multi_in_process::{run_multi_in_process, LoopRun, MultiRun, IN_FLIGHT_AT_END};
pub use network::NetworkRole;
pub use plant::PlantRole;
pub use shared_network::{DelayStats, LoopEvent, LoopSample, SharedNetworkRole, ALL_LOOPS};

/// Why a role cannot go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoleError {
    /// A value of the loop became NaN or infinite.
    #[error("non-finite value: {0}")]
    NonFinite(String),
    /// A peer sent something the protocol does not allow (out of order, missing).
    #[error("protocol violation: {0}")]
    Protocol(String),
    /// The scenario cannot be built into the role (a model, the metric signal).
    #[error(transparent)]
    Scenario(#[from] crate::ScenarioError),
    /// The run's row sink asked to stop (the run it is the reference of ended).
    #[error("cancelled")]
    Cancelled,
}

/// A role stepped on the dt grid. See the module documentation for the order of calls.
pub trait TickRole {
    /// What the role receives from its peers.
    type Input;
    /// What the role emits.
    type Output;

    /// Index of the last tick of the run (the tick at T).
    fn last_tick(&self) -> u64;
    /// Emits what tick `k` produces before any input for `k` is needed.
    fn begin(&mut self, k: u64, out: &mut Vec<Self::Output>) -> Result<(), RoleError>;
    /// Takes one message from a peer.
    fn accept(&mut self, input: Self::Input) -> Result<(), RoleError>;
    /// Lock-step: whether everything tick `k` depends on has been accepted.
    fn ready(&self, k: u64) -> bool;
    /// Lock-step: what to tell the peers before blocking at tick `k` (every tick before
    /// `k` is complete), if anything.
    fn progress(&self, k: u64) -> Option<Self::Output>;
    /// Takes the inputs for tick `k`; emits what they cause.
    fn apply(&mut self, k: u64, out: &mut Vec<Self::Output>) -> Result<(), RoleError>;
    /// Advances the role's state from tick `k` to `k + 1`.
    fn step(&mut self, k: u64) -> Result<(), RoleError>;

    /// Lock-step: the first tick at or after `k` (and at most [`TickRole::last_tick`]) at
    /// which the role does anything, given what it has accepted so far. A scheduler may
    /// go straight to it: the ticks in between would have emitted nothing, needed no
    /// input and left the state as it was. Why: the network has something to do at its
    /// sampling ticks and releases only, and looping over the ~200 idle ticks between
    /// them was on the critical path of every sampling period. The default is `k` (a
    /// role that steps every tick skips nothing). A role whose ports record a row per
    /// tick must not skip.
    fn next_active_tick(&self, k: u64) -> u64 {
        k
    }
}

/// A role driven by events on a continuous clock (the realtime network).
pub trait EventRole {
    /// What the role emits.
    type Output;

    /// Whether the role still expects input from its peer (a silent peer is then hung).
    fn awaiting_input(&self) -> bool;
    /// The simulated time of the next thing the role will do by itself, if any.
    fn next_due(&self) -> Option<f64>;
    /// Does everything due at or before simulated time `t`.
    fn release_due(&mut self, t: f64, out: &mut Vec<Self::Output>) -> Result<(), RoleError>;
    /// Whether the role has nothing left to do in this run.
    fn finished(&self) -> bool;
}

/// Checks that every value is finite, naming what it is and when.
pub(crate) fn finite(values: &[f64], what: &str, t: f64) -> Result<(), RoleError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(RoleError::NonFinite(format!(
            "{what} {values:?} at t = {t}"
        )))
    }
}
