//! transport: what plant, network and controller share — `#[repr(C)]` payloads, service
//! names under a per-run prefix, node set-up and stale-resource cleanup, the start barrier
//! with its scenario-hash check, wake-ups, stop messages, peer supervision, clocks and the
//! trace files. None of it knows the model, the trigger or the delay: those are the core
//! library's, called by the role crates.

pub mod args;
pub mod cleanup;
pub mod clock;
pub mod cpu_latency;
pub mod driver;
pub mod error;
pub mod logging;
pub mod names;
pub mod payloads;
pub mod role;
pub mod run_id;
pub mod schedule;
pub mod session;
pub mod stats;
pub mod summary;

pub use args::ProcessArgs;
pub use cleanup::clean_stale_resources;
pub use driver::run_role;
pub use error::RunError;
pub use role::{Mode, Role};
pub use run_id::RunId;
pub use session::{RunSpec, Session};
