//! Starting and supervising the three processes (tokio process supervision): if one
//! exits early or abnormally the others are stopped and the failure is named; Ctrl-C is
//! forwarded; a run that overruns its time budget is killed.

use crate::CliError;
use std::path::PathBuf;
use std::process::Stdio;
use std::time::Duration;
use tokio::process::{Child, Command};
use transport::{Mode, Role};

/// What to start and how: the command line the three processes share and the
/// supervisor's time budget.
pub struct Plan {
    /// Directory of the plant, network and controller binaries.
    pub bin_dir: PathBuf,
    /// The scenario file the processes load (the run directory's scenario.toml).
    pub scenario_file: PathBuf,
    /// The run id passed to every process (`--run`).
    pub run_id: transport::RunId,
    /// Lock-step or realtime.
    pub mode: Mode,
    /// Realtime speed factor: simulated seconds per wall second.
    pub speed: f64,
    /// The run directory, where the processes write their traces, logs and summaries.
    pub dir: PathBuf,
    /// Realtime: SCHED_FIFO priority (1–99) of the processes.
    pub rt_priority: Option<u8>,
    /// Let idle CPUs enter deep idle states instead of requesting a 0 µs CPU wake-up
    /// latency.
    pub allow_cpu_idle: bool,
    /// Record every N-th tick.
    pub trace_every: u64,
    /// Wall-clock budget of the run; processes still running after it are stopped.
    pub timeout: Duration,
    /// Show a live status line (realtime, on a terminal).
    pub status_line: bool,
    /// The processes to start; `None`: plant, network and controller of one loop, from
    /// the fields above. A multi-loop run lists its 2N + 1 processes here.
    pub processes: Option<Vec<Proc>>,
}

/// One process of a run.
#[derive(Debug, Clone)]
pub struct Proc {
    /// Which binary.
    pub role: Role,
    /// How failures name it ("plant", "plant of loop a").
    pub name: String,
    /// Its `--scenario`.
    pub scenario_file: PathBuf,
    /// Its `--set` overrides.
    pub set: Vec<String>,
    /// Its `--run`.
    pub run_id: transport::RunId,
    /// Its `--out` (where its log goes too).
    pub dir: PathBuf,
}

impl Plan {
    fn procs(&self) -> Vec<Proc> {
        if let Some(p) = &self.processes {
            return p.clone();
        }
        Role::ALL
            .iter()
            .map(|r| Proc {
                role: *r,
                name: r.name().to_string(),
                scenario_file: self.scenario_file.clone(),
                set: Vec::new(),
                run_id: self.run_id.clone(),
                dir: self.dir.clone(),
            })
            .collect()
    }
}

/// The last complete line of a growing text file.
fn last_line_of(path: &std::path::Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(512))).ok()?;
    let mut s = String::new();
    f.read_to_string(&mut s).ok()?;
    let body = s.strip_suffix('\n')?;
    body.rsplit('\n').next().map(str::to_string)
}

/// "t = 12.4 s | N = 31 | last τ = 42.0 ms | misses 3" from the run directory.
fn status(dir: &std::path::Path) -> String {
    let plant = std::fs::read_to_string(dir.join("plant.status")).unwrap_or_default();
    let mut it = plant.split_whitespace();
    let t = it.next().unwrap_or("0");
    let misses = it.next().unwrap_or("0");
    let net = last_line_of(&dir.join("network.csv")).unwrap_or_default();
    let f: Vec<&str> = net.split(',').collect();
    let (n, tau) = match (
        f.first().and_then(|s| s.parse::<u64>().ok()),
        f.get(3).and_then(|s| s.parse::<f64>().ok()),
    ) {
        (Some(seq), Some(d)) => ((seq + 1).to_string(), format!("{:.1} ms", d * 1e3)),
        _ => ("0".into(), "-".into()),
    };
    format!("t = {t} s | transmissions {n} | last τ = {tau} | deadline misses {misses}")
}

fn describe(role: &str, status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("the {role} exited with status {c}"),
        (None, Some(sig)) => {
            let name = match sig {
                libc::SIGKILL => " (SIGKILL)",
                libc::SIGTERM => " (SIGTERM)",
                libc::SIGINT => " (SIGINT)",
                libc::SIGSEGV => " (SIGSEGV)",
                libc::SIGABRT => " (SIGABRT)",
                _ => "",
            };
            format!("the {role} was killed by signal {sig}{name}")
        }
        _ => format!("the {role} ended abnormally"),
    }
}

fn last_line(path: &std::path::Path) -> String {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| {
            s.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_default()
}

/// When a process died without a word in its log: whether the run directory's file system
/// is full (then nothing could be written, the reason included).
fn full_disk(dir: &std::path::Path) -> Option<String> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs writes into the struct we own; the path is NUL-terminated.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(path.as_ptr(), &mut st) } != 0 {
        return None;
    }
    let free = st.f_bavail as u64 * st.f_frsize as u64;
    (free < 64 * 1024).then(|| {
        format!(
            "no space left on device: the file system of `{}` has {free} bytes free, so the process could not even write its log",
            dir.display()
        )
    })
}

fn spawn(plan: &Plan, p: &Proc) -> Result<Child, CliError> {
    let name = &p.name;
    let log = std::fs::File::create(p.dir.join(format!("{}.log", p.role.name())))
        .map_err(|e| CliError::Failed(format!("cannot create the {name} log: {e}")))?;
    let log2 = log
        .try_clone()
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let mut cmd = Command::new(plan.bin_dir.join(p.role.name()));
    if let Some(p) = plan.rt_priority {
        cmd.args(["--rt-priority", &p.to_string()]);
    }
    if plan.allow_cpu_idle {
        cmd.arg("--allow-cpu-idle");
    }
    for o in &p.set {
        cmd.arg("--set").arg(o);
    }
    cmd.arg("--scenario")
        .arg(&p.scenario_file)
        .args(["--run", p.run_id.as_str(), "--mode", plan.mode.name()])
        .args(["--speed", &plan.speed.to_string()])
        .arg("--out")
        .arg(&p.dir)
        .args(["--barrier-timeout", "30"])
        .args(["--trace-every", &plan.trace_every.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::from(log))
        .stderr(Stdio::from(log2))
        .kill_on_drop(true);
    // If the launcher itself is killed (SIGKILL: no chance to stop the run), each process
    // gets SIGTERM from the kernel and stops as on Ctrl-C, with its traces: it asks for
    // that itself (`--stop-with`, PR_SET_PDEATHSIG). Why not a `pre_exec` hook here: a
    // hook makes the standard library fork the launcher (copying its page tables, ~4 ms
    // per process here, with the merge's threads running) where it can otherwise use
    // posix_spawn.
    cmd.args(["--stop-with", &std::process::id().to_string()]);
    cmd.spawn()
        .map_err(|e| CliError::Failed(format!("cannot start the {name}: {e}")))
}

fn signal(pid: Option<u32>, sig: libc::c_int) {
    if let Some(pid) = pid {
        // SAFETY: sending a signal to our own child process.
        unsafe {
            libc::kill(pid as libc::pid_t, sig);
        }
    }
}

/// Runs the plan to completion; Ok only when all three processes exited with status 0.
pub fn run(plan: &Plan) -> Result<(), CliError> {
    run_then(plan, || {})
}

/// [`run`], calling `spawned` once every process has been started (not when starting one
/// failed).
fn run_then(plan: &Plan, spawned: impl FnOnce()) -> Result<(), CliError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failed(format!("tokio runtime: {e}")))?;
    rt.block_on(supervise(plan, spawned))
}

async fn supervise(plan: &Plan, spawned: impl FnOnce()) -> Result<(), CliError> {
    let procs = plan.procs();
    // Processes are told apart by their index in `procs` (a multi-loop run has many
    // plants).
    let mut children: Vec<(usize, Child)> = Vec::new();
    for (i, p) in procs.iter().enumerate() {
        match spawn(plan, p) {
            Ok(c) => children.push((i, c)),
            Err(e) => {
                for (_, c) in &mut children {
                    let _ = c.start_kill();
                    let _ = c.wait().await;
                }
                return Err(e);
            }
        }
    }
    let pids: serde_json::Value = children
        .iter()
        .map(|(i, c)| (procs[*i].name.clone(), serde_json::json!(c.id())))
        .collect::<serde_json::Map<_, _>>()
        .into();
    let _ = std::fs::write(plan.dir.join("pids.json"), pids.to_string());
    tracing::info!(run = %plan.run_id, %pids, "started plant, network and controller");
    spawned();

    let pid_of: Vec<(usize, Option<u32>)> = children.iter().map(|(i, c)| (*i, c.id())).collect();
    let deadline = tokio::time::Instant::now() + plan.timeout;
    let bar = if plan.status_line {
        indicatif::ProgressBar::new_spinner()
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut ticker = tokio::time::interval(Duration::from_millis(250));
    let mut done: Vec<usize> = Vec::new();
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    use tokio::signal::unix::{signal as unix_signal, SignalKind};
    let mut sigterm = unix_signal(SignalKind::terminate())
        .map_err(|e| CliError::Failed(format!("cannot watch SIGTERM: {e}")))?;
    let mut sighup = unix_signal(SignalKind::hangup())
        .map_err(|e| CliError::Failed(format!("cannot watch SIGHUP: {e}")))?;
    let mut stopped_by: Option<i32> = None;
    while done.len() < children.len() && failure.is_none() {
        let waits = children
            .iter_mut()
            .filter(|(r, _)| !done.contains(r))
            .map(|(r, c)| {
                let r = *r;
                Box::pin(async move { (r, c.wait().await) })
            });
        tokio::select! {
            (role, status) = first_of(waits.collect()) => {
                match status {
                    Ok(st) if st.success() => done.push(role),
                    Ok(st) => {
                        let p = &procs[role];
                        let mut why = last_line(&p.dir.join(format!("{}.log", p.role.name())));
                        if why.is_empty() {
                            why = full_disk(&p.dir).unwrap_or_default();
                        }
                        let what = if why.is_empty() { describe(&p.name, st) } else { format!("{}: {why}", describe(&p.name, st)) };
                        failure = Some(match stopped_process(&pid_of, role) {
                            // A process that waited in vain names the peer it waited for,
                            // which may itself be waiting: blame the one that is stopped.
                            Some((stopped, pid)) => format!("the {} (pid {pid}) is stopped (SIGSTOP?) and made no progress; {what}", procs[stopped].name),
                            None => what,
                        });
                        done.push(role);
                    }
                    Err(e) => {
                        failure = Some(format!("cannot wait for the {}: {e}", procs[role].name));
                        done.push(role);
                    }
                }
            }
            _ = ticker.tick(), if plan.status_line => {
                bar.set_message(status(&plan.dir));
                bar.tick();
            }
            _ = tokio::time::sleep_until(deadline) => {
                failure = Some(format!("the run did not finish within {:.0} s; stopped", plan.timeout.as_secs_f64()));
            }
            _ = tokio::signal::ctrl_c() => stopped_by = Some(libc::SIGINT),
            _ = sigterm.recv() => stopped_by = Some(libc::SIGTERM),
            _ = sighup.recv() => stopped_by = Some(libc::SIGHUP),
        }
        if let (Some(sig), false) = (stopped_by, interrupted) {
            // A signal to the launcher stops the run as Ctrl-C does: every process is
            // interrupted (SIGINT), flushes its traces and exits 130.
            interrupted = true;
            failure = Some(match sig {
                libc::SIGINT => "interrupted (Ctrl-C): all processes stopped".to_string(),
                libc::SIGTERM => "stopped by SIGTERM: all processes stopped".to_string(),
                _ => "stopped by SIGHUP: all processes stopped".to_string(),
            });
            for (r, pid) in &pid_of {
                if !done.contains(r) {
                    signal(*pid, libc::SIGINT);
                }
            }
        }
    }
    bar.finish_and_clear();
    if failure.is_none() {
        return Ok(());
    }
    // Stop the others: ask first (they flush their traces), then insist.
    for (r, pid) in &pid_of {
        if !done.contains(r) && !interrupted {
            signal(*pid, libc::SIGTERM);
        }
    }
    let grace = tokio::time::Instant::now() + Duration::from_millis(1000);
    for (r, c) in &mut children {
        if done.contains(r) {
            continue;
        }
        if tokio::time::timeout_at(grace, c.wait()).await.is_err() {
            let _ = c.start_kill();
            let _ = c.wait().await;
        }
    }
    let why = failure.expect("set above");
    Err(match stopped_by {
        Some(sig) => CliError::Signalled { signal: sig, why },
        None => CliError::Failed(why),
    })
}

/// Runs the plan's processes and their reference: in lock-step at the same time, on the
/// other core, with `cancel` called when the processes fail (the reference then stops);
/// in realtime afterwards, and only after a run that completed, so that it takes no CPU
/// time from the processes' deadlines. Returns the outcome, the processes' wall time
/// (from `started`) and the reference's result (`None`: not run).
pub fn run_with_reference<R: Send>(
    plan: &Plan,
    started: std::time::Instant,
    reference: impl FnOnce() -> R + Send,
    cancel: &(dyn Fn() + Sync),
) -> (Result<(), CliError>, f64, Option<std::thread::Result<R>>) {
    match plan.mode {
        Mode::Lockstep => std::thread::scope(|scope| {
            // Started once the processes are: they start sooner when the reference is
            // not yet competing for the two cores.
            let mut handle = None;
            let mut reference = Some(reference);
            // Also when supervision panics: the scope joins the reference before the panic
            // goes on, and a reference waiting for the merge (which waits for the end of
            // the run) would otherwise wait for ever.
            let _cancel_on_unwind = CancelOnUnwind(cancel);
            let outcome = run_then(plan, || {
                handle = reference.take().map(|r| scope.spawn(r));
            });
            let wall = started.elapsed().as_secs_f64();
            if outcome.is_err() {
                cancel();
            }
            (outcome, wall, handle.map(|h| h.join()))
        }),
        Mode::Realtime => {
            let outcome = run(plan);
            let wall = started.elapsed().as_secs_f64();
            let reference = outcome.is_ok().then(|| Ok(reference()));
            (outcome, wall, reference)
        }
    }
}

/// Calls its function when dropped while the thread panics.
struct CancelOnUnwind<'a>(&'a (dyn Fn() + Sync));

impl Drop for CancelOnUnwind<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            (self.0)();
        }
    }
}

/// A process of the run (other than `except`) that is stopped (state T in /proc).
fn stopped_process(pids: &[(usize, Option<u32>)], except: usize) -> Option<(usize, u32)> {
    pids.iter().find_map(|(r, pid)| {
        let pid = (*r != except).then_some((*pid)?)?;
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // The state follows the parenthesised command name.
        let state = stat.rsplit_once(')')?.1.split_whitespace().next()?;
        matches!(state, "T" | "t").then_some((*r, pid))
    })
}

/// The output of whichever of several futures finishes first (a small `select_all`,
/// to avoid a dependency).
async fn first_of<F, T>(mut futs: Vec<std::pin::Pin<Box<F>>>) -> T
where
    F: std::future::Future<Output = T>,
{
    std::future::poll_fn(move |cx| {
        for f in futs.iter_mut() {
            if let std::task::Poll::Ready(v) = f.as_mut().poll(cx) {
                return std::task::Poll::Ready(v);
            }
        }
        std::task::Poll::Pending
    })
    .await
}
