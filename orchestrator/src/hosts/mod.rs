//! Chains across hosts: the zenoh side of the runtime.
//!
//! A chain can be cut into contiguous slices, one per host. Inside a slice nothing changes
//! (robots are processes, neighbours talk over iceoryx2, the host's own run board holds the
//! slice); only the two robots at each cut talk across hosts, through a per-host relay
//! over zenoh. zenoh lives in the orchestrator and host-daemon processes only: the robot
//! binaries never link it.
//!
//! - [`session`]: the one zenoh session of a process (peer mode, explicit endpoints, no
//!   scouting unless a `--zenoh-config` file says otherwise).
//! - [`keys`]: every key expression, each naming the run and the host or link.
//! - [`tls`]: mutual TLS (a key bundle per process) and a host's access control; plain
//!   TCP only on loopback unless opted out.
//! - [`pki`]: `wavechain keys`: the deployment's CA and one certificate per identity.
//! - [`protocol`]: the orchestrator <-> host-daemon messages (serde_json), their size
//!   limits, and the build and plan fingerprints both sides compare.
//! - [`files`]: the files a scenario names, sent as values (a host never opens a path it
//!   was sent).
//! - [`control`]: request/reply over a zenoh queryable (host side) and `get` (orchestrator
//!   side), every call bounded by a deadline.
//! - [`alive`]: liveliness tokens and watches: a lost host (or orchestrator) is seen as
//!   the disappearance of its token.
//! - [`link`]: `AgentState` across a cut, as fixed 72-byte little-endian samples on
//!   `express` publications, validated on receipt; and the cut's loss and bridge notices.
//! - [`relay`]: one thread per cut in the host daemon, playing the remote robot on the
//!   host's iceoryx2 domain; it carries a loss at the cut to the other host.
//! - [`slice`], [`daemon`]: a host's run of its slice, and `wavechain host`.
//! - [`run`]: the orchestrator's run across hosts (budget, release, status, collection
//!   during the run, a lost host held as a block or aborting, the one recording).
//! - [`latency`]: the cut's per-step wait, kept in a bounded reservoir by each relay and
//!   reported in `summary.json`'s `hosts[i].links`.
//! - [`legs`]: re-formations across hosts, the orchestrator's side: pause every slice at
//!   a hand-over, gather the chain's states, re-plan, have the leaders' hosts rewrite
//!   their replay, go on.
//! - [`across`]: a run across hosts from assigning the slices to its run directory
//!   (`run --hosts`, `experiment`).
//! - [`ping`]: the link's round trip next to a raw TCP ping-pong (`wavechain bench --link`).

pub mod across;
pub mod alive;
pub mod assign;
pub mod control;
pub mod daemon;
pub mod files;
pub mod keys;
pub mod latency;
mod legs;
pub mod link;
pub mod ping;
pub mod pki;
pub mod protocol;
pub mod relay;
pub mod run;
pub mod session;
pub mod slice;
pub mod tls;

/// What can go wrong on the zenoh side; each names the endpoint, host or key involved.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    #[error("endpoint `{endpoint}`: {reason}")]
    BadEndpoint { endpoint: String, reason: String },
    #[error("zenoh config file {path}: {reason}")]
    BadConfigFile { path: String, reason: String },
    #[error("keys {path}: {reason}")]
    Keys { path: String, reason: String },
    #[error("host name `{name}`: {reason}")]
    BadName { name: String, reason: String },
    #[error("opening the zenoh session (listen {listen:?}, connect {connect:?}): {reason}")]
    Open { listen: Vec<String>, connect: Vec<String>, reason: String },
    #[error("zenoh: {what}: {reason}")]
    Zenoh { what: String, reason: String },
    #[error("host {host}: no reply within {secs} s to `{request}`")]
    NoReply { host: String, request: String, secs: f64 },
    #[error("host {host}: {reason}")]
    Refused { host: String, reason: String },
    #[error("host {host}: a {kind} of {bytes} bytes, more than the limit of {limit} bytes")]
    TooLarge { host: String, kind: &'static str, bytes: usize, limit: usize },
    #[error("host {host}: malformed message: {reason}")]
    Malformed { host: String, reason: String },
    #[error("{0}")]
    Discovery(String),
}

impl HostError {
    pub(crate) fn zenoh(what: impl Into<String>, e: impl std::fmt::Display) -> HostError {
        HostError::Zenoh { what: what.into(), reason: e.to_string() }
    }
}

/// How a chain across hosts ended early.
#[derive(Debug, thiserror::Error)]
pub enum RunAcrossError {
    /// A host's slice failed (a robot died or hung, a link broke): the run is aborted.
    #[error("host {host} ({slice}) failed: {reason}")]
    HostFailed { host: String, slice: String, reason: String },
    /// A host vanished (its liveliness token is gone: the daemon died or lost its network)
    /// or stopped answering mid-run (its token can outlive it for a while when zenoh
    /// learnt it over more than one peer).
    #[error("host {host} ({slice}) was lost at step {step}: {why}")]
    HostLost { host: String, slice: String, step: u64, why: &'static str },
    /// No host made progress for the step deadline.
    #[error("the chain is hung: host {host} ({slice}) made no progress past step {step} for {secs:.1} s")]
    Hung { host: String, slice: String, step: u64, secs: f64 },
    #[error("interrupted by signal {signal} at step {step}")]
    Interrupted { signal: i32, step: u64 },
    #[error(transparent)]
    Control(#[from] HostError),
    /// A re-formation's plan could not be made from the chain's state.
    #[error(transparent)]
    Replan(#[from] crate::runtime::RuntimeError),
}

impl RunAcrossError {
    /// Whether the run was aborted by what happened on a host (exit code 3).
    pub fn is_host_failure(&self) -> bool {
        matches!(
            self,
            RunAcrossError::HostFailed { .. } | RunAcrossError::HostLost { .. } | RunAcrossError::Hung { .. }
        )
    }
}
