//! Why a process stops before the end of the run. Each variant has an exit status.

use crate::role::Role;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error("bad input: {0}")]
    BadInput(String),
    #[error("interrupted (SIGINT/SIGTERM)")]
    Interrupted,
    #[error("stopped because the {role} was interrupted")]
    PeerInterrupted { role: Role },
    #[error("stopped because the {role} failed: {reason}")]
    PeerFailed { role: Role, reason: String },
    #[error("the {role} (pid {pid}) died")]
    PeerDied { role: Role, pid: u32 },
    #[error("no progress from the {role} for {waited_s:.2} s (hung?)")]
    PeerHung { role: Role, waited_s: f64 },
    #[error("the {role} (pid {pid}) runs a different {what}: {theirs}, this process: {ours}")]
    Mismatch {
        role: Role,
        pid: u32,
        what: &'static str,
        theirs: String,
        ours: String,
    },
    #[error("two processes claim the role {role} (pids {first} and {second})")]
    DuplicateRole { role: Role, first: u32, second: u32 },
    #[error("start barrier: no {missing} joined within {timeout_s} s")]
    BarrierTimeout { missing: String, timeout_s: f64 },
    #[error("non-finite value: {0}")]
    NonFinite(String),
    #[error("iceoryx2: {0}")]
    Ipc(String),
    #[error("the {peer} broke the protocol: {what}")]
    Protocol { peer: Role, what: String },
    #[error("trace files: {0}")]
    Io(String),
}

impl RunError {
    /// Exit status: 2 bad input, 130 interrupted (here or in a peer), 1 any other failure.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::BadInput(_) => 2,
            RunError::Interrupted | RunError::PeerInterrupted { .. } => 130,
            _ => 1,
        }
    }
}

/// A scenario the models cannot be built from is bad input to a process.
impl From<hamnet::scenario::ScenarioError> for RunError {
    fn from(e: hamnet::scenario::ScenarioError) -> Self {
        RunError::BadInput(e.to_string())
    }
}

/// A role's own failure: a non-finite value, or a peer that broke the protocol (the
/// role cannot tell which peer; [`RunError::from_role`] names it).
impl RunError {
    /// Maps a role's error, naming `peer` as the sender when the protocol was broken.
    pub fn from_role(e: hamnet::roles::RoleError, peer: Role) -> Self {
        match e {
            hamnet::roles::RoleError::NonFinite(what) => RunError::NonFinite(what),
            hamnet::roles::RoleError::Protocol(what) => RunError::Protocol { peer, what },
        }
    }
}

/// A run id that cannot name services and files is bad input.
impl From<crate::run_id::BadRunId> for RunError {
    fn from(e: crate::run_id::BadRunId) -> Self {
        RunError::BadInput(e.to_string())
    }
}

/// Maps any iceoryx2 error into [`RunError::Ipc`] with context.
pub fn ipc<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> RunError + '_ {
    move |e| RunError::Ipc(format!("{what}: {e:?}"))
}
