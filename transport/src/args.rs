//! Command-line arguments shared by `plant`, `controller` and `network`.

use crate::cpu_latency::CpuLatencyRequest;
use crate::error::RunError;
use crate::role::Mode;
use crate::run_id::RunId;
use crate::session::RunSpec;
use hamnet::Scenario;
use std::path::PathBuf;
use std::time::Duration;

/// The command line every process of a run takes (flattened into each binary's `Cli`).
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessArgs {
    /// Scenario file (TOML); all three processes must run the same one.
    #[arg(long)]
    pub scenario: PathBuf,
    /// Override a scenario key: --set trigger.sigma=0.5 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Run id: the three processes of a run find each other by it.
    #[arg(long, default_value = "demo")]
    pub run: RunId,
    /// lockstep (virtual time, deterministic) or realtime (wall clock).
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: Mode,
    /// Realtime speed factor: 2 runs twice as fast as the wall clock.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Directory for this process's trace and summary (default runs/<run>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seconds to wait at the start barrier for the other two processes.
    #[arg(long, default_value_t = 120.0)]
    pub barrier_timeout: f64,
    /// Realtime only: run under SCHED_FIFO with this priority (1–99) and locked memory.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// Let idle CPUs enter deep idle states (saves power; wake-ups get slower). By
    /// default the process asks the kernel for a 0 µs CPU wake-up latency for the run
    /// (`/dev/cpu_dma_latency`, needs root).
    #[arg(long)]
    pub allow_cpu_idle: bool,
    /// Record every N-th tick's row in the trace (and the last tick's).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub trace_every: u64,
    /// Stop as on Ctrl-C (SIGTERM) when the process PID, which must be this process's
    /// parent, exits — also by SIGKILL. `hamnet launch` passes its own pid.
    #[arg(long, value_name = "PID")]
    pub stop_with: Option<u32>,
}

impl ProcessArgs {
    /// Applies `--stop-with`: the kernel sends this process SIGTERM when its parent
    /// exits (PR_SET_PDEATHSIG). A parent that is not PID (it exited before the request
    /// was made, and this process was handed to another) is the same as one that exits
    /// now: SIGTERM at once.
    pub fn stop_with_parent(&self) -> Result<(), RunError> {
        let Some(pid) = self.stop_with else {
            return Ok(());
        };
        // SAFETY: prctl with an integer argument, getppid and raise have no memory effects.
        unsafe {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(RunError::Io(format!(
                    "cannot ask to be stopped with process {pid}: {}",
                    std::io::Error::last_os_error()
                )));
            }
            if libc::getppid() as u32 != pid {
                libc::raise(libc::SIGTERM);
            }
        }
        Ok(())
    }

    /// Directory for this process's trace and summary: `--out`, or `runs/<run id>`.
    pub fn out_dir(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(&self.run))
    }

    /// Applies `--rt-priority` (realtime mode only).
    pub fn apply_priority(&self) -> Result<(), RunError> {
        match (self.mode, self.rt_priority) {
            (Mode::Realtime, Some(p)) => {
                crate::clock::realtime_priority(p).map_err(RunError::BadInput)
            }
            _ => Ok(()),
        }
    }

    /// The CPU wake-up latency request for the run (held until dropped).
    pub fn cpu_latency_request(&self) -> CpuLatencyRequest {
        if self.allow_cpu_idle {
            return CpuLatencyRequest::declined();
        }
        let r = CpuLatencyRequest::hold(0);
        if let Some(why) = &r.reason {
            tracing::warn!(
                "cannot request a low CPU wake-up latency ({why}); wake-ups will be slower \
                 (--allow-cpu-idle does without it)"
            );
        }
        r
    }

    /// Range checks of `--speed` and `--barrier-timeout` (every process, any scenario).
    pub fn check_numbers(&self) -> Result<(), RunError> {
        check_speed(self.speed).map_err(RunError::BadInput)?;
        if !(self.barrier_timeout.is_finite()
            && self.barrier_timeout > 0.0
            && self.barrier_timeout <= MAX_BARRIER_TIMEOUT_S)
        {
            return Err(RunError::BadInput(format!(
                "--barrier-timeout must be in (0, {MAX_BARRIER_TIMEOUT_S}] s, got {}",
                self.barrier_timeout
            )));
        }
        Ok(())
    }

    /// Loads the scenario and derives the run spec. The stall timeout is three sampling
    /// periods of wall time (at least 0.5 s in realtime, 2 s in lock-step, where a
    /// period takes microseconds and only a hang is that slow).
    pub fn load(&self) -> Result<(Scenario, RunSpec), RunError> {
        self.check_numbers()?;
        let s = hamnet_io::load_scenario(&self.scenario, &self.set)
            .map_err(|e| RunError::BadInput(format!("scenario error: {e}")))?;
        let m = s
            .build_plant()
            .map(|p| hamnet::ph::PortHamiltonian::port_dim(&p))
            .unwrap_or(1);
        if m > crate::payloads::MAX_PORT {
            return Err(RunError::BadInput(format!(
                "the distributed emulator carries at most {} port dimensions, the plant has {m}",
                crate::payloads::MAX_PORT
            )));
        }
        check_period(s.experiment.dt, self.speed).map_err(RunError::BadInput)?;
        let h = s.trigger.h;
        let stall = match self.mode {
            Mode::Realtime => (3.0 * h / self.speed).max(0.5),
            Mode::Lockstep => (3.0 * h).max(2.0),
        };
        let spec = RunSpec {
            run_id: self.run.clone(),
            mode: self.mode,
            speed: self.speed,
            scenario_hash: s.hash(),
            stall_timeout: Duration::from_secs_f64(stall),
            barrier_timeout: Duration::from_secs_f64(self.barrier_timeout),
            trace_every: self.trace_every,
        };
        Ok((s, spec))
    }
}

/// Longest start-barrier wait accepted (s): a day.
pub const MAX_BARRIER_TIMEOUT_S: f64 = 86_400.0;
/// Realtime speed factors accepted.
pub const SPEED_RANGE: (f64, f64) = (1e-3, 1e3);
/// Shortest wall-clock period dt/speed a realtime run accepts (s): below it no sleeping
/// loop on this kind of machine holds its deadlines (wake-ups take tens of µs).
pub const MIN_PERIOD_S: f64 = 50e-6;

/// Checks a `--speed`.
pub fn check_speed(speed: f64) -> Result<(), String> {
    let (lo, hi) = SPEED_RANGE;
    if speed.is_finite() && (lo..=hi).contains(&speed) {
        Ok(())
    } else {
        Err(format!("--speed must be in [{lo}, {hi}], got {speed}"))
    }
}

/// Checks that the wall-clock period dt/speed of a realtime run can be held.
pub fn check_period(dt: f64, speed: f64) -> Result<(), String> {
    let period = dt / speed;
    if period >= MIN_PERIOD_S {
        Ok(())
    } else {
        Err(format!(
            "--speed {speed} makes the period dt/speed = {:.3} µs, below the {:.0} µs a \
             sleeping realtime loop can hold here; lower the speed (at most {:.0} for dt = {dt})",
            period * 1e6,
            MIN_PERIOD_S * 1e6,
            (dt / MIN_PERIOD_S).floor()
        ))
    }
}
