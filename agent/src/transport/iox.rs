//! The iceoryx2 backend, generic over the iceoryx2 service type `S` (which selects
//! iceoryx2's event mechanism: unix datagram sockets or shared-memory semaphores), with
//! the wakes either on iceoryx2 event services or, by default, on the futex words of
//! `futex` (then no event service exists). The public types (`ChainServices`, `Port`) hold these
//! behind trait objects, so no iceoryx2 type leaks out.

use std::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::reader::{EntryHandle, Reader};
use iceoryx2::port::writer::{EntryHandleMut, Writer};
use iceoryx2::prelude::SignalHandlingMode;
use iceoryx2::prelude::{EventId, NodeBuilder, NodeName, ServiceName};
use iceoryx2::service::port_factory::blackboard::PortFactory as BlackboardFactory;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::Service;

use super::futex::{ChainWakes, RobotWakes};
use super::wait::{WaitError, Waited};
use super::{fs, limits, names, neighbour_of, Domain, EventMechanism, Side, TransportError};
use crate::message::AgentState;

/// Wake event ids (informational; `Port::wait` does not distinguish them).
const WAKE_FROM_ORCHESTRATOR: EventId = EventId::new(0);
const WAKE_FROM_LEFT: EventId = EventId::new(1);
const WAKE_FROM_RIGHT: EventId = EventId::new(2);

/// What `ChainServices` needs from a backend.
pub(super) trait ChainBackend {
    /// Wakes robot `agent`; `Ok(true)` if the notifier was created by this call.
    fn notify(&mut self, agent: usize) -> Result<bool, TransportError>;
    /// Drains the ready listener (blocking up to `timeout` if `Some`), reporting each
    /// robot index that reported ready.
    fn drain_ready(&mut self, timeout: Option<Duration>, mark: &mut dyn FnMut(usize)) -> Result<(), TransportError>;
}

/// A robot's state service is a blackboard with two entries, the keys of the step
/// parities: entry `k % 2` holds its latest state of an even or odd step. A reader copies
/// an entry out of shared memory (a seqlock-style read, no queue, no allocation, no
/// connection bookkeeping); the writer overwrites one in place. Lockstep keeps a robot at
/// most one step ahead of each neighbour, so the entry it overwrites with step k+2 holds
/// step k, which both neighbours have read before (they published k+1, which it needed).
pub(super) const STATE_KEYS: [u64; 2] = [0, 1];

/// An entry's value before its robot wrote it: no step.
pub(super) const NO_STEP: u64 = u64::MAX;

/// What `Port` needs from a backend.
pub(super) trait PortBackend {
    fn has_neighbour(&self, side: Side) -> bool;
    /// Writes the sample into this robot's state entries.
    fn send(&mut self, state: &AgentState);
    /// Wakes both neighbours.
    fn notify_neighbours(&mut self) -> Result<(), String>;
    /// Wakes the neighbour on one side (no-op without one).
    fn notify_side(&mut self, side: Side) -> Result<(), String>;
    /// Whether the neighbour on `side` has unread samples.
    fn has_samples(&self, side: Side) -> bool;
    /// Re-point the `side` ports at robot `other` (bridging over a lost neighbour); its
    /// steps from `from_step` on are received.
    fn rebind(&mut self, side: Side, other: usize, from_step: u64) -> Result<(), TransportError>;
    fn receive(&mut self, side: Side) -> Result<Option<AgentState>, String>;
    /// One wait on the listener.
    fn timed_wait(&mut self, timeout: Duration) -> Result<Waited, WaitError>;
    fn try_wait(&mut self) -> Result<bool, WaitError>;
}

fn wait_error(e: iceoryx2::port::listener::ListenerWaitError) -> WaitError {
    if e == iceoryx2::port::listener::ListenerWaitError::InterruptSignal {
        WaitError::Interrupted
    } else {
        WaitError::Other(format!("{e:?}"))
    }
}

pub(super) fn create_node<S: Service>(
    domain: &Domain,
    name: &str,
    agent: Option<usize>,
) -> Result<Node<S>, TransportError> {
    let node_name = NodeName::new(name)
        .map_err(|e| TransportError::NodeCreation { agent, detail: format!("invalid node name {name:?}: {e:?}") })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&domain.config)
        // The runtime decides what SIGINT/SIGTERM do; iceoryx2 must not swallow them.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| fs::classify(TransportError::NodeCreation { agent, detail: format!("{e:?}") }))
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::CreateService {
        service: name.to_owned(),
        detail: format!("invalid service name: {e:?}"),
    })
}

fn create_err(service: &str) -> impl FnOnce(String) -> TransportError + '_ {
    move |detail| fs::classify(TransportError::CreateService { service: service.to_owned(), detail })
}

fn port_err<'a>(
    port: &'static str,
    service: &'a str,
    agent: Option<usize>,
) -> impl FnOnce(String) -> TransportError + 'a {
    move |detail| fs::classify(TransportError::CreatePort { port, service: service.to_owned(), agent, detail })
}

fn open_err(service: &str, agent: usize) -> impl FnOnce(String) -> TransportError + '_ {
    move |detail| fs::classify(TransportError::OpenService { service: service.to_owned(), agent, detail })
}

// ---------------------------------------------------------------------------------------
// Orchestrator side
// ---------------------------------------------------------------------------------------

/// The iceoryx2 resources of `ChainServices`.
pub(super) struct IoxChain<S: Service> {
    // Field order is drop order: ports, then service handles, then the node.
    events: ChainEvents<S>,
    _state: Vec<BlackboardFactory<S, u64>>,
    _node: Node<S>,
}

/// The orchestrator's side of the wake and ready events.
enum ChainEvents<S: Service> {
    /// iceoryx2 event services (socket or semaphore flavour).
    Iox {
        events: EventMechanism,
        // Ports before their services.
        ready_listener: Listener<S>,
        wake_notifiers: Vec<Option<Notifier<S>>>,
        wake: Vec<EventFactory<S>>,
        _ready: EventFactory<S>,
    },
    /// The futex words of `futex`.
    Futex(ChainWakes),
}

/// The iceoryx2 ready service and its listener.
fn create_ready<S: Service>(
    node: &Node<S>,
    events: EventMechanism,
    n_agents: usize,
) -> Result<(EventFactory<S>, Listener<S>), TransportError> {
    let name = names::ready_service(events);
    let ready = node
        .service_builder(&service_name(&name)?)
        .event()
        .max_listeners(1)
        .max_notifiers(n_agents + 1)
        .max_nodes(n_agents + 2)
        .event_id_max_value(n_agents)
        .create()
        .map_err(|e| create_err(&name)(format!("{e:?}")))?;
    let listener =
        ready.listener_builder().create().map_err(|e| port_err("listener", &name, None)(format!("{e:?}")))?;
    Ok((ready, listener))
}

fn create_wake<S: Service>(
    node: &Node<S>,
    events: EventMechanism,
    j: usize,
) -> Result<EventFactory<S>, TransportError> {
    let name = names::wake_service(j, events);
    node.service_builder(&service_name(&name)?)
        .event()
        .max_listeners(limits::WAKE_MAX_LISTENERS)
        .max_notifiers(limits::WAKE_MAX_NOTIFIERS)
        .max_nodes(limits::WAKE_MAX_NODES)
        .event_id_max_value(limits::WAKE_MAX_EVENT_ID)
        .create()
        .map_err(|e| create_err(&name)(format!("{e:?}")))
}

impl<S: Service> IoxChain<S> {
    /// Creates the ready event (the futex segment, or the ready service and its
    /// listener) first, then robot by robot its state service and (iceoryx2 events) wake
    /// service, calling `created(j)` once robots 0..=j have theirs.
    pub(super) fn create(
        domain: &Domain,
        n_agents: usize,
        created: &mut dyn FnMut(usize),
    ) -> Result<Self, TransportError> {
        let node = create_node::<S>(domain, "wc-orchestrator", None)?;
        // The ready listener exists before any robot may notify (a notification to an
        // event with no listener is lost); the futex segment before any robot maps it.
        let mut events = match domain.events {
            EventMechanism::Futex => ChainEvents::Futex(ChainWakes::create(domain, n_agents)?),
            events => {
                let (ready, ready_listener) = create_ready(&node, events, n_agents)?;
                ChainEvents::Iox {
                    events,
                    ready_listener,
                    wake_notifiers: (0..n_agents).map(|_| None).collect(),
                    wake: Vec::with_capacity(n_agents),
                    _ready: ready,
                }
            }
        };
        let mut state = Vec::with_capacity(n_agents);
        for j in 0..n_agents {
            let name = names::state_service(j);
            let nothing = AgentState { step: NO_STEP, ..AgentState::new(0, j as u32, 0, [0.0; 3], [0.0; 3]) };
            let service = node
                .service_builder(&service_name(&name)?)
                .blackboard_creator::<u64>()
                .add::<AgentState>(STATE_KEYS[0], nothing)
                .add::<AgentState>(STATE_KEYS[1], nothing)
                .max_readers(limits::STATE_MAX_READERS)
                .max_nodes(limits::STATE_MAX_NODES)
                .create()
                .map_err(|e| create_err(&name)(format!("{e:?}")))?;
            state.push(service);
            if let ChainEvents::Iox { events, wake, .. } = &mut events {
                wake.push(create_wake(&node, *events, j)?);
            }
            created(j);
        }
        Ok(IoxChain { events, _state: state, _node: node })
    }
}

impl<S: Service> ChainBackend for IoxChain<S> {
    fn notify(&mut self, agent: usize) -> Result<bool, TransportError> {
        let (events, wake, wake_notifiers) = match &mut self.events {
            ChainEvents::Futex(words) => {
                words.wake(agent);
                return Ok(false);
            }
            ChainEvents::Iox { events, wake, wake_notifiers, .. } => (*events, wake, wake_notifiers),
        };
        let fresh = wake_notifiers[agent].is_none();
        if fresh {
            let name = names::wake_service(agent, events);
            let notifier = wake[agent]
                .notifier_builder()
                .default_event_id(WAKE_FROM_ORCHESTRATOR)
                .create()
                .map_err(|e| port_err("notifier", &name, Some(agent))(format!("{e:?}")))?;
            wake_notifiers[agent] = Some(notifier);
        }
        let notifier = wake_notifiers[agent].as_ref().expect("created above");
        notifier.notify().map_err(|e| TransportError::Notify { agent, detail: format!("{e:?}") })?;
        Ok(fresh)
    }

    fn drain_ready(&mut self, timeout: Option<Duration>, mark: &mut dyn FnMut(usize)) -> Result<(), TransportError> {
        let ready_listener = match &mut self.events {
            ChainEvents::Futex(words) => return words.drain_ready(timeout, mark),
            ChainEvents::Iox { ready_listener, .. } => ready_listener,
        };
        let result = match timeout {
            None => ready_listener.try_wait(|activation| mark(activation.id.as_value())),
            Some(t) => ready_listener.timed_wait(|activation| mark(activation.id.as_value()), t),
        };
        result.map(|_| ()).map_err(|e| TransportError::Wait { agent: None, detail: format!("ready listener: {e:?}") })
    }
}

// ---------------------------------------------------------------------------------------
// Robot side
// ---------------------------------------------------------------------------------------

/// One robot's iceoryx2 ports.
pub(super) struct IoxPort<S: Service> {
    // Field order is drop order: entries and ports first, the node last.
    own: [EntryHandleMut<S, u64, AgentState>; 2],
    _writer: Writer<S, u64>,
    links: [Option<Link<S>>; 2],
    events: PortEvents<S>,
    agent: usize,
    _node: Node<S>,
}

/// A robot's side of the wake events.
enum PortEvents<S: Service> {
    /// A listener on its wake service, notifiers on its neighbours'.
    Iox { events: EventMechanism, listener: Listener<S>, notifiers: [Option<Notifier<S>>; 2] },
    /// Its word and its neighbours' in the futex segment.
    Futex(RobotWakes),
}

fn open_state<S: Service>(
    node: &Node<S>,
    of: usize,
    agent: usize,
) -> Result<BlackboardFactory<S, u64>, TransportError> {
    let name = names::state_service(of);
    node.service_builder(&service_name(&name)?)
        .blackboard_opener::<u64>()
        .open()
        .map_err(|e| open_err(&name, agent)(format!("{e:?}")))
}

/// The read side of one neighbour's state service, as a queue of its steps: `receive`
/// hands out each step once, oldest first, from `next` on.
struct Link<S: Service> {
    entries: [EntryHandle<S, u64, AgentState>; 2],
    _reader: Reader<S, u64>,
    /// The next step to hand out.
    next: u64,
}

impl<S: Service> Link<S> {
    fn open(node: &Node<S>, other: usize, agent: usize, next: u64) -> Result<Link<S>, TransportError> {
        let name = names::state_service(other);
        let reader = open_state(node, other, agent)?
            .reader_builder()
            .create()
            .map_err(|e| port_err("reader", &name, Some(agent))(format!("{e:?}")))?;
        let entry = |key: u64| {
            reader.entry::<AgentState>(&key).map_err(|e| port_err("reader entry", &name, Some(agent))(format!("{e:?}")))
        };
        let entries = [entry(STATE_KEYS[0])?, entry(STATE_KEYS[1])?];
        Ok(Link { entries, _reader: reader, next })
    }

    /// The oldest step from `next` on that the entries hold.
    fn peek(&self) -> Option<AgentState> {
        // Lockstep: the entry of `next`'s parity holds `next` or, not yet written, an
        // older step. Else (paced mode, where a neighbour runs ahead) the older of the
        // two new ones.
        let first = *self.entries[(self.next % 2) as usize].get();
        if first.step == self.next {
            return Some(first);
        }
        let fresh = |s: &AgentState| s.step != NO_STEP && s.step >= self.next;
        let second = *self.entries[((self.next + 1) % 2) as usize].get();
        if !fresh(&second) {
            // Only `first` can be new (paced mode: a neighbour ran ahead).
            return fresh(&first).then_some(first);
        }
        // The two reads are not one snapshot: the writer may have written `next` and then
        // `next + 1` between them, and taking `next + 1` would skip a step that is there
        // (a robot that waits for it then times out). The writer writes its steps in
        // order, so once `second` shows a step past `next`, a second read of `next`'s
        // entry sees `next` if it was ever written.
        let first = *self.entries[(self.next % 2) as usize].get();
        [first, second].into_iter().filter(fresh).min_by_key(|s| s.step)
    }

    fn take(&mut self) -> Option<AgentState> {
        let s = self.peek()?;
        self.next = s.step + 1;
        Some(s)
    }
}

fn open_event<S: Service>(node: &Node<S>, name: &str, agent: usize) -> Result<EventFactory<S>, TransportError> {
    node.service_builder(&service_name(name)?).event().open().map_err(|e| open_err(name, agent)(format!("{e:?}")))
}

impl<S: Service> IoxPort<S> {
    pub(super) fn open(domain: &Domain, agent: usize, n_agents: usize) -> Result<Self, TransportError> {
        let events = domain.events;
        let node = create_node::<S>(domain, &format!("wc-agent-{agent}"), Some(agent))?;

        let own_name = names::state_service(agent);
        let writer = open_state(&node, agent, agent)?
            .writer_builder()
            .create()
            .map_err(|e| port_err("writer", &own_name, Some(agent))(format!("{e:?}")))?;
        let entry = |key: u64| {
            writer
                .entry::<AgentState>(&key)
                .map_err(|e| port_err("writer entry", &own_name, Some(agent))(format!("{e:?}")))
        };
        let own = [entry(STATE_KEYS[0])?, entry(STATE_KEYS[1])?];
        let neighbours = [Side::Left, Side::Right].map(|side| neighbour_of(agent, n_agents, side));
        let mut port_events = match events {
            EventMechanism::Futex => PortEvents::Futex(RobotWakes::open(domain, agent, n_agents, neighbours)?),
            events => {
                let own_wake_name = names::wake_service(agent, events);
                let listener = open_event(&node, &own_wake_name, agent)?
                    .listener_builder()
                    .create()
                    .map_err(|e| port_err("listener", &own_wake_name, Some(agent))(format!("{e:?}")))?;
                PortEvents::Iox { events, listener, notifiers: [None, None] }
            }
        };

        let mut links = [None, None];
        for side in [Side::Left, Side::Right] {
            let Some(other) = neighbours[side.index()] else {
                continue;
            };
            links[side.index()] = Some(Link::open(&node, other, agent, 0)?);
            if let PortEvents::Iox { events, notifiers, .. } = &mut port_events {
                notifiers[side.index()] = Some(open_notifier(&node, *events, side, other, agent)?);
            }
        }

        match &port_events {
            PortEvents::Futex(words) => words.report_ready(),
            PortEvents::Iox { events, .. } => report_ready(&node, agent, *events)?,
        }
        // No close-on-exec marking here: a robot never spawns (only the orchestrator does),
        // and the scan of /proc/self/fd was ~5 % of a robot's start-up. A process that
        // opens ports and spawns calls `Domain::close_on_exec`.

        Ok(IoxPort { own, _writer: writer, links, events: port_events, agent, _node: node })
    }
}

/// A notifier on the wake service of `other`, our neighbour on `side`.
fn open_notifier<S: Service>(
    node: &Node<S>,
    events: EventMechanism,
    side: Side,
    other: usize,
    agent: usize,
) -> Result<Notifier<S>, TransportError> {
    // The neighbour learns from the id which side woke it: we are its right neighbour if
    // it is our left one.
    let id = match side {
        Side::Left => WAKE_FROM_RIGHT,
        Side::Right => WAKE_FROM_LEFT,
    };
    let wake_name = names::wake_service(other, events);
    open_event(node, &wake_name, agent)?
        .notifier_builder()
        .default_event_id(id)
        .create()
        .map_err(|e| port_err("notifier", &wake_name, Some(agent))(format!("{e:?}")))
}

/// Tells the orchestrator that `agent`'s ports exist. The service handle and notifier are
/// dropped right away: a robot keeps no resources for this one-off report.
fn report_ready<S: Service>(node: &Node<S>, agent: usize, events: EventMechanism) -> Result<(), TransportError> {
    let name = names::ready_service(events);
    let notifier = open_event(node, &name, agent)?
        .notifier_builder()
        .create()
        .map_err(|e| port_err("notifier", &name, Some(agent))(format!("{e:?}")))?;
    notifier
        .notify_with_custom_event_id(EventId::new(agent))
        .map_err(|e| TransportError::Notify { agent, detail: format!("ready report: {e:?}") })?;
    Ok(())
}

impl<S: Service> PortBackend for IoxPort<S> {
    fn has_neighbour(&self, side: Side) -> bool {
        self.links[side.index()].is_some()
    }

    fn send(&mut self, state: &AgentState) {
        self.own[(state.step % 2) as usize].update_with_copy(*state);
    }

    fn notify_neighbours(&mut self) -> Result<(), String> {
        for side in [Side::Left, Side::Right] {
            self.notify_side(side)?;
        }
        Ok(())
    }

    fn rebind(&mut self, side: Side, other: usize, from_step: u64) -> Result<(), TransportError> {
        let agent = self.agent;
        let link = Link::open(&self._node, other, agent, from_step)?;
        match &mut self.events {
            PortEvents::Futex(words) => words.rebind(side.index(), other),
            PortEvents::Iox { events, notifiers, .. } => {
                notifiers[side.index()] = Some(open_notifier(&self._node, *events, side, other, agent)?);
            }
        }
        self.links[side.index()] = Some(link);
        Ok(())
    }

    fn has_samples(&self, side: Side) -> bool {
        self.links[side.index()].as_ref().is_some_and(|l| l.peek().is_some())
    }

    fn notify_side(&mut self, side: Side) -> Result<(), String> {
        match &self.events {
            PortEvents::Futex(words) => {
                words.wake_side(side.index());
                Ok(())
            }
            PortEvents::Iox { notifiers, .. } => match &notifiers[side.index()] {
                Some(n) => n.notify().map(|_| ()).map_err(|e| format!("{e:?}")),
                None => Ok(()),
            },
        }
    }

    fn receive(&mut self, side: Side) -> Result<Option<AgentState>, String> {
        Ok(self.links[side.index()].as_mut().and_then(Link::take))
    }

    fn timed_wait(&mut self, timeout: Duration) -> Result<Waited, WaitError> {
        let listener = match &mut self.events {
            PortEvents::Futex(words) => return words.timed_wait(timeout),
            PortEvents::Iox { listener, .. } => listener,
        };
        // iceoryx2's listener returns zero events both when the time ran out and when it
        // returned early; the clock tells the two apart.
        let started = std::time::Instant::now();
        let mut woken = false;
        let n = listener.timed_wait(|_| woken = true, timeout).map_err(wait_error)?;
        Ok(if woken || n > 0 {
            Waited::Woken
        } else if started.elapsed() >= timeout {
            Waited::TimedOut
        } else {
            Waited::Early
        })
    }

    fn try_wait(&mut self) -> Result<bool, WaitError> {
        let listener = match &mut self.events {
            PortEvents::Futex(words) => return Ok(words.try_wait()),
            PortEvents::Iox { listener, .. } => listener,
        };
        let mut woken = false;
        let n = listener.try_wait(|_| woken = true).map_err(wait_error)?;
        Ok(woken || n > 0)
    }
}
