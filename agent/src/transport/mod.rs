//! The transport between neighbouring robots: iceoryx2 shared-memory IPC.
//!
//! The interface is deliberately narrow (no iceoryx2 type escapes this module) so that a
//! second transport (zenoh) can be added behind the same shape:
//!
//! * [`Domain`]: one isolated iceoryx2 instance per run (its own file-name prefix).
//! * [`ChainServices`]: created by the orchestrator *before* any robot process is spawned;
//!   owns every service of the run, receives the robots' readiness reports
//!   ([`ChainServices::wait_ready`]) and wakes robots ([`ChainServices::notify`]).
//! * [`Port`]: one robot's ports: its state publisher, subscribers to both neighbours'
//!   states, a listener on its own wake event and notifiers to its neighbours' wake events.
//! * [`cleanup_dead_nodes`] / [`cleanup_stale_domains`]: removal of what dead processes
//!   left, through iceoryx2's own dead-node cleanup (never by deleting files by hand).
//!
//! # Services of a run with `n` robots
//!
//! | service name     | pattern      | created by    | used by                                   |
//! |------------------|--------------|---------------|-------------------------------------------|
//! | `wc/state/<j>`   | pub-sub      | orchestrator  | robot j publishes, j-1 and j+1 subscribe  |
//! | `wc/wake/<j>`    | event        | orchestrator  | robot j listens, j-1, j+1, orchestrator notify |
//! | `wc/ready`       | event        | orchestrator  | orchestrator listens, robot j notifies once with event id j |
//!
//! # Start-up protocol (no polling, no race)
//!
//! 1. The orchestrator creates the [`Domain`] and the [`ChainServices`] (all services).
//! 2. It spawns the robots; each calls [`Port::open`], which only *opens* services, creates
//!    all of the robot's ports and then reports "ready" (event id = robot index).
//! 3. The orchestrator blocks in [`ChainServices::wait_ready`] until every robot reported.
//!    From then on every sample that is published reaches its subscribers: a publisher
//!    connects to all registered subscribers on each send, a notifier to all registered
//!    listeners on each notify.
//! 4. It releases the chain with [`ChainServices::notify`].
//!
//! Samples published *before* both neighbours' ports exist are lost (the state services
//! keep no history, on purpose: a late subscriber must never see a stale step). This is
//! what the ready barrier is for.

mod error;
mod fs;
mod names;

use std::sync::Once;
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{
    BackpressureStrategy, CallbackProgression, EventId, LogLevel, MessagingPattern, NodeName,
    ServiceName, SignalHandlingMode,
};
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::Service as _;

use crate::message::AgentState;

pub use error::TransportError;

/// The iceoryx2 service flavour used for every service of a run.
type Svc = iceoryx2::service::ipc::Service;

type StatePublisher = Publisher<Svc, AgentState, ()>;
type StateSubscriber = Subscriber<Svc, AgentState, ()>;

/// The limits every service of a run is created with. They are derived from the chain
/// structure: each state has one publisher (its robot) and two readers (the neighbours),
/// each wake event one listener (its robot) and three notifiers (the neighbours and the
/// orchestrator); one spare port and node each for a supervisor or recorder.
pub mod limits {
    /// Publishers per state service: the robot itself.
    pub const STATE_MAX_PUBLISHERS: usize = 1;
    /// Subscribers per state service: two neighbours and one spare (recorder).
    pub const STATE_MAX_SUBSCRIBERS: usize = 3;
    /// Samples a subscriber can hold unread. Lockstep keeps neighbours at most one step
    /// apart, so at most two samples are ever unread per link; four leaves margin. The
    /// buffer never overflows silently: safe overflow is off and the publisher discards the
    /// *new* sample for a full subscriber (counted in [`super::PortStats::undelivered`]),
    /// so a neighbour that stopped reading shows up as a wait timeout, not as a step it
    /// never saw.
    pub const STATE_BUFFER: usize = 4;
    /// No history: a late subscriber must not get a stale step (see the ready barrier).
    pub const STATE_HISTORY: usize = 0;
    /// [`super::Port::receive`] copies the payload out and releases the sample at once.
    pub const STATE_MAX_BORROWED: usize = 2;
    /// Nodes per state service: orchestrator, robot, two neighbours, one spare.
    pub const STATE_MAX_NODES: usize = 5;
    /// Listeners per wake service: the robot itself.
    pub const WAKE_MAX_LISTENERS: usize = 1;
    /// Notifiers per wake service: two neighbours, the orchestrator, one spare.
    pub const WAKE_MAX_NOTIFIERS: usize = 4;
    /// Nodes per wake service: orchestrator, robot, two neighbours, one spare.
    pub const WAKE_MAX_NODES: usize = 5;
    /// Event ids on a wake service: 0 orchestrator, 1 from the left, 2 from the right.
    pub const WAKE_MAX_EVENT_ID: usize = 2;
}

/// Wake event ids (informational; [`Port::wait`] does not distinguish them).
const WAKE_FROM_ORCHESTRATOR: EventId = EventId::new(0);
const WAKE_FROM_LEFT: EventId = EventId::new(1);
const WAKE_FROM_RIGHT: EventId = EventId::new(2);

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
/// and under `/tmp/iceoryx2/`) starts with [`Domain::prefix`], `wc_<tag>_`, so concurrent
/// runs and parallel tests never see each other.
#[derive(Debug, Clone)]
pub struct Domain {
    tag: String,
    prefix: String,
    config: Config,
}

impl Domain {
    /// Longest accepted run tag. iceoryx2 puts a unix socket per listener at
    /// `/tmp/iceoryx2/<prefix><39-digit id>.event`, and a socket path has at most 107 bytes.
    pub const MAX_TAG_LEN: usize = 40;

    /// Opens (or, for the first process, establishes) the domain of `run_tag`.
    /// A tag is 1 to [`Self::MAX_TAG_LEN`] characters of `[A-Za-z0-9-]`; see
    /// [`Domain::unique_tag`] for tags that embed the owner's pid.
    pub fn new(run_tag: &str) -> Result<Domain, TransportError> {
        names::validate_tag(run_tag)?;
        silence_iceoryx2_logs();
        let prefix = names::prefix_of(run_tag);
        let config = names::domain_config(&prefix)?;
        Ok(Domain {
            tag: run_tag.to_owned(),
            prefix,
            config,
        })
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

    /// The file-name prefix of every iceoryx2 resource of this domain (`wc_<tag>_`).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Paths of every file or directory that currently carries this domain's prefix, in
    /// `/dev/shm` and under iceoryx2's root directory. Empty once a run is fully cleaned up.
    pub fn leftover_files(&self) -> Vec<std::path::PathBuf> {
        fs::files_with_prefix(&self.prefix)
    }

    fn create_node(&self, name: &str, agent: Option<usize>) -> Result<Node<Svc>, TransportError> {
        let node_name = NodeName::new(name).map_err(|e| TransportError::NodeCreation {
            agent,
            detail: format!("invalid node name {name:?}: {e:?}"),
        })?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            // The runtime decides what SIGINT/SIGTERM do; iceoryx2 must not swallow them.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| {
                error::classify(TransportError::NodeCreation {
                    agent,
                    detail: format!("{e:?}"),
                })
            })
    }
}

// ---------------------------------------------------------------------------------------
// ChainServices (orchestrator side)
// ---------------------------------------------------------------------------------------

/// Every service of a run, created by the orchestrator before any robot is spawned, and
/// kept alive until this value is dropped. When it drops (and every robot has dropped
/// its [`Port`] or died and been cleaned up), iceoryx2 removes all files of the services.
pub struct ChainServices {
    n_agents: usize,
    /// Descriptors marked close-on-exec so far (diagnostics).
    cloexec_marked: usize,
    ready_seen: Vec<bool>,
    ready_count: usize,
    /// `None` only while dropping.
    owned: Option<Owned>,
    domain: Domain,
}

/// The iceoryx2 resources of [`ChainServices`].
struct Owned {
    // Field order is drop order: ports, then service handles, then the node.
    ready_listener: Listener<Svc>,
    wake_notifiers: Vec<Option<Notifier<Svc>>>,
    wake: Vec<EventFactory<Svc>>,
    _state: Vec<PubSubFactory<Svc, AgentState, ()>>,
    _ready: EventFactory<Svc>,
    node: Node<Svc>,
}

impl core::fmt::Debug for ChainServices {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ChainServices")
            .field("domain", &self.domain.tag)
            .field("n_agents", &self.n_agents)
            .field("ready", &self.ready_count)
            .finish()
    }
}

impl ChainServices {
    /// Creates the state and wake services of `n_agents` robots and the ready service.
    /// Fails if any of them already exists (a domain belongs to one run).
    ///
    /// Also raises this process's soft file-descriptor limit to the hard limit: the
    /// orchestrator holds two service handles per robot.
    pub fn create(domain: &Domain, n_agents: usize) -> Result<Self, TransportError> {
        if n_agents == 0 {
            return Err(TransportError::NoSuchAgent { agent: 0, n_agents });
        }
        fs::raise_fd_limit();
        match Self::create_owned(domain, n_agents) {
            Ok(owned) => Ok(ChainServices {
                cloexec_marked: fs::set_cloexec_on_domain_fds(&domain.prefix),
                n_agents,
                ready_seen: vec![false; n_agents],
                ready_count: 0,
                owned: Some(owned),
                domain: domain.clone(),
            }),
            Err(e) => {
                // whatever was created is gone again; drop the domain's last file too
                remove_domain_if_unused(domain);
                Err(e)
            }
        }
    }

    fn create_owned(domain: &Domain, n_agents: usize) -> Result<Owned, TransportError> {
        let node = domain.create_node("wc-orchestrator", None)?;
        let mut state = Vec::with_capacity(n_agents);
        let mut wake = Vec::with_capacity(n_agents);
        for j in 0..n_agents {
            let name = names::state_service(j);
            let service = node
                .service_builder(&service_name(&name)?)
                .publish_subscribe::<AgentState>()
                .max_publishers(limits::STATE_MAX_PUBLISHERS)
                .max_subscribers(limits::STATE_MAX_SUBSCRIBERS)
                .subscriber_max_buffer_size(limits::STATE_BUFFER)
                .history_size(limits::STATE_HISTORY)
                .subscriber_max_borrowed_samples(limits::STATE_MAX_BORROWED)
                .enable_safe_overflow(false)
                .max_nodes(limits::STATE_MAX_NODES)
                .create()
                .map_err(|e| {
                    error::classify(TransportError::CreateService {
                        service: name.clone(),
                        detail: format!("{e:?}"),
                    })
                })?;
            state.push(service);

            let name = names::wake_service(j);
            let service = node
                .service_builder(&service_name(&name)?)
                .event()
                .max_listeners(limits::WAKE_MAX_LISTENERS)
                .max_notifiers(limits::WAKE_MAX_NOTIFIERS)
                .max_nodes(limits::WAKE_MAX_NODES)
                .event_id_max_value(limits::WAKE_MAX_EVENT_ID)
                .create()
                .map_err(|e| {
                    error::classify(TransportError::CreateService {
                        service: name.clone(),
                        detail: format!("{e:?}"),
                    })
                })?;
            wake.push(service);
        }

        let name = names::READY_SERVICE.to_owned();
        let ready = node
            .service_builder(&service_name(&name)?)
            .event()
            .max_listeners(1)
            .max_notifiers(n_agents + 1)
            .max_nodes(n_agents + 2)
            .event_id_max_value(n_agents)
            .create()
            .map_err(|e| {
                error::classify(TransportError::CreateService {
                    service: name.clone(),
                    detail: format!("{e:?}"),
                })
            })?;
        let ready_listener = ready.listener_builder().create().map_err(|e| {
            error::classify(TransportError::CreatePort {
                port: "listener",
                service: name.clone(),
                agent: None,
                detail: format!("{e:?}"),
            })
        })?;

        Ok(Owned {
            ready_listener,
            wake_notifiers: (0..n_agents).map(|_| None).collect(),
            wake,
            _state: state,
            _ready: ready,
            node,
        })
    }

    fn owned(&mut self) -> &mut Owned {
        self.owned.as_mut().expect("ChainServices is alive")
    }

    /// Number of robots the services were created for.
    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    /// The domain the services live in.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// Wakes robot `agent` (the orchestrator uses it to release or resume the leaders).
    /// The notifier is created on first use and kept, so repeated calls cost one
    /// notification each (nothing at all while the robot has an unconsumed wake pending).
    pub fn notify(&mut self, agent: usize) -> Result<(), TransportError> {
        if agent >= self.n_agents {
            return Err(TransportError::NoSuchAgent {
                agent,
                n_agents: self.n_agents,
            });
        }
        let owned = self.owned();
        let fresh = owned.wake_notifiers[agent].is_none();
        if fresh {
            let notifier = owned.wake[agent]
                .notifier_builder()
                .default_event_id(WAKE_FROM_ORCHESTRATOR)
                .create()
                .map_err(|e| {
                    error::classify(TransportError::CreatePort {
                        port: "notifier",
                        service: names::wake_service(agent),
                        agent: Some(agent),
                        detail: format!("{e:?}"),
                    })
                })?;
            owned.wake_notifiers[agent] = Some(notifier);
        }
        let notifier = owned.wake_notifiers[agent].as_ref().expect("created above");
        notifier.notify().map_err(|e| TransportError::Notify {
            agent,
            detail: format!("{e:?}"),
        })?;
        if fresh {
            // the notifier's socket to the robot's listener exists only after a notify
            self.cloexec_marked += fs::set_cloexec_on_domain_fds(&self.domain.prefix);
        }
        Ok(())
    }

    /// Blocks until every robot has opened its [`Port`] (each reports once, from
    /// [`Port::open`]), or fails with [`TransportError::NotReady`] naming the missing
    /// robots when `timeout` expires. Returns at once if all have reported already.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<(), TransportError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.drain_ready(None)?;
            if self.ready_count == self.n_agents {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(TransportError::NotReady {
                    missing: self.missing_agents(),
                    n_agents: self.n_agents,
                });
            }
            self.drain_ready(Some(deadline - now))?;
            if self.ready_count == self.n_agents {
                return Ok(());
            }
        }
    }

    /// Robots that have opened their [`Port`] so far (non-blocking).
    pub fn ready_agents(&mut self) -> Result<usize, TransportError> {
        self.drain_ready(None)?;
        Ok(self.ready_count)
    }

    /// Robots that have not reported ready yet, as of the last drain.
    pub fn missing_agents(&self) -> Vec<usize> {
        (0..self.n_agents)
            .filter(|&j| !self.ready_seen[j])
            .collect()
    }

    fn drain_ready(&mut self, timeout: Option<Duration>) -> Result<(), TransportError> {
        let seen = &mut self.ready_seen;
        let count = &mut self.ready_count;
        let listener = &self.owned.as_ref().expect("alive").ready_listener;
        let mut mark = |id: usize| {
            if let Some(s) = seen.get_mut(id) {
                if !*s {
                    *s = true;
                    *count += 1;
                }
            }
        };
        let result = match timeout {
            None => listener.try_wait(|activation| mark(activation.id.as_value())),
            Some(t) => listener.timed_wait(|activation| mark(activation.id.as_value()), t),
        };
        result.map(|_| ()).map_err(|e| TransportError::Wait {
            agent: None,
            detail: format!("ready listener: {e:?}"),
        })
    }

    /// Removes what dead processes of this domain left (see [`cleanup_dead_nodes`]).
    pub fn cleanup_dead_nodes(&mut self) -> usize {
        self.owned().node.try_cleanup_dead_nodes().cleanups as usize
    }
}

impl Drop for ChainServices {
    /// Cleans up dead robots' nodes (a killed robot still counts as a user of its services
    /// until then), drops every service handle (iceoryx2 removes a service with its last
    /// user) and, if no process of the domain is left, the domain's last file.
    fn drop(&mut self) {
        if let Some(owned) = self.owned.take() {
            let _ = owned.node.try_cleanup_dead_nodes();
            drop(owned);
        }
        remove_domain_if_unused(&self.domain);
    }
}

// ---------------------------------------------------------------------------------------
// Port (robot side)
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

/// Counters a [`Port`] keeps; cheap, for the robot's own accounting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PortStats {
    /// Samples published.
    pub published: u64,
    /// Publishes that reached fewer subscribers than this robot has neighbours (a
    /// neighbour is not connected, has exited, or has a full buffer because it stopped
    /// reading). Expected only for the last step(s) of a run, when neighbours finish.
    pub undelivered: u64,
    /// Samples received from both sides.
    pub received: u64,
    /// [`Port::wait`] calls that were woken by a notification.
    pub wakes: u64,
    /// [`Port::wait`] calls that timed out.
    pub timeouts: u64,
    /// Early returns of the underlying listener without any event (absorbed by
    /// [`Port::wait`], which keeps waiting).
    pub empty_wakes: u64,
}

/// One robot's ports. Only [`Port::open`]s services created by [`ChainServices`].
pub struct Port {
    agent: usize,
    n_agents: usize,
    neighbours: usize,
    stats: PortStats,
    // Field order is drop order: ports first, the node last.
    publisher: StatePublisher,
    subscribers: [Option<StateSubscriber>; 2],
    listener: Listener<Svc>,
    notifiers: [Option<Notifier<Svc>>; 2],
    _node: Node<Svc>,
}

impl core::fmt::Debug for Port {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Port")
            .field("agent", &self.agent)
            .field("n_agents", &self.n_agents)
            .field("stats", &self.stats)
            .finish()
    }
}

impl Port {
    /// Opens robot `agent`'s ports in a chain of `n_agents`, then reports the robot ready to
    /// the orchestrator ([`ChainServices::wait_ready`]). Never creates a service, so any
    /// number of robots may call it concurrently.
    pub fn open(domain: &Domain, agent: usize, n_agents: usize) -> Result<Port, TransportError> {
        if agent >= n_agents {
            return Err(TransportError::NoSuchAgent { agent, n_agents });
        }
        let node = domain.create_node(&format!("wc-agent-{agent}"), Some(agent))?;

        let own_state = open_state(&node, agent, agent)?;
        let publisher = own_state
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| {
                error::classify(TransportError::CreatePort {
                    port: "publisher",
                    service: names::state_service(agent),
                    agent: Some(agent),
                    detail: format!("{e:?}"),
                })
            })?;
        let own_wake = open_wake(&node, agent, agent)?;
        let listener = own_wake.listener_builder().create().map_err(|e| {
            error::classify(TransportError::CreatePort {
                port: "listener",
                service: names::wake_service(agent),
                agent: Some(agent),
                detail: format!("{e:?}"),
            })
        })?;

        let mut subscribers = [None, None];
        let mut notifiers = [None, None];
        let mut neighbours = 0;
        for side in [Side::Left, Side::Right] {
            let Some(other) = neighbour_of(agent, n_agents, side) else {
                continue;
            };
            neighbours += 1;
            let state = open_state(&node, other, agent)?;
            let subscriber = state
                .subscriber_builder()
                .buffer_size(limits::STATE_BUFFER)
                .create()
                .map_err(|e| {
                    error::classify(TransportError::CreatePort {
                        port: "subscriber",
                        service: names::state_service(other),
                        agent: Some(agent),
                        detail: format!("{e:?}"),
                    })
                })?;
            subscribers[side.index()] = Some(subscriber);

            // The neighbour learns from the id which side woke it: we are its right
            // neighbour if it is our left one.
            let id = match side {
                Side::Left => WAKE_FROM_RIGHT,
                Side::Right => WAKE_FROM_LEFT,
            };
            let wake = open_wake(&node, other, agent)?;
            let notifier = wake
                .notifier_builder()
                .default_event_id(id)
                .create()
                .map_err(|e| {
                    error::classify(TransportError::CreatePort {
                        port: "notifier",
                        service: names::wake_service(other),
                        agent: Some(agent),
                        detail: format!("{e:?}"),
                    })
                })?;
            notifiers[side.index()] = Some(notifier);
        }

        report_ready(&node, agent)?;
        // A robot spawns nothing today, but must not leak the run's descriptors if it does.
        fs::set_cloexec_on_domain_fds(&domain.prefix);

        Ok(Port {
            agent,
            n_agents,
            neighbours,
            stats: PortStats::default(),
            publisher,
            subscribers,
            listener,
            notifiers,
            _node: node,
        })
    }

    /// This robot's index.
    pub fn agent(&self) -> usize {
        self.agent
    }

    /// The chain length the port was opened for.
    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    /// Whether this robot has a neighbour on `side`.
    pub fn has_neighbour(&self, side: Side) -> bool {
        self.subscribers[side.index()].is_some()
    }

    /// The counters of this port.
    pub fn stats(&self) -> PortStats {
        self.stats
    }

    /// Publishes this robot's state, then wakes both neighbours.
    ///
    /// A sample that cannot be delivered to a neighbour (it is gone, or its buffer is full
    /// because it stopped reading) is not an error here (the neighbour of a robot that
    /// finished its run is gone by design); it is counted in [`PortStats::undelivered`],
    /// and the robot that misses it fails its own bounded wait.
    pub fn publish(&mut self, state: &AgentState) -> Result<(), TransportError> {
        let delivered = self
            .publisher
            .send_copy(*state)
            .map_err(|e| TransportError::Send {
                agent: self.agent,
                step: state.step,
                detail: format!("{e:?}"),
            })?;
        self.stats.published += 1;
        if delivered < self.neighbours {
            self.stats.undelivered += 1;
        }
        for notifier in self.notifiers.iter().flatten() {
            notifier.notify().map_err(|e| TransportError::Notify {
                agent: self.agent,
                detail: format!("{e:?}"),
            })?;
        }
        Ok(())
    }

    /// The oldest unread sample from the neighbour on `side`; `Ok(None)` if there is none
    /// or the robot has no neighbour there. Samples are copied out; nothing is borrowed.
    pub fn receive(&mut self, side: Side) -> Result<Option<AgentState>, TransportError> {
        let Some(subscriber) = &self.subscribers[side.index()] else {
            return Ok(None);
        };
        match subscriber.receive() {
            Ok(Some(sample)) => {
                self.stats.received += 1;
                Ok(Some(*sample.payload()))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(TransportError::Receive {
                agent: self.agent,
                side,
                detail: format!("{e:?}"),
            }),
        }
    }

    /// Blocks on this robot's wake event until it is notified (`Ok(true)`) or `timeout`
    /// passes (`Ok(false)`). Returns at once if a notification is already pending, and
    /// consumes every pending notification, so one wait absorbs any number of notifies.
    ///
    /// iceoryx2's listener can return early with zero events (a notification whose event
    /// bits an earlier wait already drained); such a return is not a wake, and the wait
    /// continues until a real notification or the deadline.
    pub fn wait(&mut self, timeout: Duration) -> Result<bool, TransportError> {
        let deadline = Instant::now() + timeout;
        let mut remaining = timeout;
        loop {
            let mut woken = false;
            let n = self
                .listener
                .timed_wait(|_| woken = true, remaining)
                .map_err(|e| TransportError::Wait {
                    agent: Some(self.agent),
                    detail: format!("{e:?}"),
                })?;
            if woken || n > 0 {
                self.stats.wakes += 1;
                return Ok(true);
            }
            let now = Instant::now();
            if now >= deadline {
                self.stats.timeouts += 1;
                return Ok(false);
            }
            self.stats.empty_wakes += 1;
            remaining = deadline - now;
        }
    }

    /// Consumes pending notifications without blocking; true if there were any.
    pub fn try_wait(&mut self) -> Result<bool, TransportError> {
        let mut woken = false;
        let n = self
            .listener
            .try_wait(|_| woken = true)
            .map_err(|e| TransportError::Wait {
                agent: Some(self.agent),
                detail: format!("{e:?}"),
            })?;
        Ok(woken || n > 0)
    }
}

fn neighbour_of(agent: usize, n_agents: usize, side: Side) -> Option<usize> {
    match side {
        Side::Left => agent.checked_sub(1),
        Side::Right => (agent + 1 < n_agents).then_some(agent + 1),
    }
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::CreateService {
        service: name.to_owned(),
        detail: format!("invalid service name: {e:?}"),
    })
}

fn open_state(
    node: &Node<Svc>,
    of: usize,
    agent: usize,
) -> Result<PubSubFactory<Svc, AgentState, ()>, TransportError> {
    let name = names::state_service(of);
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<AgentState>()
        .open()
        .map_err(|e| {
            error::classify(TransportError::OpenService {
                service: name,
                agent,
                detail: format!("{e:?}"),
            })
        })
}

fn open_wake(
    node: &Node<Svc>,
    of: usize,
    agent: usize,
) -> Result<EventFactory<Svc>, TransportError> {
    let name = names::wake_service(of);
    node.service_builder(&service_name(&name)?)
        .event()
        .open()
        .map_err(|e| {
            error::classify(TransportError::OpenService {
                service: name,
                agent,
                detail: format!("{e:?}"),
            })
        })
}

/// Tells the orchestrator that `agent`'s ports exist. The service handle and notifier are
/// dropped right away: a robot keeps no resources for this one-off report.
fn report_ready(node: &Node<Svc>, agent: usize) -> Result<(), TransportError> {
    let name = names::READY_SERVICE;
    let ready = node
        .service_builder(&service_name(name)?)
        .event()
        .open()
        .map_err(|e| {
            error::classify(TransportError::OpenService {
                service: name.to_owned(),
                agent,
                detail: format!("{e:?}"),
            })
        })?;
    let notifier = ready.notifier_builder().create().map_err(|e| {
        error::classify(TransportError::CreatePort {
            port: "notifier",
            service: name.to_owned(),
            agent: Some(agent),
            detail: format!("{e:?}"),
        })
    })?;
    notifier
        .notify_with_custom_event_id(EventId::new(agent))
        .map_err(|e| TransportError::Notify {
            agent,
            detail: format!("ready report: {e:?}"),
        })?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Cleanup
// ---------------------------------------------------------------------------------------

/// Removes what dead processes of this domain left: iceoryx2's dead-node cleanup (their
/// ports, connections, node files, and services whose last user they were), for this
/// domain only. Reap dead children first (`waitpid`). Returns the number of dead nodes
/// cleaned up.
pub fn cleanup_dead_nodes(domain: &Domain) -> Result<usize, TransportError> {
    let mut cleaned = 0;
    let mut failures = Vec::new();
    Node::<Svc>::list(&domain.config, |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => cleaned += 1,
                Err(e) => failures.push(format!("{e:?}")),
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::Cleanup {
        domain: domain.tag.clone(),
        detail: format!("listing nodes: {e:?}"),
    })?;
    if cleaned == 0 && !failures.is_empty() {
        return Err(TransportError::Cleanup {
            domain: domain.tag.clone(),
            detail: failures.join(", "),
        });
    }
    Ok(cleaned)
}

/// Cleans up the domains of earlier runs whose tag starts with `tag_prefix` and that no
/// live process uses any more: a domain is stale when none of its iceoryx2 nodes is alive
/// (iceoryx2 tracks liveness with a lock file per node, which dies with its process, so a
/// reused pid cannot fool it). Its dead nodes are cleaned up, then any service left
/// without users is removed through iceoryx2. Returns the number of domains cleaned.
/// Domains with a live node (a run in progress) are never touched.
pub fn cleanup_stale_domains(tag_prefix: &str) -> Result<usize, TransportError> {
    let mut cleaned = 0;
    for tag in fs::domain_tags(tag_prefix) {
        let Ok(domain) = Domain::new(&tag) else {
            continue;
        };
        let mut alive = 0usize;
        let mut dead = 0usize;
        let _ = Node::<Svc>::list(&domain.config, |state| {
            match state {
                NodeState::Alive(_) => alive += 1,
                NodeState::Dead(_) => dead += 1,
                _ => {}
            }
            CallbackProgression::Continue
        });
        if alive > 0 {
            continue;
        }
        if dead > 0 {
            cleanup_dead_nodes(&domain)?;
        }
        remove_orphan_services(&domain)?;
        remove_domain_if_unused(&domain);
        cleaned += 1;
    }
    Ok(cleaned)
}

/// Removes the domain's global management segment (`/dev/shm/<prefix><hash>_node.<version>.global_mgmt`,
/// a persistent node-id counter that iceoryx2 creates on the first node of a domain and
/// never removes by itself) once the domain has no node at all.
///
/// Uses iceoryx2's own (doc-hidden) removal function; a process that creates a node in the
/// domain afterwards simply creates the segment again.
fn remove_domain_if_unused(domain: &Domain) {
    let mut nodes = 0usize;
    if Node::<Svc>::list(&domain.config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .is_err()
    {
        return;
    }
    if nodes == 0 {
        // SAFETY: no node of this domain exists, so no process uses the segment (a process
        // uses it only while creating a node).
        let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Svc>(&domain.config) };
    }
}

/// Services of a domain without a live node (e.g. the orchestrator died while creating
/// them). Only called for domains without any live node.
fn remove_orphan_services(domain: &Domain) -> Result<(), TransportError> {
    let mut orphans = Vec::new();
    let _ = Svc::list(&domain.config, |details| {
        use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Static;
        let pattern = match details.static_details.messaging_pattern() {
            Static::PublishSubscribe(_) => MessagingPattern::PublishSubscribe,
            Static::Event(_) => MessagingPattern::Event,
            Static::RequestResponse(_) => MessagingPattern::RequestResponse,
            Static::Blackboard(_) => MessagingPattern::Blackboard,
            #[allow(unreachable_patterns)]
            _ => return CallbackProgression::Continue,
        };
        orphans.push((*details.static_details.name(), pattern));
        CallbackProgression::Continue
    });
    if orphans.is_empty() {
        return Ok(());
    }
    let node = domain.create_node("wc-cleanup", None)?;
    for (name, pattern) in orphans {
        // SAFETY: no live node exists in this domain, so no process uses the service.
        let _ = unsafe { node.force_remove_service(&name, pattern) };
    }
    drop(node);
    Ok(())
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
