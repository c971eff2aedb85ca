//! A PM QoS request for the CPUs' wake-up latency, held for the length of a run.
//!
//! Why: a CPU with nothing to run enters an idle state, and leaving it costs a wake-up
//! latency; on a KVM guest (cpuidle driver `haltpoll`) a halted vCPU needs the host to
//! run it again. With the request, idle CPUs poll instead. Measured on this project's
//! 2-core VM (`cargo bench -p hamnet-cli --bench launch_bench`): lock-step launches ~10 %
//! faster (medians), slightly shorter IPC tails, deadline misses unchanged within the spread.
//! Writing a bound to `/dev/cpu_dma_latency` and keeping the file open is the kernel's
//! interface for this (cyclictest does the same); the request ends when the file is
//! closed, also when the process is killed, so nothing is left behind. Polling costs
//! power, not run time: it only runs when nothing else wants the CPU. It needs write
//! access to the device (root, by default).

use std::fs::File;
use std::io::Write;

/// The kernel's PM QoS device for the CPU wake-up latency.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// What became of the request; recorded in each process's summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CpuLatencyState {
    /// The bound is in force for the run.
    Held,
    /// The user allowed deep idle states (`--allow-cpu-idle`).
    Declined,
    /// The device could not be opened or written (no permission, no device).
    Unavailable,
}

/// An open PM QoS request; dropping it ends the request.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _device: Option<File>,
    /// Whether the request is in force (recorded in the summary).
    pub state: CpuLatencyState,
    /// Why the request is not held, when it is not.
    pub reason: Option<String>,
}

impl CpuLatencyRequest {
    /// Asks that no CPU take longer than `max_us` µs to wake up (0: idle CPUs poll).
    /// Never fails: a refused request is reported in `state` and `reason`, and the run
    /// goes on with slower wake-ups.
    pub fn hold(max_us: i32) -> Self {
        Self::hold_at(std::path::Path::new(DEVICE), max_us)
    }

    /// A request that is not made (`--allow-cpu-idle`).
    pub fn declined() -> Self {
        Self {
            _device: None,
            state: CpuLatencyState::Declined,
            reason: None,
        }
    }

    fn hold_at(device: &std::path::Path, max_us: i32) -> Self {
        let opened = std::fs::OpenOptions::new().write(true).open(device);
        // The device takes the bound as a binary 32-bit integer in host byte order.
        let written = opened.and_then(|mut f| f.write_all(&max_us.to_ne_bytes()).map(|_| f));
        match written {
            Ok(f) => Self {
                _device: Some(f),
                state: CpuLatencyState::Held,
                reason: None,
            },
            Err(e) => Self {
                _device: None,
                state: CpuLatencyState::Unavailable,
                reason: Some(format!("{}: {e}", device.display())),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_device_is_reported_not_fatal() {
        let r = CpuLatencyRequest::hold_at(std::path::Path::new("/nonexistent/qos"), 0);
        assert_eq!(r.state, CpuLatencyState::Unavailable);
        assert!(r.reason.unwrap().contains("/nonexistent/qos"));
    }

    #[test]
    fn the_bound_is_written_as_a_native_32_bit_integer() {
        let dir = std::env::temp_dir().join(format!("hamnet-qos-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("device");
        std::fs::write(&path, b"").unwrap();
        let r = CpuLatencyRequest::hold_at(&path, 7);
        assert_eq!(r.state, CpuLatencyState::Held);
        drop(r);
        assert_eq!(std::fs::read(&path).unwrap(), 7i32.to_ne_bytes());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_declined_request_holds_nothing() {
        let r = CpuLatencyRequest::declined();
        assert_eq!(r.state, CpuLatencyState::Declined);
        assert!(r._device.is_none());
    }
}
