//! Request/reply between the orchestrator and a host daemon over zenoh: the host serves a
//! queryable on `wc/host/<host>/ctl`, the orchestrator sends `get`s to it. Every call has
//! a deadline; a host that does not answer is an error naming it and the request.

use std::time::{Duration, Instant};

use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{ConsolidationMode, Query, QueryTarget, Queryable};
use zenoh::{Session, Wait};

use super::protocol::{
    build_fingerprint, check_size, decode, encode, encode_bounded, ErrorKind, HostHello, Reply, Request,
    PROTOCOL_VERSION,
};
use super::{keys, HostError};

/// The host side: requests as they come.
pub struct Server {
    queryable: Queryable<FifoChannelHandler<Query>>,
    host: String,
    /// Replies go out on the host's own key (a discovery query asks `wc/host/*/ctl`; the
    /// reply's key tells which host answered).
    key: String,
}

/// One request, to be answered once.
pub struct Incoming {
    query: Query,
    key: String,
    /// `Err` when the payload was not a request: answer it with [`Incoming::respond`]
    /// anyway (the caller gets a `bad_request` error instead of a timeout).
    pub request: Result<Request, String>,
}

impl Incoming {
    /// Answers; a reply over [`super::protocol::MAX_REPLY_BYTES`] (which no legitimate
    /// reply is) goes out as an error naming the limit instead, which the other side can read.
    pub fn respond(self, reply: &Reply) -> Result<(), HostError> {
        let bytes = encode_bounded(reply, "orchestrator").unwrap_or_else(|e| {
            encode(&Reply::Error { kind: ErrorKind::Failed, message: format!("the reply was not sent: {e}") })
        });
        self.query.reply(self.key.clone(), bytes).wait().map_err(|e| HostError::zenoh("sending a reply", e))
    }
}

impl Server {
    pub fn new(session: &Session, host: &str) -> Result<Server, HostError> {
        keys::check_name(host)?;
        let key = keys::host_ctl(host);
        let queryable =
            session.declare_queryable(key.clone()).wait().map_err(|e| HostError::zenoh(format!("serving {key}"), e))?;
        Ok(Server { queryable, host: host.to_string(), key })
    }

    pub fn host(&self) -> &str {
        &self.host
    }

    /// The next request, waiting at most `timeout`.
    pub fn next(&self, timeout: Duration) -> Option<Incoming> {
        let query = self.queryable.recv_timeout(timeout).ok().flatten()?;
        // The length is checked before the payload is copied or parsed.
        let request = match query.payload() {
            Some(p) => check_size::<Request>(p.len(), "orchestrator")
                .and_then(|()| decode::<Request>(&p.to_bytes(), "orchestrator"))
                .map_err(|e| e.to_string()),
            None => Err("a request without payload".to_string()),
        };
        Some(Incoming { query, key: self.key.clone(), request })
    }
}

/// The answer a host of build `mine` gives to a `Hello` of another build (or `None`:
/// same build).
pub fn refuse_other_build(mine: &str, build: &str, protocol: u32) -> Option<Reply> {
    (build != mine || protocol != PROTOCOL_VERSION).then(|| Reply::Error {
        kind: ErrorKind::OtherBuild,
        message: format!(
            "this host is `{mine}`, the orchestrator `{build}` (protocol {protocol}): run the same build on every host"
        ),
    })
}

/// The orchestrator side: calls to one host.
#[derive(Clone)]
pub struct Client {
    session: Session,
    host: String,
    key: String,
}

fn replies(
    session: &Session,
    key: &str,
    payload: Vec<u8>,
    timeout: Duration,
) -> Result<FifoChannelHandler<zenoh::query::Reply>, HostError> {
    session
        .get(key.to_string())
        .payload(payload)
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .wait()
        .map_err(|e| HostError::zenoh(format!("query {key}"), e))
}

fn reply_of(reply: zenoh::query::Reply, host: &str) -> Result<Reply, HostError> {
    match reply.into_result() {
        Ok(sample) => {
            check_size::<Reply>(sample.payload().len(), host)?;
            decode(&sample.payload().to_bytes(), host)
        }
        Err(e) => Err(HostError::Refused {
            host: host.to_string(),
            reason: e.payload().try_to_string().map(|s| s.into_owned()).unwrap_or_else(|_| "error reply".into()),
        }),
    }
}

impl Client {
    pub fn new(session: &Session, host: &str) -> Result<Client, HostError> {
        keys::check_name(host)?;
        Ok(Client { session: session.clone(), host: host.to_string(), key: keys::host_ctl(host) })
    }

    pub fn host(&self) -> &str {
        &self.host
    }

    /// Sends `request`, waits at most `timeout` for the answer. A host's `Error` reply is
    /// returned as `HostError::Refused`.
    /// A request over [`super::protocol::MAX_REQUEST_BYTES`] is refused here, unsent.
    pub fn call(&self, request: &Request, timeout: Duration) -> Result<Reply, HostError> {
        self.call_bytes(encode_bounded(request, &self.host)?, request.name(), timeout)
    }

    /// Sends `payload` as it is, unchecked, as a request named `name` (for errors): what
    /// [`Client::call`] sends once encoded, and what a test of a host's decoders sends.
    pub fn call_bytes(&self, payload: Vec<u8>, name: &str, timeout: Duration) -> Result<Reply, HostError> {
        let rx = replies(&self.session, &self.key, payload, timeout)?;
        let no_reply =
            || HostError::NoReply { host: self.host.clone(), request: name.into(), secs: timeout.as_secs_f64() };
        let reply = rx.recv_deadline(Instant::now() + timeout).ok().flatten().ok_or_else(no_reply)?;
        // A query nobody answered in time ends with zenoh's own error reply ("Timeout"),
        // e.g. when the host's queryable is still known but its network is gone: no answer
        // from the host, as when nothing came at all (a host answers with `Reply::Error`).
        if reply.result().is_err_and(|e| e.payload().try_to_string().is_ok_and(|m| m == "Timeout")) {
            return Err(no_reply());
        }
        match reply_of(reply, &self.host)? {
            Reply::Error { kind, message } => {
                Err(HostError::Refused { host: self.host.clone(), reason: format!("{message} ({kind:?})") })
            }
            r => Ok(r),
        }
    }
}

/// Asks every reachable host who it is; waits until `want` hosts answered or `timeout`.
/// Hosts of another build answer with a refusal, returned as such.
///
/// A query is answered by the queryables the session knows *when it is sent*: just after
/// the session connected, a host's queryable may not have reached it yet, and the query
/// then ends without that host. So the question is asked again (bounded by `timeout`)
/// until `want` different hosts answered.
pub fn discover(
    session: &Session,
    want: usize,
    timeout: Duration,
) -> Result<Vec<Result<HostHello, HostError>>, HostError> {
    const AGAIN_AFTER: Duration = Duration::from_millis(100);
    let request = Request::Hello { build: build_fingerprint(), protocol: PROTOCOL_VERSION };
    let deadline = Instant::now() + timeout;
    let mut by_host: std::collections::BTreeMap<String, Result<HostHello, HostError>> = Default::default();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let rx = replies(session, &keys::any_host_ctl(), encode(&request), left.max(AGAIN_AFTER))?;
        while by_host.len() < want {
            let Ok(Some(reply)) = rx.recv_deadline(deadline) else { break };
            let host = reply
                .result()
                .ok()
                .and_then(|s| s.key_expr().as_str().split('/').nth(2).map(str::to_string))
                .unwrap_or_else(|| "?".into());
            let answer = match reply_of(reply, &host) {
                Ok(Reply::Hello(h)) => Ok(h),
                Ok(Reply::Error { message, .. }) => Err(HostError::Refused { host: host.clone(), reason: message }),
                Ok(other) => Err(HostError::Malformed {
                    host: host.clone(),
                    reason: format!("unexpected answer to hello: {other:?}"),
                }),
                Err(e) => Err(e),
            };
            by_host.insert(host, answer);
        }
        if by_host.len() >= want || Instant::now() + AGAIN_AFTER >= deadline {
            break;
        }
        std::thread::sleep(AGAIN_AFTER);
    }
    Ok(by_host.into_values().collect())
}

#[cfg(test)]
mod tests {
    use super::super::session::{free_local_endpoint, SessionSpec};
    use super::*;

    fn hello(name: &str, build: &str) -> HostHello {
        HostHello {
            name: name.into(),
            build: build.into(),
            protocol: PROTOCOL_VERSION,
            zid: "z".into(),
            peers: vec![],
            listen: vec![],
            busy_with: None,
        }
    }

    /// A host that answers hello (refusing other builds) and echoes a status request.
    fn serve(server: Server, requests: usize) -> std::thread::JoinHandle<usize> {
        std::thread::spawn(move || {
            let mut served = 0;
            let deadline = Instant::now() + Duration::from_secs(60);
            while served < requests && Instant::now() < deadline {
                let Some(inc) = server.next(Duration::from_millis(100)) else { continue };
                let reply = match &inc.request {
                    Ok(Request::Hello { build, protocol }) => {
                        refuse_other_build(&build_fingerprint(), build, *protocol)
                            .unwrap_or_else(|| Reply::Hello(hello(server.host(), build)))
                    }
                    Ok(Request::Stop { .. }) => Reply::Ok,
                    Ok(_) => Reply::Error { kind: ErrorKind::UnknownRun, message: "no such run".into() },
                    Err(e) => Reply::Error { kind: ErrorKind::BadRequest, message: e.clone() },
                };
                inc.respond(&reply).expect("reply");
                served += 1;
            }
            served
        })
    }

    #[test]
    fn requests_get_answers_and_refusals() {
        let ep = free_local_endpoint().expect("port");
        let host = SessionSpec { listen: vec![ep.clone()], ..Default::default() }.open().expect("host session");
        let server = Server::new(&host, "h1").expect("server");
        let served = serve(server, 4);
        let orch =
            SessionSpec { connect: vec![ep], connect_deadline: Some(Duration::from_secs(10)), ..Default::default() }
                .open()
                .expect("orchestrator session");
        let found = discover(&orch, 1, Duration::from_secs(20)).expect("discover");
        assert_eq!(found.len(), 1);
        let h = found[0].as_ref().expect("same build");
        assert_eq!(h.name, "h1");
        let client = Client::new(&orch, "h1").expect("client");
        let t = Duration::from_secs(20);
        assert_eq!(client.call(&Request::Stop { run: "r".into() }, t).expect("stop"), Reply::Ok);
        // Another build is refused, with both fingerprints in the message.
        let e = client.call(&Request::Hello { build: "wavechain 0.0.0 robots x".into(), protocol: 1 }, t);
        let e = e.expect_err("other build").to_string();
        assert!(e.contains("h1") && e.contains("OtherBuild") && e.contains(&build_fingerprint()), "{e}");
        let e = client.call(&Request::Status { run: "nope".into() }, t).expect_err("unknown run").to_string();
        assert!(e.contains("no such run"), "{e}");
        assert_eq!(served.join().expect("server thread"), 4);
        // Nobody serves `h2`: the call ends without a reply, naming the host.
        let e =
            Client::new(&orch, "h2").expect("client").call(&Request::Stop { run: "r".into() }, Duration::from_secs(2));
        let e = e.expect_err("no such host").to_string();
        assert!(e.contains("h2") && e.contains("stop"), "{e}");
    }

    #[test]
    fn a_host_that_gets_the_request_but_never_answers_is_no_reply() {
        // What a host cut off the network looks like to the orchestrator: its queryable is
        // still known, nothing comes back, and zenoh ends the query with its own timeout.
        use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
        use std::sync::Arc;
        let ep = free_local_endpoint().expect("port");
        let host = SessionSpec { listen: vec![ep.clone()], ..Default::default() }.open().expect("host session");
        let server = Server::new(&host, "h1").expect("server");
        let orch =
            SessionSpec { connect: vec![ep], connect_deadline: Some(Duration::from_secs(10)), ..Default::default() }
                .open()
                .expect("orchestrator session");
        let client = Client::new(&orch, "h1").expect("client");
        let (seen, done) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicBool::new(false)));
        let (s, d) = (seen.clone(), done.clone());
        let mute = std::thread::spawn(move || {
            // Takes requests and keeps them unanswered (a dropped query would end it).
            let mut held = Vec::new();
            while !d.load(Ordering::SeqCst) {
                if let Some(inc) = server.next(Duration::from_millis(50)) {
                    held.push(inc);
                    s.fetch_add(1, Ordering::SeqCst);
                }
            }
        });
        // Until the host's queryable is known here (before that a call ends at once).
        let until = Instant::now() + Duration::from_secs(20);
        let result = loop {
            let before = seen.load(Ordering::SeqCst);
            let r = client.call(&Request::Status { run: "r".into() }, Duration::from_millis(500));
            if seen.load(Ordering::SeqCst) > before || Instant::now() > until {
                break r;
            }
        };
        done.store(true, Ordering::SeqCst);
        mute.join().expect("mute host");
        assert!(seen.load(Ordering::SeqCst) > 0, "the request never reached the host");
        assert!(matches!(result, Err(HostError::NoReply { .. })), "{result:?}");
    }
}
