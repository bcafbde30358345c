//! Mutual TLS and access control for the zenoh session of a process (docs/hosts.md,
//! "Keys").
//!
//! With a key bundle (`--keys DIR`, made by `wavechain keys`), a session speaks TLS only
//! (every endpoint given is `tls/`, [`check_transport`]), presents its bundle's certificate when it
//! listens and when it connects, and accepts only peers whose certificate the bundle's CA
//! signed (`enable_mtls`, both ways). Names in certificates are not checked against
//! addresses (`verify_name_on_connect = false`: hosts are reached by IP address, and a
//! certificate is made before its machine's address is known); who a peer is, is its
//! certificate's common name, which the access control of a host's session uses:
//! only the orchestrator's identity may query a host's control key or declare a run's
//! liveliness token, every identity of the deployment may carry link and status data.
//!
//! Without keys, plain TCP is allowed on loopback addresses only, unless the user opts
//! out loudly (`--insecure-plain-tcp`).

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};

use zenoh::Config;

use super::pki::{check_private_mode, CA_CERT, HOST_PREFIX, ORCHESTRATOR};
use super::HostError;

/// The bound on one received zenoh message (`transport/link/rx/max_message_size`,
/// zenoh's default 1 GiB). The largest legitimate messages are an assignment (the
/// scenario as JSON: kB) and a `collect` reply: a slice's recorded frames of about one
/// second of wall time, as JSON, some 65 bytes a robot a frame, so 100 000 robots at 40
/// recorded frames a second come to 260 MB. 256 MiB holds any run a host can step at
/// that rate and keeps a peer from making a process buffer a gigabyte per message.
pub const MAX_MESSAGE_BYTES: usize = 256 * 1024 * 1024;

/// The flag that allows plain TCP to a non-loopback address.
pub const INSECURE_FLAG: &str = "--insecure-plain-tcp";

/// One identity's key bundle: the deployment's CA, a certificate and its private key.
#[derive(Debug, Clone, PartialEq)]
pub struct Identity {
    /// The certificate's common name: `orchestrator` or `host-<name>`.
    pub name: String,
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

fn bad(path: &Path, reason: impl Into<String>) -> HostError {
    HostError::Keys { path: path.display().to_string(), reason: reason.into() }
}

impl Identity {
    /// Loads the bundle in `dir`: `ca.crt` and exactly one `<identity>.crt` with its
    /// `<identity>.key` (mode 0600).
    pub fn load(dir: &Path) -> Result<Identity, HostError> {
        let ca = dir.join(CA_CERT);
        if !ca.is_file() {
            return Err(bad(dir, format!("no {CA_CERT} (a bundle made by `wavechain keys init` or `keys add`)")));
        }
        let entries = std::fs::read_dir(dir).map_err(|e| bad(dir, e.to_string()))?;
        let mut keys = Vec::new();
        for e in entries {
            let p = e.map_err(|e| bad(dir, e.to_string()))?.path();
            if p.extension().is_some_and(|x| x == "key") {
                keys.push(p);
            }
        }
        let key = match keys.as_slice() {
            [k] => k.clone(),
            [] => {
                return Err(bad(
                    dir,
                    "no private key (*.key): give one identity's bundle, e.g. DIR/orchestrator or DIR/host-a, not the key directory",
                ))
            }
            _ => return Err(bad(dir, format!("{} private keys: a bundle holds one identity's", keys.len()))),
        };
        check_private_mode(&key).map_err(|r| bad(&key, r))?;
        let name = key.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let cert = dir.join(format!("{name}.crt"));
        if !cert.is_file() {
            return Err(bad(&cert, "missing (the certificate of the key beside it)"));
        }
        Ok(Identity { name, ca, cert, key })
    }

    /// The host name of a host's identity (`host-a` -> `a`); `None` for the orchestrator.
    pub fn host_name(&self) -> Option<&str> {
        self.name.strip_prefix(HOST_PREFIX)
    }

    pub fn is_orchestrator(&self) -> bool {
        self.name == ORCHESTRATOR
    }

    /// Sets TLS with mutual authentication on `c`.
    pub fn apply(&self, c: &mut Config) -> Result<(), HostError> {
        let s = |p: &Path| serde_json::to_string(&p.display().to_string()).unwrap_or_default();
        for (k, v) in [
            ("transport/link/tls/root_ca_certificate", s(&self.ca)),
            ("transport/link/tls/listen_certificate", s(&self.cert)),
            ("transport/link/tls/listen_private_key", s(&self.key)),
            ("transport/link/tls/connect_certificate", s(&self.cert)),
            ("transport/link/tls/connect_private_key", s(&self.key)),
            ("transport/link/tls/enable_mtls", "true".into()),
            ("transport/link/tls/verify_name_on_connect", "false".into()),
        ] {
            c.insert_json5(k, &v).map_err(|e| HostError::zenoh(k, e))?;
        }
        Ok(())
    }
}

/// Keys of a throw-away deployment in a directory of its own, removed on drop (the
/// benches compare TLS with plain TCP in one invocation).
pub struct TempKeys {
    pub dir: PathBuf,
}

impl TempKeys {
    /// A CA, the orchestrator and hosts `h0`..`h<n-1>`, under `parent`.
    pub fn make(parent: &Path, n_hosts: usize) -> Result<TempKeys, HostError> {
        let dir = parent.join(format!("wc-keys-{}-{}", std::process::id(), n_hosts));
        let _ = std::fs::remove_dir_all(&dir);
        let names: Vec<String> = (0..n_hosts).map(|i| format!("h{i}")).collect();
        super::pki::init(&dir, &names).map_err(|e| bad(&dir, e.to_string()))?;
        Ok(TempKeys { dir })
    }

    /// Host `h<i>`'s bundle directory.
    pub fn host_dir(&self, i: usize) -> PathBuf {
        self.dir.join(super::pki::host_identity(&format!("h{i}")))
    }

    pub fn host(&self, i: usize) -> Result<Identity, HostError> {
        Identity::load(&self.host_dir(i))
    }

    pub fn orchestrator_dir(&self) -> PathBuf {
        self.dir.join(ORCHESTRATOR)
    }
}

impl Drop for TempKeys {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The access control of host `host`'s session (zenoh's `access_control`, subjects by
/// certificate common name): the orchestrator may do anything under `wc/`; every other
/// identity of the deployment (any TLS peer: the CA checked it) may publish, subscribe,
/// reply, and query or declare tokens on a run's link and status keys and the hosts'
/// liveliness keys only: never query a control key (`wc/host/<host>/ctl`, also not
/// through a wildcard: a query is allowed only where a rule's key includes all of it) nor
/// declare a run's token (it says the run's orchestrator is alive).
pub fn host_acl() -> String {
    serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            {
                "id": "orchestrator",
                "messages": ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                             "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
                "flows": ["ingress", "egress"],
                "permission": "allow",
                "key_exprs": ["wc/**"],
            },
            {
                "id": "peer_data",
                "messages": ["put", "delete", "declare_subscriber", "declare_queryable", "reply",
                             "declare_liveliness_subscriber", "liveliness_query"],
                "flows": ["ingress", "egress"],
                "permission": "allow",
                "key_exprs": ["wc/**"],
            },
            {
                // zenoh also checks the interests behind subscriptions and liveliness
                // watches as queries and tokens: allowed on a run's data keys and the
                // hosts' tokens, never on a control key nor on a run's token.
                "id": "peer_interest",
                "messages": ["query", "liveliness_token"],
                "flows": ["ingress", "egress"],
                "permission": "allow",
                "key_exprs": ["wc/run/*/link/**", "wc/run/*/status/**", "wc/host/*/alive"],
            },
        ],
        "subjects": [
            { "id": "orchestrator", "cert_common_names": [ORCHESTRATOR] },
            { "id": "tls_peer", "link_protocols": ["tls"] },
        ],
        "policies": [
            { "rules": ["orchestrator"], "subjects": ["orchestrator"] },
            { "rules": ["peer_data", "peer_interest"], "subjects": ["tls_peer"] },
        ],
    })
    .to_string()
}

/// Checks `tcp/HOST:PORT` or `tls/HOST:PORT` (the transports this build has) and resolves
/// it, so a typo is reported as such and not as a connection failure.
pub fn check_endpoint(endpoint: &str) -> Result<SocketAddr, HostError> {
    let bad = |reason: &str| HostError::BadEndpoint { endpoint: endpoint.to_string(), reason: reason.to_string() };
    let Some((proto, rest)) = endpoint.split_once('/') else {
        return Err(bad("expected tls/ADDR:PORT or tcp/ADDR:PORT, e.g. tcp/127.0.0.1:7450"));
    };
    if proto != "tcp" && proto != "tls" {
        return Err(bad(&format!(
            "transport `{proto}` is not built in (only tls and tcp); use tls/ADDR:PORT or tcp/ADDR:PORT"
        )));
    }
    let addr = rest.split('#').next().unwrap_or(rest);
    let Some((host, port)) = addr.rsplit_once(':') else {
        return Err(bad(&format!("missing :PORT (expected {proto}/ADDR:PORT)")));
    };
    if host.is_empty() {
        return Err(bad("missing address before :PORT"));
    }
    port.parse::<u16>().map_err(|_| bad(&format!("port `{port}` is not a number in 0..=65535")))?;
    addr.to_socket_addrs()
        .map_err(|e| bad(&format!("cannot resolve `{addr}`: {e}")))?
        .next()
        .ok_or_else(|| bad(&format!("`{addr}` resolves to no address")))
}

/// Whether `endpoint`'s address is a loopback address.
fn is_loopback(endpoint: &str) -> Result<bool, HostError> {
    Ok(check_endpoint(endpoint)?.ip().is_loopback())
}

/// The transport rule for the endpoints of a session (`flag` names the option they came
/// from): with keys, `tls/` only; without, `tcp/` on loopback only, or anywhere with the
/// opt-out.
pub fn check_transport(
    endpoints: &[String],
    keys: Option<&Identity>,
    insecure_plain_tcp: bool,
    flag: &str,
) -> Result<(), HostError> {
    for e in endpoints {
        let proto = e.split_once('/').map_or("", |(p, _)| p);
        let refuse = |reason: String| HostError::BadEndpoint { endpoint: e.clone(), reason };
        match (proto, keys) {
            ("tls", Some(_)) => {}
            ("tls", None) => {
                return Err(refuse(format!(
                    "a tls/ endpoint needs --keys DIR (a bundle made by `wavechain keys init`) for {flag}"
                )))
            }
            ("tcp", Some(_)) => {
                return Err(refuse(format!("with --keys every endpoint is tls/ADDR:PORT ({flag})")));
            }
            ("tcp", None) => {
                if !insecure_plain_tcp && !is_loopback(e)? {
                    return Err(refuse(format!(
                        "plain TCP to a non-loopback address lets anyone who reaches the port command the host: use tls/ADDR:PORT with --keys DIR (made by `wavechain keys init`), or opt out with {INSECURE_FLAG}"
                    )));
                }
            }
            _ => {
                check_endpoint(e)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_tcp_only_on_loopback_or_with_the_opt_out() {
        let lo = ["tcp/127.0.0.1:7450".to_string()];
        let wide = ["tcp/0.0.0.0:7450".to_string()];
        check_transport(&lo, None, false, "--listen").expect("loopback");
        let e = check_transport(&wide, None, false, "--listen").expect_err("wide").to_string();
        assert!(e.contains("--keys") && e.contains(INSECURE_FLAG) && e.contains("0.0.0.0"), "{e}");
        check_transport(&wide, None, true, "--listen").expect("opt-out");
        let e = check_transport(&["tls/127.0.0.1:7450".into()], None, false, "--hosts").expect_err("tls").to_string();
        assert!(e.contains("--keys"), "{e}");
    }

    #[test]
    fn the_acl_is_zenoh_config() {
        let mut c = Config::default();
        c.insert_json5("access_control", &host_acl()).expect("a valid access_control");
    }
}
