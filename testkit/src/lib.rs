//! Test helpers shared by the integration tests of the process crates and of `hamnet`:
//! never a dependency of production code.

pub mod binary_checks;
mod guard;
mod watchdog;

pub use guard::RunGuard;
pub use watchdog::{output_with_watchdog, wait_or_kill};
