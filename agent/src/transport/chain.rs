//! The orchestrator's side of a run's transport: [`ChainServices`], every service of the
//! run, created before any robot opens a port and removed when it drops.

use std::ops::Range;
use std::time::{Duration, Instant};

use super::cleanup::{cleanup_dead_nodes, remove_domain_if_unused};
use super::iox::{ChainBackend, IoxChain};
use super::semaphore::SemaphoreService;
use super::{fs, Domain, EventMechanism, Svc, TransportError};

/// Every service of a run, created by the orchestrator before any robot opens a port (the
/// runtime spawns the robots first and releases each once its services exist, see
/// [`ChainServices::create_with`]), and kept alive until this value is dropped. When it
/// drops (and every robot has dropped its [`Port`] or died and been cleaned up), iceoryx2
/// removes all files of the services.
pub struct ChainServices {
    n_agents: usize,
    /// Descriptors marked close-on-exec so far (diagnostics).
    cloexec_marked: usize,
    ready_seen: Vec<bool>,
    ready_count: usize,
    /// `None` only while dropping.
    backend: Option<Box<dyn ChainBackend>>,
    domain: Domain,
}

impl core::fmt::Debug for ChainServices {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ChainServices")
            .field("domain", &self.domain.tag)
            .field("events", &self.domain.events)
            .field("n_agents", &self.n_agents)
            .field("ready", &self.ready_count)
            .field("cloexec_marked", &self.cloexec_marked)
            .finish()
    }
}

impl ChainServices {
    /// Creates the state and wake services of `n_agents` robots and the ready service.
    /// Fails if any of them already exists (a domain belongs to one run).
    ///
    /// Also raises this process's soft file-descriptor limit to the hard limit (the
    /// orchestrator holds about 6 descriptors per robot) and marks every descriptor of
    /// the domain close-on-exec, so that processes spawned afterwards do not inherit
    /// them (they still copy the descriptor table and close it at exec: spawn before).
    pub fn create(domain: &Domain, n_agents: usize) -> Result<Self, TransportError> {
        Self::create_with(domain, n_agents, &mut |_| {})
    }

    /// [`ChainServices::create`], calling `created(j)` as soon as the ready service and
    /// the state and wake services of robots `0..=j` exist (in order of j), so that a
    /// caller that spawned the robots first can let each one open its ports at once.
    pub fn create_with(
        domain: &Domain,
        n_agents: usize,
        created: &mut dyn FnMut(usize),
    ) -> Result<Self, TransportError> {
        if n_agents == 0 {
            return Err(TransportError::NoSuchAgent { agent: 0, n_agents });
        }
        fs::raise_fd_limit();
        let backend: Result<Box<dyn ChainBackend>, TransportError> = match domain.events {
            EventMechanism::UnixDatagram | EventMechanism::Futex => {
                IoxChain::<Svc>::create(domain, n_agents, created).map(|c| Box::new(c) as _)
            }
            EventMechanism::Semaphore => {
                IoxChain::<SemaphoreService>::create(domain, n_agents, created).map(|c| Box::new(c) as _)
            }
        };
        match backend {
            Ok(backend) => Ok(ChainServices {
                cloexec_marked: fs::set_cloexec_on_domain_fds(&domain.prefix),
                n_agents,
                ready_seen: vec![false; n_agents],
                ready_count: 0,
                backend: Some(backend),
                domain: domain.clone(),
            }),
            Err(e) => {
                // whatever was created is gone again; drop the domain's last file too
                remove_domain_if_unused(domain);
                Err(e)
            }
        }
    }

    fn backend(&mut self) -> &mut dyn ChainBackend {
        self.backend.as_deref_mut().expect("ChainServices is alive")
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
            return Err(TransportError::NoSuchAgent { agent, n_agents: self.n_agents });
        }
        if self.backend().notify(agent)? {
            // a new notifier's socket to the robot's listener exists only after a notify
            self.cloexec_marked += fs::set_cloexec_on_domain_fds(&self.domain.prefix);
        }
        Ok(())
    }

    /// Blocks until every robot has opened its [`Port`] (each reports once, from
    /// [`Port::open`]), or fails with [`TransportError::NotReady`] naming the missing
    /// robots when `timeout` expires. Returns at once if all have reported already.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<(), TransportError> {
        self.wait_ready_among(0..self.n_agents, timeout)
    }

    /// [`ChainServices::wait_ready`] for the robots `agents` only: a host of a chain
    /// across hosts runs a slice of the chain, and only that slice reports to it.
    pub fn wait_ready_among(&mut self, agents: Range<usize>, timeout: Duration) -> Result<(), TransportError> {
        let deadline = Instant::now() + timeout;
        let agents = agents.start.min(self.n_agents)..agents.end.min(self.n_agents);
        loop {
            self.drain_ready(None)?;
            if self.ready_seen[agents.clone()].iter().all(|s| *s) {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                let missing = agents.clone().filter(|&j| !self.ready_seen[j]).collect();
                return Err(TransportError::NotReady { missing, n_agents: agents.len() });
            }
            self.drain_ready(Some(deadline - now))?;
        }
    }

    /// Robots that have opened their [`Port`] so far (non-blocking).
    pub fn ready_agents(&mut self) -> Result<usize, TransportError> {
        self.drain_ready(None)?;
        Ok(self.ready_count)
    }

    /// Robots that have not reported ready yet, as of the last drain.
    pub fn missing_agents(&self) -> Vec<usize> {
        (0..self.n_agents).filter(|&j| !self.ready_seen[j]).collect()
    }

    fn drain_ready(&mut self, timeout: Option<Duration>) -> Result<(), TransportError> {
        let seen = &mut self.ready_seen;
        let count = &mut self.ready_count;
        let mut mark = |id: usize| {
            if let Some(s) = seen.get_mut(id) {
                if !*s {
                    *s = true;
                    *count += 1;
                }
            }
        };
        self.backend.as_deref_mut().expect("ChainServices is alive").drain_ready(timeout, &mut mark)
    }

    /// Removes what dead processes of this domain left (see [`cleanup_dead_nodes`]).
    pub fn cleanup_dead_nodes(&self) -> Result<usize, TransportError> {
        cleanup_dead_nodes(&self.domain)
    }
}

impl Drop for ChainServices {
    /// Cleans up dead robots' nodes (a killed robot still counts as a user of its services
    /// until then), drops every service handle (iceoryx2 removes a service with its last
    /// user) and, if no process of the domain is left, the domain's last file.
    fn drop(&mut self) {
        let _ = cleanup_dead_nodes(&self.domain);
        drop(self.backend.take());
        remove_domain_if_unused(&self.domain);
    }
}
