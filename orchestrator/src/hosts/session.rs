//! The one zenoh session of a process (orchestrator or host daemon).
//!
//! Peer mode, explicit `listen` / `connect` endpoints, and no scouting: neither multicast
//! (it would find every zenoh node on the LAN) nor gossip (it would make peers connect to
//! endpoints nobody named). A `--zenoh-config FILE` is loaded as is, and only the endpoints
//! given on the command line are set on top of it: whoever writes a file gets exactly the
//! zenoh they asked for.
//!
//! zenoh starts its thread pools once per process (`zenoh-runtime`), and each session
//! adds its own transport tasks: one session per process, never one per robot.

use std::net::TcpListener;
use std::path::PathBuf;
use std::time::Duration;

use zenoh::{Config, Session, Wait};

use super::tls::{check_endpoint, check_transport, host_acl, Identity, MAX_MESSAGE_BYTES};
use super::HostError;

/// How to open a process's session.
#[derive(Debug, Clone, Default)]
pub struct SessionSpec {
    /// Endpoints to listen on (`tls/ADDR:PORT`, or `tcp/` on loopback).
    pub listen: Vec<String>,
    /// Endpoints to connect to (`tls/ADDR:PORT`, or `tcp/` on loopback).
    pub connect: Vec<String>,
    /// This process's key bundle: TLS with mutual authentication, TLS only.
    pub keys: Option<Identity>,
    /// A host daemon's session: with keys, zenoh's access control lets only the
    /// orchestrator's identity query the control key (see [`super::tls`]).
    pub host_acl: bool,
    /// Plain TCP to non-loopback addresses allowed (`--insecure-plain-tcp`).
    pub insecure_plain_tcp: bool,
    /// A zenoh configuration file (JSON5), passed to zenoh as is.
    pub config_file: Option<PathBuf>,
    /// `Some(d)`: every `connect` endpoint must be reached within `d` or `open` fails
    /// (the orchestrator: an unreachable host is an error before anything starts).
    /// `None`: zenoh keeps retrying in the background (a host daemon: hosts may start in
    /// any order).
    pub connect_deadline: Option<Duration>,
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

impl SessionSpec {
    /// The zenoh configuration this spec stands for (validated, not yet opened).
    pub fn config(&self) -> Result<Config, HostError> {
        let mut c = match &self.config_file {
            Some(path) => Config::from_file(path)
                .map_err(|e| HostError::BadConfigFile { path: path.display().to_string(), reason: e.to_string() })?,
            None => {
                let mut c = Config::default();
                let set = |c: &mut Config, k: &str, v: &str| c.insert_json5(k, v).map_err(|e| HostError::zenoh(k, e));
                set(&mut c, "mode", r#""peer""#)?;
                set(&mut c, "scouting/multicast/enabled", "false")?;
                set(&mut c, "scouting/gossip/enabled", "false")?;
                c
            }
        };
        if self.config_file.is_none() {
            // Without a file every endpoint is one of ours: check it up front.
            for e in self.listen.iter().chain(&self.connect) {
                check_endpoint(e)?;
            }
        }
        // A file may set TLS up itself (a tls/ endpoint without --keys); plain TCP beyond
        // loopback needs the opt-out whoever configured it.
        for (endpoints, flag) in [(&self.listen, "--listen"), (&self.connect, "--connect/--hosts")] {
            let ours: Vec<String> = endpoints
                .iter()
                .filter(|e| !(self.config_file.is_some() && self.keys.is_none() && e.starts_with("tls/")))
                .cloned()
                .collect();
            check_transport(&ours, self.keys.as_ref(), self.insecure_plain_tcp, flag)?;
        }
        c.insert_json5("transport/link/rx/max_message_size", &MAX_MESSAGE_BYTES.to_string())
            .map_err(|e| HostError::zenoh("transport/link/rx/max_message_size", e))?;
        if let Some(id) = &self.keys {
            id.apply(&mut c)?;
            if self.host_acl {
                c.insert_json5("access_control", &host_acl()).map_err(|e| HostError::zenoh("access_control", e))?;
            }
        }
        if !self.listen.is_empty() {
            c.insert_json5("listen/endpoints", &json_list(&self.listen))
                .map_err(|e| HostError::zenoh("listen/endpoints", e))?;
        }
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &json_list(&self.connect))
                .map_err(|e| HostError::zenoh("connect/endpoints", e))?;
        }
        if let Some(d) = self.connect_deadline {
            c.insert_json5("connect/timeout_ms", &d.as_millis().to_string())
                .map_err(|e| HostError::zenoh("connect/timeout_ms", e))?;
            c.insert_json5("connect/exit_on_failure", "true")
                .map_err(|e| HostError::zenoh("connect/exit_on_failure", e))?;
        }
        Ok(c)
    }

    /// Opens the session: listening sockets are bound (a port in use fails here) and, with
    /// a connect deadline, every connect endpoint is reached.
    pub fn open(&self) -> Result<Session, HostError> {
        let config = self.config()?;
        // zenoh's own message for a busy port is terse: say which one, before it tries.
        if self.config_file.is_none() {
            for e in &self.listen {
                let addr = check_endpoint(e)?;
                if addr.port() != 0 {
                    if let Err(err) = TcpListener::bind(addr) {
                        return Err(HostError::BadEndpoint {
                            endpoint: e.clone(),
                            reason: format!("cannot listen: {err}"),
                        });
                    }
                }
            }
        }
        zenoh::open(config).wait().map_err(|e| HostError::Open {
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            reason: e.to_string(),
        })
    }
}

/// A TCP port on 127.0.0.1 that was free a moment ago (tests and the bench: zenoh's own
/// listening address is not part of its stable API, so the caller picks it).
pub fn free_local_port() -> std::io::Result<u16> {
    Ok(TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// The `tcp/127.0.0.1:PORT` endpoint of a free local port.
pub fn free_local_endpoint() -> std::io::Result<String> {
    Ok(format!("tcp/127.0.0.1:{}", free_local_port()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked() {
        assert!(check_endpoint("tcp/127.0.0.1:7450").is_ok());
        assert!(check_endpoint("tcp/[::1]:7450").is_ok());
        for (bad, why) in [
            ("127.0.0.1:7450", "expected tls/"),
            ("udp/127.0.0.1:7450", "not built in"),
            ("tcp/127.0.0.1", "missing :PORT"),
            ("tcp/127.0.0.1:99999", "not a number"),
            ("tcp/:7450", "missing address"),
        ] {
            let e = check_endpoint(bad).expect_err(bad).to_string();
            assert!(e.contains(why) && e.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn port_in_use_is_named() {
        let held = TcpListener::bind("127.0.0.1:0").expect("bind");
        let ep = format!("tcp/127.0.0.1:{}", held.local_addr().expect("addr").port());
        let spec = SessionSpec { listen: vec![ep.clone()], ..Default::default() };
        let e = spec.open().map(|_| ()).expect_err("port is in use").to_string();
        assert!(e.contains(&ep) && e.contains("cannot listen"), "{e}");
    }

    #[test]
    fn unreachable_connect_fails_within_the_deadline() {
        let ep = free_local_endpoint().expect("port");
        let spec = SessionSpec {
            connect: vec![ep.clone()],
            connect_deadline: Some(Duration::from_millis(500)),
            ..Default::default()
        };
        let e = spec.open().map(|_| ()).expect_err("nobody listens there").to_string();
        assert!(e.contains(&ep), "{e}");
    }

    #[test]
    fn bad_config_file_is_named() {
        let dir = std::env::temp_dir().join(format!("wc-zcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let f = dir.join("bad.json5");
        std::fs::write(&f, "{ mode: 'peer', nonsense_key: 1 }").expect("write");
        let spec = SessionSpec { config_file: Some(f.clone()), ..Default::default() };
        let e = spec.config().map(|_| ()).expect_err("unknown key").to_string();
        assert!(e.contains("bad.json5"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
