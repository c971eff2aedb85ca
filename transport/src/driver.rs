//! The frame every process runs in: load the scenario, join the run, run the role's loop,
//! and leave a summary behind whatever happens (completed, failed or interrupted).

use crate::args::ProcessArgs;
use crate::error::RunError;
use crate::role::Role;
use crate::session::Session;
use crate::summary::ProcessSummary;
use std::path::Path;
use std::time::Instant;

/// A role's loop: runs the process's part of the run, filling in its figures.
pub type RoleLoop =
    fn(&mut Session, &hamnet::Scenario, &Path, &mut ProcessSummary) -> Result<(), RunError>;

/// Runs `role` to the end of the run; writes `<role>.json` (also on failure, with the
/// error) and tells the peers when this process stops early.
pub fn run_role(
    role: Role,
    args: &ProcessArgs,
    body: RoleLoop,
) -> Result<ProcessSummary, RunError> {
    args.stop_with_parent()?;
    let (scenario, spec) = args.load()?;
    args.apply_priority()?;
    let cpu_latency = args.cpu_latency_request();
    let out = args.out_dir();
    let mut summary = ProcessSummary::new(role, &spec);
    summary.cpu_latency = cpu_latency.state;
    let started = Instant::now();
    let run_id = spec.run_id.clone();
    let mut session = match Session::open(role, spec) {
        Ok(s) => s,
        Err(e) => {
            crate::cleanup::leave_run(&run_id);
            return Err(e);
        }
    };
    let result = body(&mut session, &scenario, &out, &mut summary);
    summary.wall_time_s = started.elapsed().as_secs_f64();
    summary.peak_rss_kb = crate::summary::peak_rss_kb();
    let outcome = match result {
        Ok(()) => {
            session.announce_done();
            summary.completed = true;
            summary.write(&out).map(|()| summary)
        }
        Err(e) => {
            let e = session.fail(e);
            summary.error = Some(e.to_string());
            summary.write(&out).and(Err(e))
        }
    };
    // The node first, then the run's files if this process was its last.
    drop(session);
    crate::cleanup::leave_run(&run_id);
    outcome
}

/// The exit status of a process's `main` for the outcome of its run (documented in each
/// binary: 0 completed, 1 failed, 2 bad input, 130 interrupted); says why on stderr.
pub fn exit_code(role: Role, outcome: Result<ProcessSummary, RunError>) -> std::process::ExitCode {
    match outcome {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // Not eprintln!: it panics when stderr cannot be written (a full disk).
            use std::io::Write as _;
            let _ = writeln!(std::io::stderr(), "{}: {e}", role.name());
            std::process::ExitCode::from(e.exit_code())
        }
    }
}
