//! Liveliness: a process declares a token for as long as it is there; a watch sees the
//! token appear and vanish. zenoh withdraws a token when its session closes or its
//! transport breaks (a SIGKILLed process's sockets close at once; a silent network
//! partition after zenoh's lease), so a lost host or orchestrator needs no heartbeat
//! of ours.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use super::HostError;

/// Declares `key` alive until the returned token is dropped (or the process dies).
pub fn declare(session: &Session, key: &str) -> Result<LivelinessToken, HostError> {
    session.liveliness().declare_token(key.to_string()).wait().map_err(|e| HostError::zenoh(format!("token {key}"), e))
}

/// A token appeared or vanished.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Change {
    Appeared(String),
    Vanished(String),
}

/// The tokens matching a key expression, kept up to date.
pub struct Watch {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    alive: BTreeSet<String>,
}

impl Watch {
    /// Watches `pattern` (e.g. `wc/host/*/alive`); tokens that exist already are
    /// reported as appeared (history).
    pub fn new(session: &Session, pattern: &str) -> Result<Watch, HostError> {
        let subscriber = session
            .liveliness()
            .declare_subscriber(pattern.to_string())
            .history(true)
            .wait()
            .map_err(|e| HostError::zenoh(format!("liveliness watch {pattern}"), e))?;
        Ok(Watch { subscriber, alive: BTreeSet::new() })
    }

    fn apply(&mut self, sample: Sample) -> Change {
        let key = sample.key_expr().as_str().to_string();
        match sample.kind() {
            SampleKind::Put => {
                self.alive.insert(key.clone());
                Change::Appeared(key)
            }
            SampleKind::Delete => {
                self.alive.remove(&key);
                Change::Vanished(key)
            }
        }
    }

    /// Every change that arrived, without waiting.
    pub fn poll(&mut self) -> Vec<Change> {
        let mut out = Vec::new();
        while let Ok(Some(s)) = self.subscriber.try_recv() {
            out.push(self.apply(s));
        }
        out
    }

    /// The next change, waiting at most `timeout`.
    pub fn next(&mut self, timeout: Duration) -> Option<Change> {
        match self.subscriber.recv_timeout(timeout) {
            Ok(Some(s)) => Some(self.apply(s)),
            _ => None,
        }
    }

    /// Waits (at most `timeout`) until `key` is alive (`true`) or gone (`false`).
    pub fn wait_for(&mut self, key: &str, alive: bool, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        self.poll();
        while self.is_alive(key) != alive {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            self.next(left);
        }
        true
    }

    pub fn is_alive(&self, key: &str) -> bool {
        self.alive.contains(key)
    }

    /// The keys alive now (as of the last poll).
    pub fn alive(&self) -> impl Iterator<Item = &str> {
        self.alive.iter().map(String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::super::keys;
    use super::super::session::{free_local_endpoint, SessionSpec};
    use super::*;

    #[test]
    fn a_closed_session_is_seen_as_lost() {
        let ep = free_local_endpoint().expect("port");
        let watcher = SessionSpec { listen: vec![ep.clone()], ..Default::default() }.open().expect("open watcher");
        let mut watch = Watch::new(&watcher, "wc/host/*/alive").expect("watch");
        let host =
            SessionSpec { connect: vec![ep], connect_deadline: Some(Duration::from_secs(10)), ..Default::default() }
                .open()
                .expect("open host");
        let key = keys::host_alive("h1");
        let token = declare(&host, &key).expect("token");
        assert!(watch.wait_for(&key, true, Duration::from_secs(20)), "token never seen");
        assert_eq!(watch.alive().collect::<Vec<_>>(), vec![key.as_str()]);
        // A second token on another key does not disturb the first.
        let other = declare(&host, &keys::host_alive("h2")).expect("token 2");
        drop(other);
        // Closing the session (what a dying process does) withdraws the token.
        drop(token);
        host.close().wait().expect("close");
        assert!(watch.wait_for(&key, false, Duration::from_secs(20)), "loss never seen");
    }
}
