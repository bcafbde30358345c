//! The transport between neighbouring robots: iceoryx2 shared-memory IPC.
//!
//! The interface is deliberately narrow (no iceoryx2 type escapes this module) so that a
//! second transport (zenoh) can be added behind the same shape:
//!
//! * [`Domain`]: one isolated iceoryx2 instance per run (its own file-name prefix).
//! * [`ChainServices`]: created by the orchestrator *before* any robot process is spawned;
//!   owns every service of the run, receives the robots' readiness reports
//!   ([`ChainServices::wait_ready`]) and wakes robots ([`ChainServices::notify`]).
//! * [`Port`]: one robot's ports: the writer of its state, readers of both neighbours'
//!   states, and its end of the wake events (its own word and its neighbours' in the run's
//!   futex segment; with an iceoryx2 flavour, a listener on its own wake event and
//!   notifiers to its neighbours').
//! * [`cleanup_dead_nodes`] / [`cleanup_stale_domains`] / [`remove_domain_if_last`]:
//!   removal of what dead processes left, through iceoryx2's own dead-node cleanup (never
//!   by deleting files by hand); the last one for the last robot out of an orphaned run.
//!
//! # Services of a run with `n` robots
//!
//! | service name         | pattern | used by                                                    |
//! |----------------------|---------|------------------------------------------------------------|
//! | `wc/state/<j>`       | blackboard | robot j writes, j-1 and j+1 read                        |
//! | `wc/wake[-sem]/<j>`  | event   | iceoryx2 flavours only: robot j listens; j-1, j+1 and the orchestrator notify |
//! | `wc/ready[-sem]`     | event   | iceoryx2 flavours only: orchestrator listens; robot j notifies once, event id = j |
//!
//! With the default [`EventMechanism::Futex`] the two event services are replaced by one
//! shared segment of the run, `/dev/shm/<prefix>wakes` (a wake word per robot and the
//! readiness reports, see `futex`), so a robot opens three services, not seven.
//! All are created by [`ChainServices::create`] (or [`ChainServices::create_with`], which
//! reports each robot's as it goes); `-sem` marks the semaphore flavour (see
//! [`EventMechanism`]), so that processes disagreeing about it fail with `DoesNotExist`
//! (and a futex robot in a domain of another flavour finds no wake segment).
//!
//! # Why the states are blackboards, not publish-subscribe
//!
//! A state service is an iceoryx2 blackboard with two entries, one per step parity
//! (`iox::STATE_KEYS`): the writer copies its state into the entry of its step's parity,
//! a reader copies it out (iceoryx2's lock-free single-writer cell, a seqlock-style read).
//! With publish-subscribe every step cost a sample loan (an allocation), the
//! subscribers' connection checks on every `receive` (also an empty one), chunk
//! reclamation and per-connection queues, all in cold caches after a context switch:
//! most of a robot's user-space time per step (`docs/performance.md`). Two
//! entries suffice because lockstep keeps a robot at most one step ahead of each
//! neighbour: it overwrites the entry of step k (with k+2) only after it had the
//! neighbours' step k+1, which they published after reading its step k. [`Port::receive`]
//! still hands out each step once, oldest first, so the callers see a queue of depth two.
//!
//! # Start-up protocol (no polling, no race)
//!
//! 1. The orchestrator creates the [`Domain`] and the [`ChainServices`] (all services).
//! 2. It spawns the robots; each calls [`Port::open`], which only *opens* services, creates
//!    all of the robot's ports and then reports "ready" (event id = robot index).
//! 3. The orchestrator blocks in [`ChainServices::wait_ready`] until every robot reported.
//!    From then on every notify reaches its listener (a notifier connects to all
//!    registered listeners on each notify). A state entry is readable as soon as it is
//!    written, whoever opened the service when.
//! 4. It releases the chain with [`ChainServices::notify`].
//!
//! # Wakes are never lost
//!
//! Futex flavour: the wake word is an event count (see `futex`). iceoryx2 flavours:
//! every notification fires its trigger (a `sem_post`, or a datagram for the socket
//! flavour): iceoryx2 0.10's shortcut of skipping the trigger while one seems
//! outstanding could leave a listener asleep with an event set (the race is in
//! `trigger`'s docs). A reader copies both step entries of a neighbour; when the one it
//! wants is not there yet and the other is newer, it reads the first again, so a step
//! written between the two reads is not skipped.
//!
//! # Files (all named `<prefix>...`, prefix `wc_<tag>_`; root `/dev/shm/wc-iox2/`, see `names::ROOT_DIR`)
//!
//! * per service: `services/<prefix><hash>.service` (static config) and
//!   `/dev/shm/<prefix><hash>_<id>.dynamic` (dynamic config);
//! * per node: `nodes/<prefix><node-id>.node_monitor{,_owner_lock,_context}` (liveness
//!   lock files) and a directory `nodes/<node-id>/` holding `<prefix>node.details`, one
//!   `.service_tag` per opened service and one `.port_tag` per port;
//! * per state service (created with it by the orchestrator, mapped by its readers and
//!   writer): the blackboard's entry management and payload segments in `/dev/shm`;
//! * per run, futex flavour: `/dev/shm/<prefix>wakes` (created and removed by
//!   [`ChainServices`]);
//! * per listener: `/dev/shm/<prefix>..._<id>.event_mgmt` (event state, and for the
//!   semaphore flavour the semaphore) plus, socket flavour only, a unix socket
//!   `<prefix><listener-id>.event` directly in the root;
//! * per domain: `/dev/shm/<prefix><hash>_node.0_10_0.global_mgmt`, a node-id counter that
//!   iceoryx2 never removes; [`ChainServices`]'s drop and [`cleanup_stale_domains`] remove
//!   it once no node of the domain exists.
//!
//! # File descriptors
//!
//! iceoryx2 keeps about two descriptors per opened service (static file, dynamic shm),
//! one per port (port tag), four per node, plus one per blackboard segment, listener
//! state and socket. iceoryx2 opens most of them *without*
//! `O_CLOEXEC`; this module marks them close-on-exec (see `fs::set_cloexec_on_domain_fds`)
//! so that robots do not inherit the orchestrator's `4 n` descriptors.

/// Defines an iceoryx2 service type identical to `iceoryx2::service::ipc::Service` but for
/// its event concept: the one copy of that list for both event flavours (`semaphore`,
/// `trigger`).
macro_rules! ipc_service_with_event {
    ($(#[$doc:meta])* $name:ident, $event:ty) => {
        $(#[$doc])*
        #[derive(Debug, Clone)]
        pub struct $name {}

        impl ::iceoryx2::service::Service for $name {
            type StaticStorage = ::iceoryx2_cal::static_storage::recommended::Ipc;
            type ConfigSerializer = ::iceoryx2_cal::serialize::recommended::Recommended;
            type PersistentDynamicStorage<
                T: ::core::fmt::Debug
                    + Send
                    + Sync
                    + ::iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend
                    + 'static,
            > = ::iceoryx2_cal::dynamic_storage::recommended::PersistentIpc<T>;
            type Bag = ::iceoryx2_cal::bag::recommended::Recommended;
            type DynamicStorage<
                T: ::core::fmt::Debug
                    + Send
                    + Sync
                    + ::iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend
                    + 'static,
            > = ::iceoryx2_cal::dynamic_storage::recommended::Ipc<T>;
            type ServiceNameHasher = ::iceoryx2_cal::hash::recommended::Recommended;
            type SharedMemory = ::iceoryx2_cal::shared_memory::recommended::Ipc<
                ::iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator,
            >;
            type ResizableSharedMemory = ::iceoryx2_cal::resizable_shared_memory::recommended::Ipc<
                ::iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator,
            >;
            type Connection = ::iceoryx2_cal::zero_copy_connection::recommended::Ipc;
            type Event = $event;
            type Monitoring = ::iceoryx2_cal::monitoring::recommended::Ipc;
            type Reactor = ::iceoryx2_cal::reactor::recommended::Ipc;
            type ArcThreadSafetyPolicy<
                T: Send + ::core::fmt::Debug + ::iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable,
            > = ::iceoryx2_cal::arc_sync_policy::single_threaded::SingleThreaded<T>;
            type BlackboardMgmt<
                KeyType: Send
                    + Sync
                    + ::core::fmt::Debug
                    + ::iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend
                    + 'static,
            > = ::iceoryx2_cal::dynamic_storage::recommended::Ipc<KeyType>;
            type BlackboardPayload = ::iceoryx2_cal::shared_memory::recommended::Ipc<
                ::iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator,
            >;
            type UniqueId = ::iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
        }

        impl ::iceoryx2::service::internal::ServiceInternal<$name> for $name {}
    };
}

mod chain;
mod cleanup;
mod error;
mod fs;
mod futex;
mod iox;
mod names;
mod port;
mod semaphore;
mod trigger;
mod wait;

use std::sync::Once;

use iceoryx2::config::Config;
use iceoryx2::prelude::LogLevel;

pub use chain::ChainServices;
pub use cleanup::{cleanup_dead_nodes, cleanup_stale_domains, remove_domain_if_last};
pub use error::TransportError;
pub(crate) use futex::timeout as futex_timeout;
pub use port::{Port, PortStats};

/// iceoryx2's IPC service type with unix datagram events (only the notifier differs from
/// the stock `ipc::Service`, see `trigger`). Node monitoring, static and dynamic storage
/// are the same for both flavours, so it is also used for listing nodes and services of
/// either flavour.
type Svc = trigger::SocketService;

/// How a robot is woken. All processes of a run use the domain's mechanism; the event
/// services carry it in their names, so a process using the other one fails to open them
/// (`DoesNotExist`) instead of waiting forever.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EventMechanism {
    /// iceoryx2's default: a unix datagram socket per listener, one `sendto` per notify
    /// (skipped while the listener has a wake pending). Works with iceoryx2's WaitSet.
    UnixDatagram,
    /// A POSIX semaphore in the listener's shared memory: no socket, a futex wake per
    /// notify. No WaitSet support (not needed: a robot waits on one listener).
    Semaphore,
    /// No iceoryx2 event services: a futex word per robot in one shared segment of the
    /// run, and the readiness reports beside them (see `futex`). A robot opens three
    /// services instead of seven, and a wake touches one cache line.
    Futex,
}

impl EventMechanism {
    /// The mechanism [`Domain::new`] uses unless [`EventMechanism::ENV`] says otherwise:
    /// futex words (against semaphores in `docs/performance.md`; semaphores are about
    /// twice as fast as unix datagrams, `examples/chain_bench.rs`).
    pub const DEFAULT: EventMechanism = EventMechanism::Futex;

    /// The environment variable that chooses the mechanism of [`Domain::new`]: `futex`,
    /// `semaphore` or `socket`. Every process of a run must agree, and robots inherit the
    /// orchestrator's environment, so setting it for `wavechain run` sets it for the run
    /// (a way to measure one mechanism against another with the same build).
    pub const ENV: &'static str = "WAVECHAIN_EVENTS";

    /// [`EventMechanism::DEFAULT`], or what [`EventMechanism::ENV`] names.
    pub fn from_env() -> Result<EventMechanism, TransportError> {
        match std::env::var(Self::ENV) {
            Err(_) => Ok(Self::DEFAULT),
            Ok(v) => Self::parse(&v).ok_or(TransportError::UnknownEvents { var: Self::ENV, value: v }),
        }
    }

    /// The mechanism of a name (`futex`, `semaphore`, `socket`).
    pub fn parse(name: &str) -> Option<EventMechanism> {
        match name {
            "futex" => Some(EventMechanism::Futex),
            "semaphore" => Some(EventMechanism::Semaphore),
            "socket" => Some(EventMechanism::UnixDatagram),
            _ => None,
        }
    }

    /// Its name, as [`EventMechanism::parse`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            EventMechanism::Futex => "futex",
            EventMechanism::Semaphore => "semaphore",
            EventMechanism::UnixDatagram => "socket",
        }
    }
}

/// The limits every service of a run is created with. They are derived from the chain
/// structure: each state has one writer (its robot; blackboards allow one) and two readers
/// (the neighbours), each wake event one listener (its robot) and three notifiers (the
/// neighbours and the orchestrator); spares for a bridge partner, a cut's relay, and a
/// dead robot's ports until they are cleaned up.
pub mod limits {
    /// Readers per state service: two neighbours, a bridge partner, spares.
    pub const STATE_MAX_READERS: usize = 6;
    /// Nodes per state service: orchestrator, robot, two neighbours, bridge partners and
    /// a relay, one spare.
    pub const STATE_MAX_NODES: usize = 8;
    /// Listeners per wake service: the robot itself.
    pub const WAKE_MAX_LISTENERS: usize = 1;
    /// Notifiers per wake service: two neighbours, the orchestrator, one spare.
    pub const WAKE_MAX_NOTIFIERS: usize = 5;
    /// Nodes per wake service: orchestrator, robot, two neighbours, one spare.
    pub const WAKE_MAX_NODES: usize = 6;
    /// Event ids on a wake service: 0 orchestrator, 1 from the left, 2 from the right.
    pub const WAKE_MAX_EVENT_ID: usize = 2;
}

/// Silences iceoryx2's own logging (config-file warnings etc.) down to errors, unless the
/// environment variable `IOX2_LOG_LEVEL` says otherwise. Idempotent; [`Domain::new`]
/// calls it.
pub fn silence_iceoryx2_logs() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error);
    });
}

// ---------------------------------------------------------------------------------------
// Domain
// ---------------------------------------------------------------------------------------

/// One iceoryx2 instance per run. Every file iceoryx2 creates for the run (in `/dev/shm`
/// and under `/dev/shm/wc-iox2/`) starts with [`Domain::prefix`], `wc_<tag>_`, so concurrent
/// runs and parallel tests never see each other.
#[derive(Debug, Clone)]
pub struct Domain {
    tag: String,
    prefix: String,
    events: EventMechanism,
    config: Config,
}

impl Domain {
    /// Longest accepted run tag. iceoryx2 puts a unix socket per listener at
    /// `/dev/shm/wc-iox2/<prefix><39-digit id>.event`, and a socket path has at most 107 bytes.
    pub const MAX_TAG_LEN: usize = 37;

    /// The domain of `run_tag` with the [`EventMechanism`] of this process's environment
    /// ([`EventMechanism::from_env`]: the default unless `WAVECHAIN_EVENTS` is set).
    /// A tag is 1 to [`Self::MAX_TAG_LEN`] characters of `[A-Za-z0-9-]`; see
    /// [`Domain::unique_tag`] for tags that embed the owner's pid.
    pub fn new(run_tag: &str) -> Result<Domain, TransportError> {
        Self::with_events(run_tag, EventMechanism::from_env()?)
    }

    /// The domain of `run_tag` with an explicit event mechanism (every process of the run
    /// must pass the same one).
    pub fn with_events(run_tag: &str, events: EventMechanism) -> Result<Domain, TransportError> {
        names::validate_tag(run_tag)?;
        silence_iceoryx2_logs();
        let prefix = names::prefix_of(run_tag);
        let config = names::domain_config(&prefix)?;
        Ok(Domain { tag: run_tag.to_owned(), prefix, events, config })
    }

    /// A fresh tag `<base><pid>-<seq>-<time>` for a run owned by this process; `base`
    /// should end with a non-digit, e.g. `"run-"`. The pid is informative (a stale domain
    /// is recognised by iceoryx2's node liveness, not by the pid), the sequence number and
    /// time make tags unique within and across processes.
    pub fn unique_tag(base: &str) -> String {
        names::unique_tag(base)
    }

    /// The run tag this domain was created from.
    pub fn tag(&self) -> &str {
        &self.tag
    }

    /// Marks this domain's descriptors of the process close-on-exec (iceoryx2 opens most
    /// without `O_CLOEXEC`), for a process that opens ports and also spawns, such as a
    /// host with a relay at a cut. Robots never spawn and skip it ([`ChainServices`]
    /// does it itself). Returns how many it marked.
    pub fn close_on_exec(&self) -> usize {
        fs::set_cloexec_on_domain_fds(&self.prefix)
    }

    /// The event mechanism of this domain.
    pub fn events(&self) -> EventMechanism {
        self.events
    }

    /// The file-name prefix of every iceoryx2 resource of this domain (`wc_<tag>_`).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Paths of every file or directory that currently carries this domain's prefix, in
    /// `/dev/shm` and under iceoryx2's root directory. Empty once a run is fully cleaned up.
    pub fn leftover_files(&self) -> Vec<std::path::PathBuf> {
        fs::files_with_prefix(&self.prefix)
    }
}

// ---------------------------------------------------------------------------------------
// Side
// ---------------------------------------------------------------------------------------

/// A neighbour of a robot in the chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// Robot `j - 1`.
    Left,
    /// Robot `j + 1`.
    Right,
}

impl Side {
    fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }
}

fn neighbour_of(agent: usize, n_agents: usize, side: Side) -> Option<usize> {
    match side {
        Side::Left => agent.checked_sub(1),
        Side::Right => (agent + 1 < n_agents).then_some(agent + 1),
    }
}

/// Crash simulation for the tests of the stale-domain cleanup (not for production use).
#[doc(hidden)]
pub mod testing {
    use super::*;

    /// Leaves what a process killed halfway through creating its node leaves: the node's
    /// monitor files without its details. Creates a node in `domain`, deletes every file
    /// of the node but its monitor, and leaks the node (its drop never runs); the caller
    /// is expected to exit without unwinding, as a killed process would.
    pub fn leave_half_created_node(domain: &Domain) -> Result<(), TransportError> {
        let node = iox::create_node::<Svc>(domain, "wc-half-born", None)?;
        let id = node.id().value().to_string();
        for path in fs::files_with_prefix(&domain.prefix) {
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            if name.contains(&id) && !name.contains(".node_monitor") {
                if path.is_dir() {
                    let _ = std::fs::remove_dir_all(&path);
                } else {
                    let _ = std::fs::remove_file(&path);
                }
            }
        }
        std::mem::forget(node);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours() {
        assert_eq!(neighbour_of(0, 3, Side::Left), None);
        assert_eq!(neighbour_of(0, 3, Side::Right), Some(1));
        assert_eq!(neighbour_of(2, 3, Side::Right), None);
        assert_eq!(neighbour_of(2, 3, Side::Left), Some(1));
        assert_eq!(neighbour_of(0, 1, Side::Right), None);
    }

    #[test]
    fn bad_tags_are_rejected() {
        assert!(Domain::new("").is_err());
        assert!(Domain::new("a_b").is_err());
        assert!(Domain::new("a/b").is_err());
        assert!(Domain::new(&"x".repeat(Domain::MAX_TAG_LEN + 1)).is_err());
        let d = Domain::new("ok-Tag-1").unwrap();
        assert_eq!(d.prefix(), "wc_ok-Tag-1_");
        assert_eq!(d.tag(), "ok-Tag-1");
    }

    #[test]
    fn unique_tags_differ_and_are_valid() {
        let a = Domain::unique_tag("t-");
        let b = Domain::unique_tag("t-");
        assert_ne!(a, b);
        Domain::new(&a).unwrap();
        assert!(a.starts_with(&format!("t-{}-", std::process::id())));
    }
}
