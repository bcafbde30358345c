//! The orchestrator's side of a run across hosts, up to the point where robots would
//! start: reach every host, check its build, cut the chain into slices, check that the
//! hosts of neighbouring slices are connected to each other, and assign each its slice
//! (each host plans by itself and must arrive at the orchestrator's plan fingerprint).
//! Every failure here is bad input, reported before any robot exists.

use std::net::TcpStream;
use std::time::Duration;

use zenoh::{Session, Wait};

use super::control::{discover, Client};
use super::protocol::{
    build_fingerprint, check_slices, plan_fingerprint, split_by_weight, Assignment, HostHello, Reply, Request, Slice,
};
use super::session::SessionSpec;
use super::tls::{check_endpoint, check_transport, Identity};
use super::{alive, keys, HostError};
use crate::setup::Setup;

/// How long a host may take to answer during start-up.
pub const CONTROL_TIMEOUT: Duration = Duration::from_secs(10);

/// A chain across hosts: the flags that override the scenario's `[hosts]` table.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct HostsArgs {
    /// Run the chain across hosts: each host's endpoint (tls/ADDR:PORT of a running
    /// `wavechain host`, with --keys; tcp/ on loopback), in chain order (overrides `hosts.endpoints`). For `bench`: a
    /// COUNT of host daemons the bench starts itself on 127.0.0.1 (`bench --hosts 2`).
    #[arg(long, value_delimiter = ',', value_name = "ENDPOINT,...")]
    pub hosts: Vec<String>,
    /// Slice sizes, one per host, adding up to the chain length [default: equal slices].
    #[arg(long, value_delimiter = ',', value_name = "N,...")]
    pub slices: Option<Vec<usize>>,
    /// Slice weights, one per host (sizes proportional to them).
    #[arg(long, value_delimiter = ',', value_name = "W,...")]
    pub slice_weights: Option<Vec<f64>>,
    /// A zenoh configuration file (JSON5) for the orchestrator's session, passed as is.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<std::path::PathBuf>,
    /// The orchestrator's key bundle (DIR/orchestrator made by `wavechain keys init`):
    /// mutual TLS to `tls/` hosts signed by the same CA (overrides `hosts.keys`).
    #[arg(long, value_name = "DIR")]
    pub keys: Option<std::path::PathBuf>,
    /// INSECURE: allow plain TCP to non-loopback hosts; anyone on the path can then read
    /// and forge the run's traffic.
    #[arg(long)]
    pub insecure_plain_tcp: bool,
}

impl HostsArgs {
    /// The hosts of a run: the scenario's `[hosts]` table, each key overridden by its flag
    /// when given (slice sizes and weights together: either flag replaces both keys).
    /// `None`: the chain runs on this host.
    pub fn request(&self, spec: &wavechain_config::HostsSpec) -> Option<HostsRequest> {
        let endpoints = if self.hosts.is_empty() { spec.endpoints.clone() } else { self.hosts.clone() };
        if endpoints.is_empty() {
            return None;
        }
        let (sizes, weights) = if self.slices.is_some() || self.slice_weights.is_some() {
            (self.slices.clone(), self.slice_weights.clone())
        } else {
            (spec.slices.clone(), spec.slice_weights.clone())
        };
        Some(HostsRequest {
            endpoints,
            sizes,
            weights,
            zenoh_config: self.zenoh_config.clone().or_else(|| spec.zenoh_config.clone()),
            keys: self.keys.clone().or_else(|| spec.keys.clone()),
            insecure_plain_tcp: self.insecure_plain_tcp,
        })
    }
}

/// The hosts of a run, as the user named them.
#[derive(Debug, Clone, Default)]
pub struct HostsRequest {
    /// Each host's endpoint (`tcp/ADDR:PORT`), in chain order.
    pub endpoints: Vec<String>,
    /// Slice sizes (must add up to N) or weights, one per host; `None`: equal weights.
    pub sizes: Option<Vec<usize>>,
    pub weights: Option<Vec<f64>>,
    /// A zenoh configuration file for the orchestrator's own session.
    pub zenoh_config: Option<std::path::PathBuf>,
    /// The orchestrator's key bundle (mutual TLS).
    pub keys: Option<std::path::PathBuf>,
    /// Plain TCP to non-loopback hosts allowed.
    pub insecure_plain_tcp: bool,
}

/// One host of a run, checked and assigned.
#[derive(Debug, Clone)]
pub struct AssignedHost {
    pub endpoint: String,
    pub hello: HostHello,
    pub slice: Slice,
    pub client: Client,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Client({})", self.host())
    }
}

/// The hosts of a run, all assigned.
pub struct Assigned {
    pub session: Session,
    pub run: String,
    pub hosts: Vec<AssignedHost>,
    /// `wc/run/<run>/alive`, for as long as this orchestrator runs the run: a host whose
    /// orchestrator vanishes (SIGKILL, a lost network) stops its slice on its own.
    _token: zenoh::liveliness::LivelinessToken,
}

/// The slices for `n` robots on these hosts.
pub fn slices_for(req: &HostsRequest, n: usize) -> Result<Vec<Slice>, HostError> {
    let k = req.endpoints.len();
    let slices = match (&req.sizes, &req.weights) {
        (Some(_), Some(_)) => return Err(HostError::Discovery("give slice sizes or weights, not both".into())),
        (Some(sizes), None) => {
            if sizes.len() != k {
                return Err(HostError::Discovery(format!("{} slice sizes for {k} hosts", sizes.len())));
            }
            super::protocol::slices_of_sizes(sizes)
        }
        (None, weights) => {
            let w = weights.clone().unwrap_or_else(|| vec![1.0; k]);
            if w.len() != k {
                return Err(HostError::Discovery(format!("{} slice weights for {k} hosts", w.len())));
            }
            split_by_weight(n, &w).map_err(HostError::Discovery)?
        }
    };
    check_slices(&slices, n).map_err(|e| HostError::Discovery(format!("slices: {e}")))?;
    Ok(slices)
}

/// Whether `hello` is the host listening at `endpoint` (as named, or on any address at
/// that port).
fn answers_at(hello: &HostHello, endpoint: &str) -> bool {
    let port = |e: &str| e.rsplit_once(':').map(|(_, p)| p.to_string());
    hello.listen.iter().any(|l| {
        l == endpoint
            || ((l.contains("0.0.0.0") || l.contains("[::]")) && port(l).is_some() && port(l) == port(endpoint))
    })
}

/// Reaches, checks and assigns every host. Nothing is started on any host yet.
pub fn assign(setup: &Setup, req: &HostsRequest, run: &str) -> Result<Assigned, HostError> {
    if req.endpoints.is_empty() {
        return Err(HostError::Discovery("--hosts names no host".into()));
    }
    for (i, e) in req.endpoints.iter().enumerate() {
        if req.endpoints[..i].contains(e) {
            return Err(HostError::Discovery(format!("host {e} is named twice")));
        }
    }
    let slices = slices_for(req, setup.n_agents)?;
    let keys = req.keys.as_deref().map(Identity::load).transpose()?;
    if let Some(id) = keys.as_ref().filter(|id| !id.is_orchestrator()) {
        return Err(HostError::Keys {
            path: id.key.display().to_string(),
            reason: format!("`{}` is not the orchestrator's identity (give DIR/orchestrator)", id.name),
        });
    }
    // Refused before anything is dialled: plain TCP beyond loopback, tls/ without keys.
    check_transport(&req.endpoints, keys.as_ref(), req.insecure_plain_tcp || req.zenoh_config.is_some(), "--hosts")?;
    // A plain TCP connect names the unreachable host precisely (zenoh's own error lists
    // all endpoints at once).
    for e in &req.endpoints {
        let addr = check_endpoint(e)?;
        TcpStream::connect_timeout(&addr, Duration::from_secs(5)).map_err(|err| HostError::BadEndpoint {
            endpoint: e.clone(),
            reason: format!("unreachable ({err}): is `wavechain host --listen {e}` running there?"),
        })?;
    }
    let spec = SessionSpec {
        listen: vec![],
        connect: req.endpoints.clone(),
        config_file: req.zenoh_config.clone(),
        connect_deadline: Some(CONTROL_TIMEOUT),
        keys,
        host_acl: false,
        insecure_plain_tcp: req.insecure_plain_tcp,
    };
    let session = spec.open()?;
    // Declared before any host is assigned: a host checks that it sees it before it
    // starts a robot, and stops its slice when it vanishes.
    let token = alive::declare(&session, &keys::run_alive(run))?;
    let answers = discover(&session, req.endpoints.len(), CONTROL_TIMEOUT)?;
    let mut hellos = Vec::new();
    for a in answers {
        hellos.push(a.map_err(|e| match e {
            HostError::Refused { host, reason } => HostError::Refused { host, reason: format!("refused: {reason}") },
            e => e,
        })?);
    }
    let mut hosts = Vec::new();
    for (endpoint, slice) in req.endpoints.iter().zip(&slices) {
        let hello = hellos.iter().find(|h| answers_at(h, endpoint)).cloned().ok_or_else(|| {
            HostError::Discovery(format!(
                "no wavechain host of this build answered at {endpoint} (something listens there; hosts that answered: {})",
                hellos.iter().map(|h| h.name.as_str()).collect::<Vec<_>>().join(", ")
            ))
        })?;
        if let Some(other) = &hello.busy_with {
            return Err(HostError::Refused { host: hello.name.clone(), reason: format!("busy with run {other}") });
        }
        let client = Client::new(&session, &hello.name)?;
        hosts.push(AssignedHost { endpoint: endpoint.clone(), hello, slice: *slice, client });
    }
    for pair in hosts.windows(2) {
        let (a, b) = (&pair[0].hello, &pair[1].hello);
        if !(a.peers.contains(&b.zid) || b.peers.contains(&a.zid)) {
            return Err(HostError::Discovery(format!(
                "hosts {} ({}) and {} ({}) run neighbouring slices but are not connected to each other: start one with --connect to the other (e.g. `wavechain host --listen {} --connect {}`)",
                a.name, pair[0].slice, b.name, pair[1].slice, pair[1].endpoint, pair[0].endpoint
            )));
        }
    }
    let fingerprint = plan_fingerprint(setup);
    // Every file the scenario names goes as its values: no host opens a path.
    let (wire, files) = super::files::detach(&setup.scenario);
    let scenario = serde_json::to_value(&wire).map_err(|e| HostError::zenoh("scenario to JSON", e))?;
    // A host starts its slice's robots when assigned: give it the scenario's start-up
    // deadline, and stop the hosts already assigned if a later one fails.
    let startup = Duration::from_secs_f64(setup.scenario.runtime.startup_deadline_secs) + CONTROL_TIMEOUT;
    let stop = |done: &[AssignedHost]| {
        for h in done {
            let _ = h.client.call(&Request::Stop { run: run.to_string() }, Duration::from_secs(20));
        }
    };
    for (i, h) in hosts.iter().enumerate() {
        let assignment = Assignment {
            run: run.to_string(),
            build: build_fingerprint(),
            scenario: scenario.clone(),
            files: files.clone(),
            plan_fingerprint: fingerprint.clone(),
            slice: h.slice,
            left_host: i.checked_sub(1).map(|l| hosts[l].hello.name.clone()),
            right_host: hosts.get(i + 1).map(|r| r.hello.name.clone()),
        };
        match h.client.call(&Request::Assign(Box::new(assignment)), startup) {
            Ok(Reply::Ready { plan_fingerprint, .. }) if plan_fingerprint == fingerprint => {}
            Ok(other) => {
                stop(&hosts[..=i]);
                return Err(HostError::Malformed {
                    host: h.hello.name.clone(),
                    reason: format!("answer to assign: {other:?}"),
                });
            }
            Err(e) => {
                stop(&hosts[..i]);
                return Err(e);
            }
        }
    }
    Ok(Assigned { session, run: run.to_string(), hosts, _token: token })
}

impl Assigned {
    /// Tells every host to forget the run (best effort: a host that is gone is gone).
    pub fn release_all(self) {
        for h in &self.hosts {
            let _ = h.client.call(&Request::Stop { run: self.run.clone() }, Duration::from_secs(20));
        }
        drop(self._token);
        let _ = self.session.close().wait();
    }
}
