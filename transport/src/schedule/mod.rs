//! Schedulers: what drives a role of the core (`hamnet::roles`) as an OS process. A
//! role knows nothing about clocks or iceoryx2; its [`Ports`] (written by each process
//! crate) turn its outputs into messages and messages into its inputs; a scheduler
//! decides *when* each step runs:
//!
//! - [`lockstep`]: virtual time. A tick runs as soon as its inputs are in; before
//!   blocking, the role tells its peers how far it got. Bit-identical to the in-process
//!   grid simulation, because the same role code runs in the same per-tick order.
//! - [`realtime`]: the wall clock. [`realtime::ticks`] runs a periodic loop on absolute
//!   deadlines with whatever inputs have arrived; [`realtime::events`] sleeps until the
//!   role's next due instant (the network's next delivery) or until an input arrives.
//!
//! [`run_ticks`] and [`run_events`] pick the scheduler of the run's mode, so no process
//! crate and no role branches on the mode.

pub mod lockstep;
pub mod realtime;
mod stall;

pub use stall::StallWatch;

use crate::error::RunError;
use crate::role::{Mode, Role};
use crate::session::Session;
use crate::stats::CycleStats;
use hamnet::roles::{EventRole, TickRole};

/// How one role's process talks to its peers and to its trace files.
pub trait Ports {
    /// The role these ports serve.
    type Role;
    /// What the role emits.
    type Out;

    /// The peer this role waits for: its silence is a hang, its bad messages a protocol
    /// violation.
    fn peer(&self) -> Role;
    /// Publishes (or queues) one output of the role.
    fn send(&mut self, session: &Session, msg: Self::Out) -> Result<(), RunError>;
    /// Publishes what is queued; with `wake`, notifies the peers that may be blocked
    /// waiting for it (the lock-step scheduler asks for that, the realtime ones do not:
    /// their peers poll at their own deadlines, and a notification is a syscall).
    fn flush(&mut self, session: &Session, wake: bool) -> Result<(), RunError>;
    /// Hands every message that has arrived to the role; returns how many there were.
    fn receive(&mut self, role: &mut Self::Role) -> Result<usize, RunError>;
    /// Records the role's trace row of tick `k` (after its inputs, before its step).
    fn record(&mut self, _k: u64, _role: &Self::Role) -> Result<(), RunError> {
        Ok(())
    }
    /// Realtime: called after each tick with the timing so far (for live status files).
    fn tick_done(&mut self, _k: u64, _timing: &CycleStats) -> Result<(), RunError> {
        Ok(())
    }
    /// Realtime: called when input arrived, to tell silent peers this process is alive.
    fn heartbeat(&mut self, _session: &Session) -> Result<(), RunError> {
        Ok(())
    }
}

/// Runs a tick role to the end of the run under the run's mode; returns the realtime
/// timing (None in lock-step).
pub fn run_ticks<R, P>(
    session: &mut Session,
    dt: f64,
    role: &mut R,
    ports: &mut P,
) -> Result<Option<CycleStats>, RunError>
where
    R: TickRole,
    P: Ports<Role = R, Out = R::Output>,
{
    match session.spec.mode {
        Mode::Lockstep => lockstep::ticks(session, role, ports).map(|()| None),
        Mode::Realtime => realtime::ticks(session, dt, role, ports).map(Some),
    }
}

/// Runs a role that is a tick role in lock-step and an event role in realtime (the
/// network) to the end of the run.
pub fn run_events<R, P>(session: &mut Session, role: &mut R, ports: &mut P) -> Result<(), RunError>
where
    R: TickRole + EventRole<Output = <R as TickRole>::Output>,
    P: Ports<Role = R, Out = <R as TickRole>::Output>,
{
    match session.spec.mode {
        Mode::Lockstep => lockstep::ticks(session, role, ports),
        Mode::Realtime => realtime::events(session, role, ports),
    }
}

/// Sends every queued output of the role through its ports.
fn send_all<P: Ports>(
    session: &Session,
    ports: &mut P,
    out: &mut Vec<P::Out>,
) -> Result<(), RunError> {
    for msg in out.drain(..) {
        ports.send(session, msg)?;
    }
    Ok(())
}
