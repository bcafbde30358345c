//! The relay of one cut, on one host: it plays the cut robot's remote neighbour on the
//! host's own iceoryx2 domain, so that the robot does not know it is at a cut.
//!
//! For the cut `local` (a robot of this host's slice) / `remote` (the first robot of the
//! next host's slice, or the last of the previous one), a thread of the host daemon opens
//! robot `remote`'s port (`Port::open` as that robot), forwards every state `local`
//! publishes to the zenoh link, and republishes every state that comes over the link on
//! `remote`'s own service, waking `local` by the same rule as a local neighbour would
//! (`wavechain_agent::process::wake_after_publish`). It takes `remote`'s part in the wake
//! protocol from the other side as well: its `wait_mask` on the board is `ANY` for the
//! whole run ("wake me after every publish"), so `local` always wakes it.
//!
//! Blocking, not polling: lockstep bounds what can arrive. `local` publishes step k only
//! after it holds `remote`'s step k-1, so when more states were forwarded than relayed
//! back, the next thing that can happen is a state on the link (the relay blocks on the
//! link); otherwise it is `local`'s next publish (the relay blocks on its port's event).
//! Either wait is sliced, so a stop is seen within a slice.
//!
//! What lockstep across the cut costs, measured here: per step k, the time from this
//! relay forwarding `local`'s step-k state over the link to it republishing `remote`'s
//! step-k state to `local` (0 when `remote`'s state came first). Both instants are read
//! from this host's monotonic clock (no clock is shared with the other host); `local`
//! cannot compute step k+1 before it has `remote`'s step k, so this is how long it waited
//! at the cut, less the few microseconds between its publish and the relay seeing it.
//! Kept in a bounded reservoir ([`super::latency`]), read by [`Relay::latency`].

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use wavechain_agent::board::{status, wait, Board};
use wavechain_agent::transport::{Domain, Port, Side, TransportError};
use zenoh::Session;

use super::latency::Reservoir;
use super::link::Cut;
use super::protocol::LinkLatency;

/// How long one wait of the relay lasts before it looks at the stop flag.
const SLICE: Duration = Duration::from_millis(50);

/// How long the relay stays after its last state, for `local` to read it.
const LINGER: Duration = Duration::from_secs(10);

/// What the relay thread shares with the daemon.
#[derive(Default)]
struct Shared {
    stop: AtomicBool,
    /// The other host's subscriber to our link is there (zenoh's matching status).
    connected: AtomicBool,
    failed: Mutex<Option<String>>,
    /// `local`'s per-step wait for `remote`'s state (see the module doc).
    waits: Mutex<Reservoir>,
}

/// Matches `local`'s forwarded states with `remote`'s states of the same step.
struct WaitClock {
    /// `local`'s states not yet answered: (step, when forwarded). Lockstep keeps one or
    /// two here; the bound only guards against a peer that never answers.
    forwarded: VecDeque<(u64, Instant)>,
}

impl WaitClock {
    const BOUND: usize = 16;

    fn forwarded(&mut self, step: u64) {
        if self.forwarded.len() >= Self::BOUND {
            self.forwarded.pop_front();
        }
        self.forwarded.push_back((step, Instant::now()));
    }

    /// `remote`'s state of `step` was republished: how long `local` has waited for it.
    fn answered(&mut self, step: u64) -> f64 {
        while self.forwarded.front().is_some_and(|(k, _)| *k < step) {
            self.forwarded.pop_front();
        }
        match self.forwarded.front() {
            Some((k, t)) if *k == step => {
                let secs = t.elapsed().as_secs_f64();
                self.forwarded.pop_front();
                secs
            }
            // `remote` was ahead: its state was there before `local` asked for it.
            _ => 0.0,
        }
    }
}

/// One relay (one cut seen from this host).
pub struct Relay {
    pub local: usize,
    pub remote: usize,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

/// Where a relay runs.
#[derive(Debug, Clone)]
pub struct RelaySpec {
    pub run: String,
    pub board: PathBuf,
    pub domain: String,
    pub n_agents: usize,
    pub steps: u64,
    pub local: usize,
    pub remote: usize,
}

impl Relay {
    /// Opens the link and `remote`'s port (returns once both are open, so the slice can be
    /// released), then relays in a thread until the run's last step or [`Relay::stop`].
    pub fn start(session: &Session, spec: RelaySpec) -> Result<Relay, String> {
        let shared = Arc::new(Shared::default());
        let (opened_tx, opened_rx) = mpsc::sync_channel::<Result<(), String>>(1);
        let (session, sh) = (session.clone(), shared.clone());
        let (local, remote) = (spec.local, spec.remote);
        let thread = std::thread::Builder::new()
            .name(format!("relay-{local}-{remote}"))
            .spawn(move || {
                if let Err(e) = relay(&session, &spec, &sh, &opened_tx) {
                    let _ = opened_tx.try_send(Err(e.clone()));
                    if let Ok(mut f) = sh.failed.lock() {
                        *f = Some(e);
                    }
                }
            })
            .map_err(|e| format!("starting the relay of robots {local} <-> {remote}: {e}"))?;
        let mut r = Relay { local, remote, shared, thread: Some(thread) };
        match opened_rx.recv_timeout(Duration::from_secs(30)) {
            Ok(Ok(())) => Ok(r),
            Ok(Err(e)) => {
                r.stop();
                Err(e)
            }
            Err(_) => {
                r.stop();
                Err(format!("the relay of robots {local} <-> {remote} did not open within 30 s"))
            }
        }
    }

    pub fn connected(&self) -> bool {
        self.shared.connected.load(Ordering::Acquire)
    }

    /// Why the relay failed, if it did.
    pub fn failure(&self) -> Option<String> {
        self.shared.failed.lock().ok().and_then(|f| f.clone())
    }

    /// The cut's per-step waits so far (`from` the remote robot, `to` the local one).
    pub fn latency(&self) -> LinkLatency {
        match self.shared.waits.lock() {
            Ok(w) => w.latency(self.remote, self.local),
            Err(_) => LinkLatency { from: self.remote, to: self.local, ..LinkLatency::default() },
        }
    }

    /// Stops the thread (within a wait slice) and joins it. Idempotent.
    pub fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The relay thread's body.
fn relay(
    session: &Session,
    spec: &RelaySpec,
    shared: &Shared,
    opened: &mpsc::SyncSender<Result<(), String>>,
) -> Result<(), String> {
    let (local, remote) = (spec.local, spec.remote);
    let what = |e: &dyn std::fmt::Display| format!("relay of robots {local} <-> {remote}: {e}");
    let board = Board::open(&spec.board).map_err(|e| what(&e))?;
    let domain = Domain::new(&spec.domain).map_err(|e| what(&e))?;
    let mut cut = Cut::open(session, &spec.run, local, remote).map_err(|e| what(&e))?;
    // Wake me after every publish: `local` checks this before it decides to wake us.
    board.slot(remote).wait_mask.store(wait::ANY, Ordering::SeqCst);
    let mut port = Port::open(&domain, remote, spec.n_agents).map_err(|e| what(&e))?;
    let towards = if local < remote { Side::Left } else { Side::Right };
    let neighbour = if local < remote { [Some(local), None] } else { [None, Some(local)] };
    let _ = opened.try_send(Ok(()));
    let stopped = || shared.stop.load(Ordering::Acquire);
    while !cut.tx.wait_connected(SLICE) {
        if stopped() {
            return Ok(());
        }
    }
    shared.connected.store(true, Ordering::Release);
    let all = spec.steps + 1;
    let (mut sent, mut got) = (0u64, 0u64);
    let mut clock = WaitClock { forwarded: VecDeque::with_capacity(WaitClock::BOUND) };
    let republish =
        |port: &mut Port, clock: &mut WaitClock, s: &wavechain_agent::message::AgentState| -> Result<(), String> {
            port.publish_quiet(s).map_err(|e| what(&e))?;
            wavechain_agent::process::wake_after_publish(&board, port, &neighbour).map_err(|e| what(&e))?;
            let waited_secs = clock.answered(s.step);
            if let Ok(mut w) = shared.waits.lock() {
                w.record(waited_secs);
            }
            Ok(())
        };
    while sent < all || got < all {
        if stopped() {
            return Ok(());
        }
        while let Some(s) = port.receive(towards).map_err(|e| what(&e))? {
            // The clock starts as the state leaves, so the wait includes the send.
            clock.forwarded(s.step);
            cut.tx.send(&s).map_err(|e| what(&e))?;
            sent += 1;
        }
        while let Some(s) = cut.rx.try_recv() {
            republish(&mut port, &mut clock, &s)?;
            got += 1;
        }
        if sent >= all && got >= all {
            break;
        }
        if sent > got {
            // `local` waits for the remote robot's state: it comes over the link.
            if let Some(s) = cut.rx.recv_timeout(SLICE) {
                republish(&mut port, &mut clock, &s)?;
                got += 1;
            }
        } else {
            match port.wait(SLICE) {
                Ok(_) | Err(TransportError::Interrupted { .. }) => {}
                Err(e) => return Err(what(&e)),
            }
        }
    }
    // Our part is done; stay until `local` has read our last state (dropping the port
    // could take it away), as a robot lingers for its neighbours.
    board.slot(remote).status.store(status::DONE, Ordering::Release);
    let until = Instant::now() + LINGER;
    while board.slot(local).status.load(Ordering::Acquire) < status::DONE && Instant::now() < until && !stopped() {
        match port.wait(SLICE) {
            Ok(_) | Err(TransportError::Interrupted { .. }) => {}
            Err(e) => return Err(what(&e)),
        }
    }
    Ok(())
}
