//! The transport's error type.

use super::Side;

/// What failed in the transport, with the robot index where one is involved.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The run tag cannot name a domain.
    #[error("invalid run tag {tag:?}: {reason}")]
    InvalidTag {
        /// The rejected tag.
        tag: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// The environment names an event mechanism that does not exist.
    #[error("{var}={value:?}: not an event mechanism (futex, semaphore or socket)")]
    UnknownEvents {
        /// The variable ([`super::EventMechanism::ENV`]).
        var: &'static str,
        /// Its value.
        value: String,
    },
    /// An agent index outside the chain.
    #[error("agent {agent} does not exist in a chain of {n_agents}")]
    NoSuchAgent {
        /// The index.
        agent: usize,
        /// The chain length.
        n_agents: usize,
    },
    /// The iceoryx2 node of a process could not be created.
    #[error("creating the iceoryx2 node{} failed: {detail}", agent_suffix(*.agent))]
    NodeCreation {
        /// The robot, or `None` for the orchestrator.
        agent: Option<usize>,
        /// iceoryx2's error.
        detail: String,
    },
    /// The orchestrator could not create a service.
    #[error("creating service {service} failed: {detail}")]
    CreateService {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A robot could not open a service (it must have been created by `ChainServices`).
    #[error("agent {agent}: opening service {service} failed: {detail}")]
    OpenService {
        /// The service name.
        service: String,
        /// The robot that tried.
        agent: usize,
        /// iceoryx2's error, e.g. `DoesNotExist`, `IncompatibleTypes`.
        detail: String,
    },
    /// A port (publisher, subscriber, listener, notifier) could not be created.
    #[error("creating {port} on {service}{} failed: {detail}", agent_suffix(*.agent))]
    CreatePort {
        /// Which kind of port.
        port: &'static str,
        /// The service name.
        service: String,
        /// The robot, or `None` for the orchestrator.
        agent: Option<usize>,
        /// iceoryx2's error.
        detail: String,
    },
    /// The process ran out of file descriptors while creating `what`.
    #[error("out of file descriptors ({open} open, limit {limit}) while {what}")]
    FdLimit {
        /// What was being created (the original error, rendered).
        what: String,
        /// Open descriptors at the time of failure.
        open: u64,
        /// The soft `RLIMIT_NOFILE`.
        limit: u64,
    },
    /// `/dev/shm` is (nearly) full.
    #[error("shared memory /dev/shm is full ({free_bytes} bytes free) while {what}")]
    ShmFull {
        /// What was being created (the original error, rendered).
        what: String,
        /// Free bytes in /dev/shm.
        free_bytes: u64,
    },
    /// Receiving from a neighbour failed.
    #[error("agent {agent}: receiving from the {side:?} neighbour failed: {detail}")]
    Receive {
        /// The receiving robot.
        agent: usize,
        /// Which neighbour.
        side: Side,
        /// iceoryx2's error.
        detail: String,
    },
    /// Sending a wake notification failed.
    #[error("agent {agent}: wake notification failed: {detail}")]
    Notify {
        /// The robot that notified, or (from the orchestrator) the robot to be woken.
        agent: usize,
        /// iceoryx2's error.
        detail: String,
    },
    /// Waiting on a listener failed (e.g. interrupted by a signal).
    #[error("waiting{} failed: {detail}", agent_suffix(*.agent))]
    Wait {
        /// The waiting robot, or `None` for the orchestrator.
        agent: Option<usize>,
        /// iceoryx2's error; `InterruptSignal` when a signal arrived.
        detail: String,
    },
    /// A signal interrupted a robot's wait (EINTR); check termination flags, then retry.
    #[error("agent {agent}: wait interrupted by a signal")]
    Interrupted {
        /// The waiting robot.
        agent: usize,
    },
    /// Not every robot reported ready in time.
    #[error("{} of {n_agents} agents did not report ready: {}", missing.len(), list(missing))]
    NotReady {
        /// The robots that did not report.
        missing: Vec<usize>,
        /// The chain length.
        n_agents: usize,
    },
    /// Cleaning up a domain failed.
    #[error("cleaning up domain {domain} failed: {detail}")]
    Cleanup {
        /// The domain's tag.
        domain: String,
        /// What failed.
        detail: String,
    },
}

fn agent_suffix(agent: Option<usize>) -> String {
    match agent {
        Some(a) => format!(" (agent {a})"),
        None => " (orchestrator)".to_owned(),
    }
}

fn list(agents: &[usize]) -> String {
    const SHOWN: usize = 20;
    let mut s: Vec<String> = agents.iter().take(SHOWN).map(|a| a.to_string()).collect();
    if agents.len() > SHOWN {
        s.push("...".to_owned());
    }
    s.join(", ")
}
