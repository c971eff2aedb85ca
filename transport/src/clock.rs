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

/// Asks the kernel for the smallest timer slack (1 ns) so that sleeps end on time.
pub fn minimise_timer_slack() {
    // SAFETY: prctl(PR_SET_TIMERSLACK) only changes this thread's timer slack.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
    }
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
