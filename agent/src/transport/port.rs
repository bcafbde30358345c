//! A robot's side of the transport: its [`Port`], the writer of its state, the readers of
//! both neighbours' and its wake events.

use std::time::{Duration, Instant};

use super::iox::{IoxPort, PortBackend};
use super::semaphore::SemaphoreService;
use super::wait::{WaitError, Waited};
use super::{Domain, EventMechanism, Side, Svc, TransportError};
use crate::message::AgentState;

/// Counters a [`Port`] keeps; cheap, for the robot's own accounting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PortStats {
    /// Samples published.
    pub published: u64,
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
    stats: PortStats,
    backend: Box<dyn PortBackend>,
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
        let backend: Box<dyn PortBackend> = match domain.events {
            EventMechanism::UnixDatagram | EventMechanism::Futex => {
                Box::new(IoxPort::<Svc>::open(domain, agent, n_agents)?)
            }
            EventMechanism::Semaphore => Box::new(IoxPort::<SemaphoreService>::open(domain, agent, n_agents)?),
        };
        Ok(Port { agent, n_agents, stats: PortStats::default(), backend })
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
        self.backend.has_neighbour(side)
    }

    /// The counters of this port.
    pub fn stats(&self) -> PortStats {
        self.stats
    }

    /// Publishes this robot's state, then wakes both neighbours.
    ///
    /// The state goes into the entry of its step's parity (see `iox::STATE_KEYS`):
    /// neighbours read it whenever they look, also after this robot exited. A neighbour
    /// that fell two steps behind would miss a step, which lockstep rules out.
    pub fn publish(&mut self, state: &AgentState) -> Result<(), TransportError> {
        self.publish_quiet(state)?;
        self.backend.notify_neighbours().map_err(|detail| TransportError::Notify { agent: self.agent, detail })
    }

    /// Publishes this robot's state without waking anyone: the caller decides which
    /// neighbour needs a wake (see `agent::process`: a neighbour is woken only when this
    /// sample completes what it is waiting for).
    pub fn publish_quiet(&mut self, state: &AgentState) -> Result<(), TransportError> {
        self.backend.send(state);
        self.stats.published += 1;
        Ok(())
    }

    /// Whether the neighbour on `side` has unread samples (no syscall).
    pub fn has_pending(&self, side: Side) -> bool {
        self.backend.has_samples(side)
    }

    /// Re-point this robot's `side` ports (reader and notifier) at robot `other`: the
    /// `bridge` loss policy links the two robots around a lost one. `other`'s steps from
    /// `from_step` on are received (the step the two re-synchronise at).
    pub fn rebind(&mut self, side: Side, other: usize, from_step: u64) -> Result<(), TransportError> {
        if other >= self.n_agents {
            return Err(TransportError::NoSuchAgent { agent: other, n_agents: self.n_agents });
        }
        self.backend.rebind(side, other, from_step)
    }

    /// Wakes the neighbour on `side` (no-op if there is none).
    pub fn wake(&mut self, side: Side) -> Result<(), TransportError> {
        self.backend.notify_side(side).map_err(|detail| TransportError::Notify { agent: self.agent, detail })
    }

    /// The oldest unread step from the neighbour on `side` (each step once, in order, of
    /// the last two it wrote); `Ok(None)` if there is none or the robot has no neighbour
    /// there. Samples are copied out; nothing is borrowed.
    pub fn receive(&mut self, side: Side) -> Result<Option<AgentState>, TransportError> {
        let r =
            self.backend.receive(side).map_err(|detail| TransportError::Receive { agent: self.agent, side, detail })?;
        if r.is_some() {
            self.stats.received += 1;
        }
        Ok(r)
    }

    /// Blocks on this robot's wake event until it is notified (`Ok(true)`) or `timeout`
    /// passes (`Ok(false)`). Returns at once if a notification is already pending, and
    /// consumes every pending notification, so one wait absorbs any number of notifies.
    ///
    /// The underlying wait can return early without a wake (iceoryx2's listener with zero
    /// events, when an earlier wait drained the notification's bits; a spurious futex
    /// return); such a return is not a wake, and the wait continues until a real
    /// notification or the deadline. A signal delivered to the process (with a handler
    /// installed) ends the wait with [`TransportError::Interrupted`], so the caller can
    /// check its termination flag.
    ///
    /// The clock is read only after an early return (a robot waits about every other
    /// step, and after a context switch the read cost several percent of its CPU at
    /// N = 1000): the deadline is then taken from that moment, so a wait that returned
    /// early lasts at most twice `timeout` in all.
    pub fn wait(&mut self, timeout: Duration) -> Result<bool, TransportError> {
        let mut deadline: Option<Instant> = None;
        let mut remaining = timeout;
        loop {
            match self.backend.timed_wait(remaining).map_err(|e| self.wait_error(e))? {
                Waited::Woken => {
                    self.stats.wakes += 1;
                    return Ok(true);
                }
                Waited::TimedOut => {
                    self.stats.timeouts += 1;
                    return Ok(false);
                }
                Waited::Early => {}
            }
            let now = Instant::now();
            let until = *deadline.get_or_insert(now + timeout);
            if now >= until {
                self.stats.timeouts += 1;
                return Ok(false);
            }
            self.stats.empty_wakes += 1;
            remaining = until - now;
        }
    }

    /// Consumes pending notifications without blocking; true if there were any.
    pub fn try_wait(&mut self) -> Result<bool, TransportError> {
        self.backend.try_wait().map_err(|e| self.wait_error(e))
    }

    fn wait_error(&self, e: WaitError) -> TransportError {
        match e {
            WaitError::Interrupted => TransportError::Interrupted { agent: self.agent },
            WaitError::Other(detail) => TransportError::Wait { agent: Some(self.agent), detail },
        }
    }
}
