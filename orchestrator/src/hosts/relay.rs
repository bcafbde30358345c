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
//!
//! A silent link: when `local` has waited [`RelaySpec::silence`] for `remote`'s state and
//! nothing at all came over the link meanwhile, the other host is out of reach (a network
//! partition: its daemon may be up, its link is not). A relay that has sent nothing for
//! [`ALIVE_EVERY`] sends [`LinkMsg::Alive`], so a host whose robots wait (for a host
//! partitioned off on its other side, say) is never taken for one out of reach. The relay then does what it does
//! when the orchestrator says the other host was lost: under `hold`/`bridge` it marks
//! `remote` lost after the last state that reached this host, so `local` holds it and
//! runs on ([`Relay::gave_up`] says so, for the slice's fault report); under `abort` the
//! relay fails, and with it the slice. `silence` is longer than the step deadline of the
//! other host (whose supervisor judges its own robots first: a robot it loses at the cut
//! crosses the link as a notice), so only a link that carries nothing is given up on.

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
use super::link::{Cut, LinkMsg, ALIVE_EVERY};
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
    /// The other host was lost (the orchestrator says so): hold `remote` from what came.
    remote_host_lost: AtomicBool,
    /// `local`'s per-step wait for `remote`'s state (see the module doc).
    waits: Mutex<Reservoir>,
    /// The link went silent and `remote` is held (under `hold`/`bridge`).
    gave_up: Mutex<Option<GaveUp>>,
}

/// The relay gave up on a silent link: `remote` is held from its last state that came.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaveUp {
    /// The robot across the cut, now held, and the cut robot of this host holding it.
    pub remote: usize,
    pub local: usize,
    /// `remote`'s last step that reached this host (`None`: none did).
    pub last_step: Option<u64>,
    /// How long the link carried nothing while `local` waited for it.
    pub silent_secs: f64,
    /// When the relay gave up.
    pub at: Instant,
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
    /// How long `local` may wait for `remote` with nothing coming over the link before
    /// the relay gives up on the link (see the module doc).
    pub silence: Duration,
    /// The loss policy is `hold` or `bridge`: a silent link's robot is held, not an error.
    pub hold: bool,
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

    /// The remote robot's host was lost: `local` holds it from the last state relayed.
    pub fn remote_host_lost(&self) {
        self.shared.remote_host_lost.store(true, Ordering::Release);
    }

    /// Whether (and how) the relay gave up on a silent link and holds `remote`.
    pub fn gave_up(&self) -> Option<GaveUp> {
        self.shared.gave_up.lock().ok().and_then(|g| *g)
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

/// Who is at each end of the cut now: a loss at the cut changes it (see [`relay`]).
struct Ends {
    local: usize,
    remote: usize,
    /// `local`'s side (LEFT/RIGHT index) facing the cut; `remote`'s is the other.
    ls: usize,
    /// `local` is lost and held (no bridge): nothing more to forward or republish.
    local_lost: bool,
    /// `remote` is lost and held: nothing more will come over the link.
    remote_lost: bool,
    /// The last `bridged_at` of `local` sent over the link.
    bridged_sent: u64,
}

impl Ends {
    /// The side of the relay's port (it plays `remote`) that faces `local`.
    fn towards(&self) -> Side {
        if self.ls == 1 {
            Side::Left
        } else {
            Side::Right
        }
    }

    /// `remote`'s neighbours as `wake_after_publish` wants them: `local` only.
    fn neighbour(&self) -> [Option<usize>; 2] {
        let mut nb = [None, None];
        nb[1 - self.ls] = Some(self.local);
        nb
    }
}

/// The relay thread's body.
///
/// A loss at the cut, on the host that saw it (its supervisor marked the cut robot
/// `local` lost on the board, `runtime::loss`): the relay forwards what `local` published,
/// then a [`LinkMsg::Lost`] with the board's `lost_after`; the other host's relay writes
/// it on its board as `remote`'s `lost_after`, so the robot there applies the loss policy
/// from the same step as a neighbour on one host would. Under `hold` that is all. Under
/// `bridge` the lost robot's other neighbour `p` (on the host that lost it) takes its
/// place at the cut: this relay listens to `p` instead (`Port::rebind`), the other one
/// plays `p` instead of the lost robot (a port opened as `p`, linked to its robot), and
/// the two relays carry each robot's `bridged_at` to the other board
/// ([`LinkMsg::Bridged`]), so that the handshake of `agent::process::bridge` runs across
/// the cut as on one host: each robot re-sends its step after seeing the other's, and the
/// re-sent states cross the link like any other.
fn relay(
    session: &Session,
    spec: &RelaySpec,
    shared: &Shared,
    opened: &mpsc::SyncSender<Result<(), String>>,
) -> Result<(), String> {
    let mut r = Relaying::open(session, spec, shared)?;
    let _ = opened.try_send(Ok(()));
    let stopped = || shared.stop.load(Ordering::Acquire);
    while !r.cut.tx.wait_connected(SLICE) {
        if stopped() {
            return Ok(());
        }
    }
    shared.connected.store(true, Ordering::Release);
    loop {
        if stopped() {
            return Ok(());
        }
        r.say_alive()?;
        // `local`'s states first: before a loss notice, every state it published.
        if !r.ends.local_lost && r.forward_local()? {
            continue;
        }
        r.take_remote_host_loss()?;
        r.judge_silence()?;
        match r.next_message()? {
            Next::Done => break,
            Next::Nothing => continue,
            Next::Message(msg) => r.deliver(msg)?,
        }
    }
    if r.ends.local_lost {
        return Ok(());
    }
    r.linger(&stopped)
}

/// What the relay does next, once its own robot's side is forwarded.
enum Next {
    /// Both directions carried every step (or ended with a loss).
    Done,
    /// A wait ended with nothing to deliver.
    Nothing,
    /// Something came over the link.
    Message(LinkMsg),
}

/// A relay at work ([`relay`]'s steps): its board, domain, port and side of the link, its
/// ends, and how far each direction got.
struct Relaying<'a> {
    spec: &'a RelaySpec,
    shared: &'a Shared,
    board: Board,
    domain: Domain,
    cut: Cut,
    port: Port,
    ends: Ends,
    /// Steps of the run, step 0 included.
    all: u64,
    /// Steps forwarded / republished so far (a re-sent step counts once).
    sent: u64,
    got: u64,
    clock: WaitClock,
    /// Since when `local` has waited for `remote` with nothing coming over the link.
    silent_since: Option<Instant>,
    /// When this relay last sent something over the link.
    last_sent: Instant,
}

impl<'a> Relaying<'a> {
    /// The board, the domain, the link and `remote`'s port opened (in that order).
    fn open(session: &Session, spec: &'a RelaySpec, shared: &'a Shared) -> Result<Relaying<'a>, String> {
        let (local, remote) = (spec.local, spec.remote);
        let what = |e: &dyn std::fmt::Display| what(spec, e);
        let board = Board::open(&spec.board).map_err(|e| what(&e))?;
        let domain = Domain::new(&spec.domain).map_err(|e| what(&e))?;
        let cut = Cut::open(session, &spec.run, local, remote).map_err(|e| what(&e))?;
        // Wake me after every publish: `local` checks this before it decides to wake us.
        board.slot(remote).wait_mask.store(wait::ANY, Ordering::SeqCst);
        let port = Port::open(&domain, remote, spec.n_agents).map_err(|e| what(&e))?;
        // The host spawns robots: they must not inherit the relay's descriptors.
        domain.close_on_exec();
        let ends = Ends {
            local,
            remote,
            ls: usize::from(local < remote),
            local_lost: false,
            remote_lost: false,
            bridged_sent: 0,
        };
        Ok(Relaying {
            spec,
            shared,
            board,
            domain,
            cut,
            port,
            ends,
            all: spec.steps + 1,
            sent: 0,
            got: 0,
            clock: WaitClock { forwarded: VecDeque::with_capacity(WaitClock::BOUND) },
            silent_since: None,
            last_sent: Instant::now(),
        })
    }

    fn what(&self, e: &dyn std::fmt::Display) -> String {
        what(self.spec, e)
    }

    /// `Alive` over the link when the relay has sent nothing for [`ALIVE_EVERY`] (and
    /// `local` is not lost: then the other side no longer waits for anything of ours).
    fn say_alive(&mut self) -> Result<(), String> {
        if !self.ends.local_lost && self.last_sent.elapsed() >= ALIVE_EVERY {
            self.cut.tx.send_msg(&LinkMsg::Alive { agent: self.ends.local }).map_err(|e| self.what(&e))?;
            self.last_sent = Instant::now();
        }
        Ok(())
    }

    /// Every state `local` published, over the link; then a loss of `local` as a notice
    /// (true: the relay now listens to the bridge partner, or to nobody), or its
    /// `bridged_at` if it changed.
    fn forward_local(&mut self) -> Result<bool, String> {
        let ends = &mut self.ends;
        while let Some(s) = self.port.receive(ends.towards()).map_err(|e| what(self.spec, &e))? {
            // The clock starts as the state leaves, so the wait includes the send.
            self.clock.forwarded(s.step);
            self.cut.tx.send(&s).map_err(|e| what(self.spec, &e))?;
            self.last_sent = Instant::now();
            self.sent = self.sent.max(s.step + 1);
        }
        let after = self.board.slot(ends.local).lost_after.load(Ordering::Acquire);
        if after != 0 {
            // Written before `lost_after` by the supervisor, as a bridge is.
            let to = self.board.slot(ends.remote).bridge_to[1 - ends.ls].load(Ordering::Acquire);
            // (A bridge partner lost in turn leaves the old `bridge_to`: it is held.)
            let bridge_to = to.checked_sub(1).map(|p| p as usize).filter(|&p| p != ends.local);
            let notice = LinkMsg::Lost { agent: ends.local, after, bridge_to };
            self.cut.tx.send_msg(&notice).map_err(|e| what(self.spec, &e))?;
            match bridge_to {
                Some(p) => {
                    // From the step the two bridge at: `local`'s first unpublished one.
                    self.port.rebind(ends.towards(), p, after - 1).map_err(|e| what(self.spec, &e))?;
                    self.domain.close_on_exec();
                    ends.local = p;
                    ends.bridged_sent = 0;
                }
                None => ends.local_lost = true,
            }
            return Ok(true);
        }
        let at = self.board.slot(ends.local).bridged_at[ends.ls].load(Ordering::SeqCst);
        if at != 0 && at != ends.bridged_sent {
            self.cut.tx.send_msg(&LinkMsg::Bridged { agent: ends.local, at }).map_err(|e| what(self.spec, &e))?;
            ends.bridged_sent = at;
        }
        Ok(false)
    }

    /// The orchestrator said the other host was lost: `remote` is marked lost after its
    /// last state that reached this host.
    fn take_remote_host_loss(&mut self) -> Result<(), String> {
        if !self.ends.remote_lost && self.shared.remote_host_lost.load(Ordering::Acquire) {
            // As a supervisor marks a lost robot: `lost_after` is (steps it published) + 1,
            // here the steps of it that reached this host.
            self.board.slot(self.ends.remote).lost_after.store(self.got + 1, Ordering::SeqCst);
            self.ends.remote_lost = true;
            if !self.ends.local_lost {
                self.port.wake(self.ends.towards()).map_err(|e| self.what(&e))?;
            }
        }
        Ok(())
    }

    /// A link silent for [`RelaySpec::silence`] while `local` waits: `remote` held (hold,
    /// bridge) or the relay failed (abort).
    fn judge_silence(&mut self) -> Result<(), String> {
        let (sent, got) = (self.sent, self.got);
        // `local` published step `sent - 1` and waits for `remote`'s state of it.
        if self.ends.local_lost || self.ends.remote_lost || got >= self.all || sent <= got {
            self.silent_since = None;
            return Ok(());
        }
        let spec = self.spec;
        let Some(silent) = self.silent_since.get_or_insert_with(Instant::now).elapsed().checked_sub(spec.silence)
        else {
            return Ok(());
        };
        let secs = (silent + spec.silence).as_secs_f64();
        let (l, r) = (self.ends.local, self.ends.remote);
        if !spec.hold {
            return Err(self.what(&format!(
                "nothing came over the link for {secs:.1} s while robot {l} waited for robot {r}'s step {}: the other host is out of reach",
                sent - 1
            )));
        }
        // As for a lost host: `remote` is held after its last state that reached us.
        self.board.slot(r).lost_after.store(got + 1, Ordering::SeqCst);
        self.ends.remote_lost = true;
        let g = GaveUp { remote: r, local: l, last_step: got.checked_sub(1), silent_secs: secs, at: Instant::now() };
        if let Ok(mut slot) = self.shared.gave_up.lock() {
            *slot = Some(g);
        }
        eprintln!(
            "relay {l} <-> {r}: nothing came over the link for {secs:.1} s; robot {r} is held from its step {:?}",
            g.last_step
        );
        self.port.wake(self.ends.towards()).map_err(|e| self.what(&e))
    }

    /// What came over the link, else a sliced wait for whichever can come next (lockstep
    /// says which: see the module's doc).
    fn next_message(&mut self) -> Result<Next, String> {
        if let Some(msg) = self.cut.rx.try_recv() {
            return Ok(Next::Message(msg));
        }
        let sent_done = self.ends.local_lost || self.sent >= self.all;
        let got_done = self.ends.remote_lost || self.got >= self.all;
        if sent_done && got_done {
            return Ok(Next::Done);
        }
        if !got_done && (sent_done || self.sent > self.got) {
            // `local` waits for the remote robot's state: it comes over the link.
            return Ok(self.cut.rx.recv_timeout(SLICE).map_or(Next::Nothing, Next::Message));
        }
        match self.port.wait(SLICE) {
            Ok(_) | Err(TransportError::Interrupted { .. }) => Ok(Next::Nothing),
            Err(e) => Err(self.what(&e)),
        }
    }

    /// A message from the other host, delivered on this host's side of the cut.
    fn deliver(&mut self, msg: LinkMsg) -> Result<(), String> {
        // The link carries something: the other host is there.
        self.silent_since = None;
        match msg {
            LinkMsg::State(s) => {
                self.got = self.got.max(s.step + 1);
                if self.ends.local_lost {
                    // Nobody here listens any more; the link is drained all the same.
                    return Ok(());
                }
                self.port.publish_quiet(&s).map_err(|e| self.what(&e))?;
                // As the robot itself would: `local` receives only what this counts.
                self.board.slot(self.ends.remote).published.fetch_max(s.step + 1, Ordering::Release);
                wavechain_agent::process::wake_after_publish(&self.board, &mut self.port, &self.ends.neighbour())
                    .map_err(|e| what(self.spec, &e))?;
                let waited_secs = self.clock.answered(s.step);
                if let Ok(mut w) = self.shared.waits.lock() {
                    w.record(waited_secs);
                }
            }
            LinkMsg::Lost { agent, after, bridge_to } => {
                if let Some(p) = bridge_to {
                    // Play `p` from now on: its port, linked to our robot, is there before
                    // our robot can see the loss and rebind to it.
                    let mut p_port = Port::open(&self.domain, p, self.spec.n_agents).map_err(|e| self.what(&e))?;
                    // From the bridge step: the remote robot's first unpublished one.
                    p_port
                        .rebind(self.ends.towards(), self.ends.local, after.saturating_sub(1))
                        .map_err(|e| self.what(&e))?;
                    self.board.slot(p).wait_mask.store(wait::ANY, Ordering::SeqCst);
                    self.domain.close_on_exec();
                    self.port = p_port;
                    self.board.slot(self.ends.local).bridge_to[self.ends.ls].store(p as u64 + 1, Ordering::SeqCst);
                    self.ends.remote = p;
                    self.cut.rx.from = p;
                } else {
                    self.ends.remote_lost = true;
                }
                self.board.slot(agent).lost_after.store(after, Ordering::SeqCst);
                if !self.ends.local_lost {
                    self.port.wake(self.ends.towards()).map_err(|e| self.what(&e))?;
                }
            }
            LinkMsg::Bridged { agent, at } => {
                self.board.slot(agent).bridged_at[1 - self.ends.ls].store(at, Ordering::SeqCst);
                if !self.ends.local_lost {
                    self.port.wake(self.ends.towards()).map_err(|e| self.what(&e))?;
                }
            }
            // Only that the other host is there (`silent_since` was reset above).
            LinkMsg::Alive { .. } => {}
        }
        Ok(())
    }

    /// Our part is done; stay until `local` has read our last state (dropping the port
    /// could take it away), as a robot lingers for its neighbours.
    fn linger(&mut self, stopped: &dyn Fn() -> bool) -> Result<(), String> {
        self.board.slot(self.ends.remote).status.store(status::DONE, Ordering::Release);
        let until = Instant::now() + LINGER;
        while self.board.slot(self.ends.local).status.load(Ordering::Acquire) < status::DONE
            && Instant::now() < until
            && !stopped()
        {
            match self.port.wait(SLICE) {
                Ok(_) | Err(TransportError::Interrupted { .. }) => {}
                Err(e) => return Err(self.what(&e)),
            }
        }
        Ok(())
    }
}

/// An error of the relay of this cut, naming its robots as the relay was started with.
fn what(spec: &RelaySpec, e: &dyn std::fmt::Display) -> String {
    format!("relay of robots {} <-> {}: {e}", spec.local, spec.remote)
}
