//! The network of a multi-loop scenario as one process: the core's
//! [`SharedNetworkRole`] serving every loop over one medium. Each loop is its own run of
//! three roles for its plant and controller (run id `<run>-<loop>`, the loop's view
//! scenario, services under `hamnet/<run>-<loop>/…`), so the plant and controller
//! processes are those of a single loop; this process joins every loop's session as its
//! network.
//!
//! Lock-step: per tick k the medium advances to just before T_k; the samples of tick k
//! are taken in loop order (a sample that comes in early waits for its tick, so the frames
//! enter the medium exactly as in the in-process run); the medium advances through T_k and
//! the due packets go to their controllers. Before it blocks for a sample, it promises
//! every controller the horizon k.
//!
//! Realtime: one clock for all loops — the network first gathers every loop's plant and
//! controller at their barriers, then announces the latest of their ready instants in
//! every loop's session, so every session agrees on the same origin. It then sleeps until
//! the next arrival or medium event (or a sample), and delivers each packet at its
//! arrival instant; the delivery error (actual − due) is in each loop's `network.json`.

use hamnet::link::{Fate, Packet};
use hamnet::roles::{
    EventRole, LoopEvent, LoopSample, NetEvent, Port, Sample, SharedNetworkRole, TickRole,
};
use hamnet::scenario::MultiScenario;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use transport::clock::{monotonic_ns, RealClock};
use transport::error::ipc;
use transport::payloads::{net_kind, NetMsg, SampleMsg, MAX_PORT};
use transport::session::{Publisher, Subscriber};
use transport::summary::{CsvWriter, NetworkFigures, ProcessSummary};
use transport::{Mode, ProcessArgs, Role, RunError, RunId, RunSpec, Session};

/// One loop's session and ports.
struct LoopPorts {
    name: String,
    session: Session,
    samples: Subscriber<SampleMsg>,
    net: Publisher<NetMsg>,
    csv: CsvWriter,
    /// Samples received before their tick.
    pending: VecDeque<Sample>,
    summary: ProcessSummary,
    out: PathBuf,
    steps_per_sample: u64,
    last_sample: u64,
    /// Realtime: actual − due delivery instants (ns) and the clock they are due on.
    delivery_error: transport::stats::Histogram,
    clock: Option<RealClock>,
    /// Realtime: when a sample of this loop last came in.
    heard: Instant,
    /// Lock-step: the last horizon sent to this loop's controller.
    promised: u64,
}

impl LoopPorts {
    fn in_loop(&self, e: RunError) -> RunError {
        RunError::InLoop {
            name: self.name.clone(),
            source: Box::new(e),
        }
    }

    fn publish(&self, msg: NetMsg) -> Result<(), RunError> {
        self.net
            .send_copy(NetMsg {
                sent_ns: transport::clock::monotonic_ns(),
                ..msg
            })
            .map(|_| ())
            .map_err(ipc("cannot publish to the controller"))
    }

    fn horizon(&self, tick: u64) -> Result<(), RunError> {
        self.publish(crate::horizon(tick))
    }

    fn log(&mut self, p: &Packet, fate: &str) -> Result<(), RunError> {
        crate::log_packet(&mut self.csv, p, fate, None)
    }

    fn deliver(&mut self, p: &Packet, fate: Fate) -> Result<(), RunError> {
        if fate == Fate::Applied {
            if let Some(c) = &self.clock {
                let e = monotonic_ns() as i64 - c.deadline_ns(p.t_arrival) as i64;
                self.delivery_error.record(e);
            }
            self.publish(crate::delivery(net_kind::DELIVERY, p, 0))?;
        }
        self.log(p, fate.name())
    }

    /// Takes every sample that came in; returns how many.
    fn receive(&mut self) -> Result<usize, RunError> {
        let mut n = 0;
        while let Some(msg) = self.samples.receive().map_err(ipc("samples"))? {
            n += 1;
            let m = (msg.m as usize).min(MAX_PORT);
            self.summary.ticks = msg.tick;
            self.pending.push_back(Sample {
                index: msg.sample_index,
                tick: msg.tick,
                t: msg.t,
                y: Port::from_slice(&msg.y1[..m]),
            });
        }
        Ok(n)
    }

    fn samples_at(&self, k: u64) -> bool {
        k % self.steps_per_sample == 0 && k / self.steps_per_sample <= self.last_sample
    }
}

/// Runs the shared network of `ms` to the end; writes each loop's `network.csv` and
/// `network.json` in `<out>/<loop>/`.
pub fn run_shared(args: &ProcessArgs, ms: &MultiScenario) -> Result<(), RunError> {
    args.stop_with_parent()?;
    let mut joined = Vec::with_capacity(ms.loops.len());
    let result = run_joined(args, ms, &mut joined);
    // Every loop's session is gone here: the runs this process was last in leave nothing.
    for run in &joined {
        transport::cleanup::leave_run(run);
    }
    result
}

/// [`run_shared`] with the run ids it joined recorded in `joined`.
fn run_joined(
    args: &ProcessArgs,
    ms: &MultiScenario,
    joined: &mut Vec<RunId>,
) -> Result<(), RunError> {
    let out = args.out_dir();
    let header: Vec<String> = hamnet_io::recording::NETWORK_CSV_COLUMNS
        .iter()
        .map(|c| c.to_string())
        .collect();
    let mut loops: Vec<LoopPorts> = Vec::with_capacity(ms.loops.len());
    for l in &ms.loops {
        let run_id = RunId::new(&format!("{}-{}", args.run, l.name)).map_err(|e| {
            RunError::BadInput(format!("loop {}: run id {e} (a shorter --run?)", l.name))
        })?;
        let h = l.scenario.trigger.h;
        let spec = RunSpec {
            run_id,
            mode: args.mode,
            speed: args.speed,
            scenario_hash: l.scenario.hash(),
            // As a single loop's network (transport's args.rs): per loop, with the speed.
            stall_timeout: Duration::from_secs_f64(match args.mode {
                Mode::Realtime => (3.0 * h / args.speed).max(0.5),
                Mode::Lockstep => (3.0 * h).max(2.0),
            }),
            barrier_timeout: Duration::from_secs_f64(args.barrier_timeout),
            trace_every: args.trace_every,
        };
        let dir = out.join(&l.name);
        let summary = ProcessSummary::new(Role::Network, &spec);
        joined.push(spec.run_id.clone());
        let session = Session::open(Role::Network, spec)?;
        let samples = session
            .pubsub::<SampleMsg>(&session.names.samples(), 64)?
            .subscriber_builder()
            .create()
            .map_err(ipc("sample subscriber"))?;
        let net = session
            .pubsub::<NetMsg>(&session.names.net(), 1024)?
            .publisher_builder()
            .create()
            .map_err(ipc("network publisher"))?;
        std::fs::create_dir_all(&dir)
            .map_err(|e| RunError::Io(format!("`{}`: {e}", dir.display())))?;
        let csv = CsvWriter::create(&dir.join("network.csv"), &header)?.for_mode(args.mode)?;
        loops.push(LoopPorts {
            name: l.name.clone(),
            session,
            samples,
            net,
            csv,
            pending: VecDeque::new(),
            summary,
            out: dir,
            steps_per_sample: l.scenario.steps_per_sample(),
            last_sample: l.scenario.last_sample(),
            delivery_error: Default::default(),
            clock: None,
            heard: Instant::now(),
            promised: 0,
        });
    }
    let started = Instant::now();
    let result = run_loops(ms, &mut loops);
    let wall = started.elapsed().as_secs_f64();
    let rss = transport::summary::peak_rss_kb();
    match result {
        Ok(role) => {
            for (i, l) in loops.iter_mut().enumerate() {
                let still: Vec<Packet> = role
                    .link(i)
                    .in_flight()
                    .chain(role.waiting_in_medium(i))
                    .cloned()
                    .collect();
                for p in &still {
                    l.log(p, hamnet::roles::IN_FLIGHT_AT_END)?;
                }
                l.csv.close()?;
                l.summary.network = Some(NetworkFigures {
                    link: role.link(i).stats(),
                    delivery_error: l.delivery_error.percentiles(),
                    due_before_reception: 0,
                    ipc_sample_latency: Default::default(),
                    actuation: None,
                });
                l.summary.completed = true;
                l.summary.wall_time_s = wall;
                l.summary.peak_rss_kb = rss;
                l.session.announce_done();
                l.summary.write(&l.out)?;
            }
            Ok(())
        }
        Err((at, e)) => {
            // Every loop's peers stop: the one where it happened gets the error itself,
            // the others hear which loop it was (an interrupt stays an interrupt).
            let named = loops.get(at).map_or(e.clone(), |l| l.in_loop(e.clone()));
            let kind = match e {
                RunError::Interrupted | RunError::PeerInterrupted { .. } => {
                    transport::payloads::control_kind::INTERRUPTED
                }
                _ => transport::payloads::control_kind::FAILED,
            };
            for (i, l) in loops.iter_mut().enumerate() {
                let e_here = if i == at {
                    l.session.fail(e.clone())
                } else {
                    let _ = l
                        .session
                        .broadcast_stop(kind, &format!("the shared network stopped: {named}"));
                    named.clone()
                };
                let _ = l.csv.close();
                l.summary.error = Some(e_here.to_string());
                l.summary.wall_time_s = wall;
                let _ = l.summary.write(&l.out);
            }
            Err(named)
        }
    }
}

/// The barriers and the lock-step loop; an error comes with the index of its loop.
fn run_loops(
    ms: &MultiScenario,
    loops: &mut [LoopPorts],
) -> Result<SharedNetworkRole, (usize, RunError)> {
    // Every loop's peers first, then one announcement everywhere: no loop waits at its
    // barrier while the network sits in another's (and realtime gets one clock origin).
    let mut latest = 0;
    for (i, l) in loops.iter_mut().enumerate() {
        latest = latest.max(l.session.gather().map_err(|e| (i, e))?);
    }
    let ready = latest.max(monotonic_ns());
    for (i, l) in loops.iter_mut().enumerate() {
        l.session
            .barrier_at(Default::default(), ready)
            .map_err(|e| (i, e))?;
    }
    if loops
        .first()
        .is_some_and(|l| l.session.spec.mode == Mode::Realtime)
    {
        return run_realtime(ms, loops);
    }
    let mut role = SharedNetworkRole::new(ms);
    let last = role.last_tick();
    let mut out: Vec<LoopEvent> = Vec::new();
    for k in 0..=last {
        role.begin(k, &mut out)
            .map_err(|e| (0, RunError::from_role(e, Role::Plant)))?;
        let mut promised = false;
        for i in 0..loops.len() {
            if !loops[i].samples_at(k) {
                continue;
            }
            let want = k / loops[i].steps_per_sample;
            let since = Instant::now();
            loop {
                loops[i].receive().map_err(|e| (i, e))?;
                if loops[i].pending.front().is_some_and(|s| s.index == want) {
                    break;
                }
                if let Some(s) = loops[i].pending.front() {
                    let what = format!("sample {} arrived, expected {want}", s.index);
                    return Err((
                        i,
                        RunError::Protocol {
                            peer: Role::Plant,
                            what,
                        },
                    ));
                }
                if !promised {
                    // The loop waited for may run up to tick k: its plant then samples. The
                    // others are told at most once per sampling period of theirs (enough to
                    // keep them going; more would only fill their controllers' buffers).
                    for (j, l) in loops.iter_mut().enumerate() {
                        if j == i || k >= l.promised + l.steps_per_sample {
                            l.horizon(k).map_err(|e| (j, e))?;
                            l.promised = k;
                            l.session.notify(Role::Controller).map_err(|e| (j, e))?;
                        }
                        l.csv.flush().map_err(|e| (j, e))?;
                    }
                    promised = true;
                }
                loops[i]
                    .session
                    .wait(Role::Plant, since)
                    .map_err(|e| (i, e))?;
            }
            let sample = loops[i].pending.pop_front().expect("checked above");
            role.accept(LoopSample {
                loop_index: i,
                sample,
            })
            .map_err(|e| (i, RunError::from_role(e, Role::Plant)))?;
        }
        role.apply(k, &mut out)
            .map_err(|e| (0, RunError::from_role(e, Role::Plant)))?;
        for e in out.drain(..) {
            if let NetEvent::Released(_, p, fate) = e.event {
                loops[e.loop_index]
                    .deliver(&p, fate)
                    .map_err(|err| (e.loop_index, err))?;
            }
        }
        if k < last {
            role.step(k)
                .map_err(|e| (0, RunError::from_role(e, Role::Plant)))?;
        }
    }
    for (j, l) in loops.iter_mut().enumerate() {
        l.horizon(last + 1).map_err(|e| (j, e))?;
        l.session.notify(Role::Controller).map_err(|e| (j, e))?;
        l.csv.flush().map_err(|e| (j, e))?;
    }
    Ok(role)
}

/// Within this much of a due instant the network stops polling and sleeps precisely.
const PRECISE_NS: u64 = 1_500_000;
/// How long after a sampling instant the network waits for every loop's sample of it
/// before it lets the ones that came in enter the medium without the others.
const GRACE_NS: u64 = 2_000_000;

/// The realtime shared network (see the module documentation).
fn run_realtime(
    ms: &MultiScenario,
    loops: &mut [LoopPorts],
) -> Result<SharedNetworkRole, (usize, RunError)> {
    // Every session agreed on the same origin at the barriers (`run_loops`).
    let origin = loops[0].session.origin_ns;
    let speed = loops[0].session.spec.speed;
    let clock = RealClock::punctual(origin, speed);
    for l in loops.iter_mut() {
        debug_assert_eq!(l.session.origin_ns, origin);
        l.clock = Some(RealClock::punctual(l.session.origin_ns, speed));
        l.heard = Instant::now();
    }
    transport::clock::tune_for_deadlines();
    let mut role = SharedNetworkRole::new(ms);
    let mut out: Vec<LoopEvent> = Vec::new();
    let mut last_check = Instant::now();
    let dt = ms.experiment.dt;
    // Samples taken so far, per loop.
    let mut taken: Vec<u64> = vec![0; loops.len()];
    loop {
        for (i, l) in loops.iter_mut().enumerate() {
            if l.receive().map_err(|e| (i, e))? > 0 {
                // A heartbeat for the controller, which otherwise hears from the network
                // only when a packet is delivered: a hung network is noticed by it.
                l.horizon(0).map_err(|e| (i, e))?;
                l.heard = Instant::now();
            }
        }
        // The next sampling instant (grid tick) some loop has not been taken at. Its
        // samples enter the medium together, in loop order — as on the grid, whatever
        // order they came in — once all are in or GRACE after the instant.
        let next_tick = (0..loops.len())
            .filter(|&i| taken[i] <= loops[i].last_sample)
            .map(|i| taken[i] * loops[i].steps_per_sample)
            .min();
        if let Some(kn) = next_tick {
            let at_kn: Vec<usize> = (0..loops.len())
                .filter(|&i| {
                    taken[i] <= loops[i].last_sample && taken[i] * loops[i].steps_per_sample == kn
                })
                .collect();
            let all_in = at_kn
                .iter()
                .all(|&i| loops[i].pending.front().is_some_and(|s| s.tick == kn));
            let late = monotonic_ns() > clock.deadline_ns(kn as f64 * dt) + GRACE_NS;
            if all_in || late {
                let mut any = false;
                for &i in &at_kn {
                    if loops[i].pending.front().is_some_and(|s| s.tick == kn) {
                        let sample = loops[i].pending.pop_front().expect("checked");
                        taken[i] += 1;
                        any = true;
                        role.accept(LoopSample {
                            loop_index: i,
                            sample,
                        })
                        .map_err(|e| (i, RunError::from_role(e, Role::Plant)))?;
                    } else if let Some(s) = loops[i].pending.front() {
                        let what = format!("sample {} arrived, expected {}", s.index, taken[i]);
                        return Err((
                            i,
                            RunError::Protocol {
                                peer: Role::Plant,
                                what,
                            },
                        ));
                    }
                }
                if any {
                    continue;
                }
            }
        }
        // Deliveries due before the next instant still to be taken go out on time; later
        // ones wait until its samples are in the medium, but never past the grace (a late
        // sample then enters the medium late, and the others do not wait for it).
        let horizon_t = next_tick
            .filter(|k| monotonic_ns() <= clock.deadline_ns(*k as f64 * dt) + GRACE_NS)
            .map_or(f64::INFINITY, |k| k as f64 * dt);
        while let Some(t) = role.next_due().filter(|t| *t < horizon_t) {
            let due = clock.deadline_ns(t);
            if monotonic_ns() + PRECISE_NS < due {
                break;
            }
            clock.sleep_until(due);
            role.release_due(t, &mut out)
                .map_err(|e| (0, RunError::from_role(e, Role::Plant)))?;
            for e in out.drain(..) {
                if let NetEvent::Released(_, p, fate) = e.event {
                    let l = &mut loops[e.loop_index];
                    l.deliver(&p, fate).map_err(|err| (e.loop_index, err))?;
                    if fate == Fate::Applied {
                        l.session
                            .notify(Role::Controller)
                            .map_err(|err| (e.loop_index, err))?;
                    }
                }
            }
        }
        if role.finished() {
            break;
        }
        if last_check.elapsed() >= Duration::from_millis(20) {
            last_check = Instant::now();
            for (i, l) in loops.iter_mut().enumerate() {
                l.session.check().map_err(|e| (i, e))?;
                l.csv.flush().map_err(|e| (i, e))?;
                if taken[i] <= l.last_sample && l.heard.elapsed() > l.session.spec.stall_timeout {
                    let waited_s = l.heard.elapsed().as_secs_f64();
                    return Err((
                        i,
                        RunError::PeerHung {
                            role: Role::Plant,
                            waited_s,
                        },
                    ));
                }
            }
        }
        // Poll at a fine grain (samples come every h of some loop), never past a due
        // instant's precise window.
        let now = monotonic_ns();
        let wait = role
            .next_due()
            .filter(|t| *t < horizon_t)
            .map_or(200_000, |t| {
                clock
                    .deadline_ns(t)
                    .saturating_sub(now + PRECISE_NS)
                    .min(200_000)
            });
        std::thread::sleep(Duration::from_nanos(wait.max(20_000)));
    }
    for (j, l) in loops.iter_mut().enumerate() {
        l.csv.flush().map_err(|e| (j, e))?;
    }
    Ok(role)
}
