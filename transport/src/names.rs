//! Service names under a per-run prefix (`hamnet/<run-id>/…`) and the iceoryx2 config of a
//! run (its own file prefix, so one run's shared memory can be found and cleaned).

use crate::role::Role;
use crate::run_id::RunId;
use iceoryx2::prelude::*;

/// The file prefix of a run's iceoryx2 resources (in /dev/shm and in the run's iceoryx2
/// root): `hamnet_<run>.` for a run id of up to [`READABLE_RUN_ID`] characters,
/// `hamnet_.<10 hex digits of a hash of the run id>.` for a longer one. Why the hash:
/// iceoryx2 names each event socket `<root>/<prefix><listener id>.event`, the listener id
/// has 29 to 39 digits (a u128 with a per-process counter in its top bits), the prefix is
/// in the root's name too, and a socket path has at most 107 characters; a 40-character
/// run id would make it 153. Either form ends in '.', which a run id cannot contain, and
/// the hashed form has a '.' where a readable one has a run id character: no run's
/// prefix is the start of another's (with '_', run `a`'s prefix would match every file
/// of run `a_b`). (Not iceoryx2's default `iox2_`: the five characters count twice in
/// every socket path.)
pub fn file_prefix(run: &RunId) -> String {
    let id = run.as_str();
    if id.len() <= READABLE_RUN_ID {
        format!("hamnet_{id}.")
    } else {
        // FNV-1a: stable across builds and machines (the prefix must be the same in every
        // process of the run); 40 bits make two live runs' prefixes equal with a chance
        // of ~1e-12.
        let hash = id.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        format!("hamnet_.{:010x}.", hash >> 24)
    }
}

/// The longest run id that appears as itself in the run's file prefix (the launcher's
/// own ids, `r<pid>-<6 digits>`, have up to 15 characters).
pub const READABLE_RUN_ID: usize = 17;

/// The longest event socket path a run can have — `/dev/shm/`, the root's name, '/', the
/// prefix, a 39-digit listener id, `.event` — and the limit of a socket address.
pub const LONGEST_SOCKET_PATH: usize = 9 + (25 + 1) + 1 + 25 + 39 + 6;
const SOCKET_PATH_LIMIT: usize = 107;
const _: () = assert!(LONGEST_SOCKET_PATH <= SOCKET_PATH_LIMIT);

/// The directory of a run's iceoryx2 static files (service and node descriptions) and
/// event sockets: `/dev/shm/<run prefix>d/`. Why not iceoryx2's default `/tmp/iceoryx2`:
/// iceoryx2 fsyncs every static file it writes, and /tmp is usually a disk; a process's
/// start-up made ~28 fsyncs there, and a 0.2 s lock-step launch took 0.130 s at best
/// (median 0.191 s) against 0.071 s (0.088 s) with the root on tmpfs, where fsync costs
/// nothing. The files are not worth keeping across a reboot (they describe live
/// processes). It starts with the run's file prefix, so the run's cleanup finds it with
/// its files; its name is short because every socket path contains it.
pub fn run_root(run: &RunId) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("/dev/shm/{}d", file_prefix(run)))
}

/// The iceoryx2 configuration of a run: its own file prefix and root directory.
pub fn run_config(run: &RunId) -> Config {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(file_prefix(run).as_bytes()).expect("a validated run id makes a file name");
    let root = format!("{}/", run_root(run).display());
    config.global.set_root_path(
        &Path::new(root.as_bytes()).expect("a validated run id makes a path under /dev/shm"),
    );
    // A run's resources live under its own prefix and root, and a session cleans the dead
    // nodes of its run itself, once, when it opens and when it leaves
    // (`cleanup::clean_stale_resources`). iceoryx2's own sweeps would repeat that on
    // every node creation, every service opened and every node dropped — reading and
    // parsing every node's files each time: two thirds of a process's start-up
    // instructions (measured, callgrind), for nothing found.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    config
}

/// Names of the services of a run.
#[derive(Debug, Clone)]
pub struct Names {
    run_id: RunId,
}

impl Names {
    /// The service names of `run`.
    pub fn new(run: &RunId) -> Self {
        Self {
            run_id: run.clone(),
        }
    }
    fn name(&self, leaf: &str) -> String {
        format!("hamnet/{}/{leaf}", self.run_id)
    }
    /// Start-barrier announcements, every role to all ([`crate::payloads::Hello`]).
    pub fn hello(&self) -> String {
        self.name("hello")
    }
    /// Stop and done messages, every role to all ([`crate::payloads::Control`]).
    pub fn control(&self) -> String {
        self.name("control")
    }
    /// plant → network: y1 sampled every h ([`crate::payloads::SampleMsg`]).
    pub fn samples(&self) -> String {
        self.name("samples")
    }
    /// network → controller (sensor deliveries) and → plant (actuation deliveries, with
    /// networked actuation), and horizons for both ([`crate::payloads::NetMsg`]).
    pub fn net(&self) -> String {
        self.name("net")
    }
    /// controller → plant (and → network, with networked actuation): batches of y2 and
    /// H2 ([`crate::payloads::OutputBatch`]).
    pub fn outputs(&self) -> String {
        self.name("outputs")
    }
    /// The wake-up event `role` listens on; peers notify it when they have sent it data.
    pub fn wake(&self, role: Role) -> String {
        self.name(&format!("wake/{}", role.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn services_live_under_the_run_prefix() {
        let r1 = RunId::new("r1").unwrap();
        let n = Names::new(&r1);
        assert_eq!(n.samples(), "hamnet/r1/samples");
        assert_eq!(n.wake(Role::Plant), "hamnet/r1/wake/plant");
        assert!(run_config(&r1)
            .global
            .prefix
            .as_str()
            .starts_with("hamnet_r1."));
    }

    #[test]
    fn a_runs_iceoryx2_root_is_in_dev_shm_under_the_runs_prefix() {
        let r1 = RunId::new("r1").unwrap();
        let root = run_root(&r1);
        assert!(root.starts_with("/dev/shm"));
        let name = root.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(&file_prefix(&r1)), "{name}");
        let config = run_config(&r1);
        assert_eq!(
            String::from_utf8_lossy(config.global.root_path().as_bytes()),
            format!("{}/", root.display())
        );
    }

    #[test]
    fn the_longest_event_socket_path_of_any_run_id_fits_in_a_unix_socket_address() {
        for id in [
            "r12345-123456",
            "abcdefghijkl",
            "abcdefghijklm",
            &"y".repeat(40),
        ] {
            let run = RunId::new(id).unwrap();
            // The longest listener id: a u128 with the per-process counter at u32::MAX.
            let listener = ((u128::from(u32::MAX) << 96) | u128::from(u64::MAX)).to_string();
            assert_eq!(listener.len(), 39);
            let socket = format!(
                "{}/{}{listener}.event",
                run_root(&run).display(),
                file_prefix(&run)
            );
            assert!(
                socket.len() <= LONGEST_SOCKET_PATH,
                "{socket} has {} characters",
                socket.len()
            );
        }
    }

    #[test]
    fn a_long_run_ids_prefix_is_a_hash_that_differs_from_its_neighbours() {
        let long = |s: &str| file_prefix(&RunId::new(s).unwrap());
        let a = long("a-long-run-id-of-the-tests-1");
        assert!(a.starts_with("hamnet_.") && a.ends_with('.'), "{a}");
        assert_eq!(a, long("a-long-run-id-of-the-tests-1"));
        assert_ne!(a, long("a-long-run-id-of-the-tests-2"));
        assert_eq!(a.len(), long("b".repeat(40).as_str()).len());
    }

    #[test]
    fn no_runs_file_prefix_is_the_start_of_anothers() {
        let ids = [
            "a",
            "a_b",
            "a-b",
            "ab",
            "a_",
            "a-run-id-too-long-to-read",
            "a-run-id-too-long-to-read2",
        ];
        for x in ids {
            for y in ids.iter().filter(|y| **y != x) {
                let (px, py) = (
                    file_prefix(&RunId::new(x).unwrap()),
                    file_prefix(&RunId::new(y).unwrap()),
                );
                assert!(!py.starts_with(&px), "{py} starts with {px}");
            }
        }
    }
}
