//! Clocks. Control logic never reads a clock itself: it is handed ticks (lock-step) or
//! the deadlines of a [`RealClock`] (realtime); only the process loops call these.

/// CLOCK_MONOTONIC in nanoseconds: the same clock in every process of the machine, so a
/// timestamp written by one process can be compared with another's.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_MONOTONIC always exists
    // on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    assert_eq!(rc, 0, "CLOCK_MONOTONIC is available");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The wall clock of a realtime run: virtual time t ↦ origin + t / speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealClock {
    /// Wall time of virtual time 0 (CLOCK_MONOTONIC, ns), agreed at the start barrier.
    pub origin_ns: u64,
    /// Virtual seconds per wall-clock second (`--speed`).
    pub speed: f64,
    /// How long before a deadline sleeping stops and spinning starts.
    pub spin_ns: u64,
}

/// The longest spin before a deadline.
pub const MAX_SPIN_NS: u64 = 100_000;

impl RealClock {
    /// A clock whose spin is at most an eighth of `period_ns`: three processes spinning
    /// on two cores would otherwise take each other's time (measured: at speed 4 with a
    /// fixed 150 µs spin the plant missed several percent of its deadlines).
    pub fn new(origin_ns: u64, speed: f64, period_ns: u64) -> Self {
        Self {
            origin_ns,
            speed,
            spin_ns: (period_ns / 8).min(MAX_SPIN_NS),
        }
    }

    /// A clock that always spins the longest, for rare deadlines that must be met closely
    /// (deliveries), where the spin's CPU time does not matter.
    pub fn punctual(origin_ns: u64, speed: f64) -> Self {
        Self {
            origin_ns,
            speed,
            spin_ns: MAX_SPIN_NS,
        }
    }

    /// Wall time (ns) of virtual time `t` seconds.
    pub fn deadline_ns(&self, t: f64) -> u64 {
        self.origin_ns + (t / self.speed * 1e9).round() as u64
    }

    /// Sleeps until `deadline_ns` (sleep, then a short spin) and returns the wake time.
    pub fn sleep_until(&self, deadline_ns: u64) -> u64 {
        loop {
            let now = monotonic_ns();
            if now >= deadline_ns {
                return now;
            }
            let left = deadline_ns - now;
            if left > self.spin_ns {
                std::thread::sleep(std::time::Duration::from_nanos(left - self.spin_ns));
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

/// What every realtime loop of the emulator asks for before its first deadline (and the
/// benches' bare periodic processes, the machine's floor, as they): the smallest timer
/// slack and a short scheduler slice ([`request_short_slice`], where the kernel has it).
pub fn tune_for_deadlines() {
    minimise_timer_slack();
    // On an older kernel the default slice stays (the request changes nothing else).
    let _ = request_short_slice(SHORT_SLICE_NS);
}

/// Asks the kernel for the smallest timer slack (1 ns) so that sleeps end on time.
fn minimise_timer_slack() {
    // SAFETY: prctl(PR_SET_TIMERSLACK) only changes this thread's timer slack.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
    }
}

/// The slice a periodic process asks the scheduler for ([`request_short_slice`]): three
/// times what a cycle runs (its work and the spin before the next deadline).
pub const SHORT_SLICE_NS: u64 = 300_000;

/// `struct sched_attr` of sched_setattr(2) (its first version, 56 bytes).
#[repr(C)]
#[derive(Debug, Default)]
struct SchedAttr {
    size: u32,
    sched_policy: u32,
    sched_flags: u64,
    sched_nice: i32,
    sched_priority: u32,
    sched_runtime: u64,
    sched_deadline: u64,
    sched_period: u64,
    sched_util_min: u32,
    sched_util_max: u32,
}

/// This thread's scheduling attributes (sched_getattr(2)).
fn sched_attr() -> Result<SchedAttr, String> {
    let mut attr = SchedAttr {
        size: std::mem::size_of::<SchedAttr>() as u32,
        ..SchedAttr::default()
    };
    // SAFETY: sched_getattr fills the struct we own, of the size we pass; pid 0 is this
    // thread.
    let rc = unsafe {
        libc::syscall(
            libc::SYS_sched_getattr,
            0,
            &mut attr as *mut SchedAttr,
            std::mem::size_of::<SchedAttr>() as u32,
            0,
        )
    };
    if rc != 0 {
        return Err(format!(
            "sched_getattr: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(attr)
}

/// Asks the (EEVDF, Linux ≥ 6.12) scheduler for a time slice of `slice_ns` instead of
/// its default of a few ms, keeping the policy and the nice value: a task with the shorter
/// slice has the earlier virtual deadline, so at its wake-up it preempts a task on a
/// default slice (another process, a kernel thread) instead of waiting for that slice to
/// end — which on a 2-core machine was a deadline missed. Unprivileged, unlike
/// SCHED_FIFO; an older kernel refuses the request (the error says why) and nothing
/// changes. Only SCHED_OTHER tasks take it (a SCHED_FIFO one keeps its priority).
pub fn request_short_slice(slice_ns: u64) -> Result<(), String> {
    let mut attr = sched_attr()?;
    if attr.sched_policy != libc::SCHED_OTHER as u32 {
        return Ok(());
    }
    attr.size = std::mem::size_of::<SchedAttr>() as u32;
    attr.sched_flags = 0;
    attr.sched_runtime = slice_ns;
    // SAFETY: sched_setattr reads the struct we own; pid 0 is this thread.
    let rc = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const SchedAttr, 0) };
    if rc != 0 {
        return Err(format!(
            "sched_setattr (a {slice_ns} ns slice; Linux ≥ 6.12): {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// Puts this process under SCHED_FIFO with `priority` (1–99) and locks its memory, so
/// that other work on the machine and page faults do not delay its deadlines. Needs root
/// or CAP_SYS_NICE; the error says so. Every wait of the emulator is bounded (spins last
/// at most a few hundred µs), so a FIFO process cannot starve the machine.
pub fn realtime_priority(priority: u8) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: sched_setscheduler on this process with a valid parameter struct.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(format!(
            "cannot run under SCHED_FIFO priority {priority}: {} (needs root or CAP_SYS_NICE)",
            std::io::Error::last_os_error()
        ));
    }
    // SAFETY: mlockall only changes how this process's pages are kept in memory.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(format!(
            "cannot lock memory: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Read back by sched_getattr: the slice asked for, or a reason where the kernel has
    /// no custom slices (before 6.12).
    #[test]
    fn a_short_slice_is_granted_as_asked_or_refused_with_a_reason() {
        std::thread::spawn(|| match request_short_slice(SHORT_SLICE_NS) {
            Ok(()) => {
                let attr = sched_attr().expect("read back");
                assert_eq!(attr.sched_runtime, SHORT_SLICE_NS);
            }
            Err(why) => assert!(why.contains("sched_"), "{why}"),
        })
        .join()
        .expect("the thread asked");
    }

    #[test]
    fn the_monotonic_clock_moves_forward() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(b >= a);
    }

    #[test]
    fn deadlines_scale_with_speed() {
        let c = RealClock::new(1_000, 2.0, 1_000_000);
        assert_eq!(c.deadline_ns(1.0), 1_000 + 500_000_000);
    }

    #[test]
    fn sleeping_until_a_deadline_never_wakes_early() {
        minimise_timer_slack();
        let c = RealClock::new(monotonic_ns(), 1.0, 1_000_000);
        let d = c.deadline_ns(0.002);
        assert!(c.sleep_until(d) >= d);
    }
}
