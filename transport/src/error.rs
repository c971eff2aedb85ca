//! Why a process stops before the end of the run. Each variant has an exit status.

use crate::role::Role;

/// Why a process stops before the end of the run; each variant has an exit status
/// ([`RunError::exit_code`]).
#[derive(Debug, Clone, thiserror::Error)]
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
    #[error("a process (pid {pid}) announced an unknown role {role} at the start barrier")]
    Stranger { pid: u32, role: u32 },
    #[error("start barrier: no {missing} joined within {timeout_s} s")]
    BarrierTimeout { missing: String, timeout_s: f64 },
    #[error("non-finite value: {0}")]
    NonFinite(String),
    /// An iceoryx2 operation failed; `source` is iceoryx2's own error.
    #[error("iceoryx2: {op}: {source}")]
    Ipc {
        /// What this process was doing.
        op: &'static str,
        /// iceoryx2's error.
        source: std::sync::Arc<dyn std::error::Error + Send + Sync>,
    },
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

/// Maps an iceoryx2 error into [`RunError::Ipc`], keeping it as the source, with what
/// was being done.
pub fn ipc<E: std::error::Error + Send + Sync + 'static>(
    op: &'static str,
) -> impl FnOnce(E) -> RunError {
    move |e| RunError::Ipc {
        op,
        source: std::sync::Arc::new(e),
    }
}
