//! `AgentState` across a cut: robot `from` on one host, its neighbour `to` on another.
//!
//! On the wire a state is its 72 bytes in little-endian field order (the same layout as
//! the `repr(C)` struct on a little-endian machine, but spelled out, so hosts of either
//! endianness agree). Publications are `express` (no batching: one sample per step per
//! direction is all a cut carries, and it is latency that counts), reliable and blocking
//! under congestion (a lost sample would stall lockstep), at real-time priority.
//!
//! The link checks the framing only (length, and that the sample's sender is the robot
//! at the other end); whether a state may be used (run, step, finite, flags) is decided by
//! the receiving robot with `AgentState::validate`, exactly as for a local neighbour.
//!
//! Besides states a cut carries three notices ([`LinkMsg`], 24 bytes, told apart from a
//! state by their length): a robot at the cut was lost (what the board says of it on the
//! host that lost it, for the other host's board), a bridge handshake's `bridged_at`, and
//! `Alive`, which a relay sends when it has sent nothing for a while, so that a link that
//! carries nothing means the other host is out of reach, not that its robots wait.
//! They go on the same publication as the states, so they arrive after every state the
//! robot published: a notice never overtakes the last state before a loss. A bridge over
//! a robot at a cut moves the robots at the link's ends, not its key: the key names the
//! cut as assigned, [`LinkRx::from`] says who is at the other end now.

use std::time::{Duration, Instant};

use wavechain_agent::message::AgentState;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use super::{keys, HostError};

/// Bytes of one state on the wire.
pub const STATE_BYTES: usize = 72;

/// Samples a link's subscriber holds before zenoh's receiving thread waits for the robot
/// side (lockstep keeps neighbours within a step of each other; paced runs a few more).
const QUEUE: usize = 64;

pub fn encode_state(s: &AgentState) -> [u8; STATE_BYTES] {
    let mut b = [0u8; STATE_BYTES];
    b[0..8].copy_from_slice(&s.run_id.to_le_bytes());
    b[8..12].copy_from_slice(&s.agent.to_le_bytes());
    b[12..16].copy_from_slice(&s.flags.to_le_bytes());
    b[16..24].copy_from_slice(&s.step.to_le_bytes());
    for (i, v) in s.position.iter().chain(&s.velocity).enumerate() {
        b[24 + 8 * i..32 + 8 * i].copy_from_slice(&v.to_bits().to_le_bytes());
    }
    b
}

/// Bytes of a notice on the wire: kind, robot, two words.
pub const NOTICE_BYTES: usize = 24;
const LOST: u32 = 1;
const BRIDGED: u32 = 2;
const ALIVE: u32 = 3;

/// What a cut carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkMsg {
    State(AgentState),
    /// The sender's cut robot `agent` is lost: its board's `lost_after` (steps it
    /// published + 1), and under `bridge` the sender's robot that takes its place at the
    /// cut (`bridge_to`: the lost robot's other neighbour).
    Lost {
        agent: usize,
        after: u64,
        bridge_to: Option<usize>,
    },
    /// The sender's cut robot `agent` linked to the receiver's at the bridge handshake:
    /// its board's `bridged_at` towards the cut.
    Bridged {
        agent: usize,
        at: u64,
    },
    /// The sender's relay is there, with `agent` at its end of the cut: sent when the
    /// link has carried nothing from it for [`ALIVE_EVERY`] (its robots may be waiting
    /// for a neighbour, across another cut, say).
    Alive {
        agent: usize,
    },
}

/// How often a relay that has nothing else to send says it is there.
pub const ALIVE_EVERY: Duration = Duration::from_millis(200);

impl LinkMsg {
    /// The robot the message speaks for (the sender's robot at the cut).
    pub fn agent(&self) -> usize {
        match self {
            LinkMsg::State(s) => s.agent as usize,
            LinkMsg::Lost { agent, .. } | LinkMsg::Bridged { agent, .. } | LinkMsg::Alive { agent } => *agent,
        }
    }

    pub fn encode(&self) -> Vec<u8> {
        let notice = |kind: u32, agent: usize, a: u64, b: u64| {
            let mut v = Vec::with_capacity(NOTICE_BYTES);
            v.extend_from_slice(&kind.to_le_bytes());
            v.extend_from_slice(&(agent as u32).to_le_bytes());
            v.extend_from_slice(&a.to_le_bytes());
            v.extend_from_slice(&b.to_le_bytes());
            v
        };
        match *self {
            LinkMsg::State(s) => encode_state(&s).to_vec(),
            LinkMsg::Lost { agent, after, bridge_to } => {
                notice(LOST, agent, after, bridge_to.map_or(0, |p| p as u64 + 1))
            }
            LinkMsg::Bridged { agent, at } => notice(BRIDGED, agent, at, 0),
            LinkMsg::Alive { agent } => notice(ALIVE, agent, 0, 0),
        }
    }

    pub fn decode(b: &[u8]) -> Result<LinkMsg, String> {
        if b.len() == STATE_BYTES {
            return decode_state(b).map(LinkMsg::State);
        }
        if b.len() != NOTICE_BYTES {
            return Err(format!("{} bytes, expected {STATE_BYTES} or {NOTICE_BYTES}", b.len()));
        }
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap_or([0; 4]));
        let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap_or([0; 8]));
        let agent = u32_at(4) as usize;
        // A word a notice does not use must be zero: a notice decodes to what encodes
        // to the same bytes, nothing else.
        let spare = |from: usize| -> Result<(), String> {
            match b[from..].iter().all(|x| *x == 0) {
                true => Ok(()),
                false => Err(format!("notice of kind {} with nonzero spare bytes {from}..{NOTICE_BYTES}", u32_at(0))),
            }
        };
        match u32_at(0) {
            LOST => {
                Ok(LinkMsg::Lost { agent, after: u64_at(8), bridge_to: u64_at(16).checked_sub(1).map(|p| p as usize) })
            }
            BRIDGED => spare(16).map(|()| LinkMsg::Bridged { agent, at: u64_at(8) }),
            ALIVE => spare(8).map(|()| LinkMsg::Alive { agent }),
            k => Err(format!("notice of unknown kind {k}")),
        }
    }
}

/// A state from the wire, or why the bytes are not one.
pub fn decode_state(b: &[u8]) -> Result<AgentState, String> {
    if b.len() != STATE_BYTES {
        return Err(format!("{} bytes, expected {STATE_BYTES}", b.len()));
    }
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap_or([0; 8]));
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap_or([0; 4]));
    let f = |i: usize| f64::from_bits(u64_at(24 + 8 * i));
    Ok(AgentState {
        run_id: u64_at(0),
        agent: u32_at(8),
        flags: u32_at(12),
        step: u64_at(16),
        position: [f(0), f(1), f(2)],
        velocity: [f(3), f(4), f(5)],
    })
}

/// The sending end of one direction of a cut.
pub struct LinkTx {
    publisher: Publisher<'static>,
    pub from: usize,
    pub to: usize,
}

impl LinkTx {
    pub fn open(session: &Session, run: &str, from: usize, to: usize) -> Result<LinkTx, HostError> {
        keys::check_name(run)?;
        let key = keys::link(run, from, to);
        let publisher = session
            .declare_publisher(key.clone())
            .express(true)
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .wait()
            .map_err(|e| HostError::zenoh(format!("publisher {key}"), e))?;
        Ok(LinkTx { publisher, from, to })
    }

    pub fn send(&self, state: &AgentState) -> Result<(), HostError> {
        self.send_msg(&LinkMsg::State(*state))
    }

    pub fn send_msg(&self, msg: &LinkMsg) -> Result<(), HostError> {
        self.publisher.put(msg.encode()).wait().map_err(|e| HostError::zenoh("link put", e))
    }

    /// Whether the other end's subscriber is there (zenoh's matching status).
    pub fn connected(&self) -> bool {
        self.publisher.matching_status().wait().map(|m| m.matching()).unwrap_or(false)
    }

    /// Waits at most `timeout` for the other end's subscriber.
    pub fn wait_connected(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while !self.connected() {
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        true
    }
}

/// The receiving end of one direction of a cut.
pub struct LinkRx {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    pub from: usize,
    pub to: usize,
    /// Samples that were not a state of `from` (counted, never delivered).
    pub malformed: u64,
}

impl LinkRx {
    pub fn open(session: &Session, run: &str, from: usize, to: usize) -> Result<LinkRx, HostError> {
        keys::check_name(run)?;
        let key = keys::link(run, from, to);
        let subscriber = session
            .declare_subscriber(key.clone())
            .with(zenoh::handlers::FifoChannel::new(QUEUE))
            .wait()
            .map_err(|e| HostError::zenoh(format!("subscriber {key}"), e))?;
        Ok(LinkRx { subscriber, from, to, malformed: 0 })
    }

    fn take(&mut self, sample: Sample) -> Option<LinkMsg> {
        match LinkMsg::decode(&sample.payload().to_bytes()) {
            Ok(m) if m.agent() == self.from => Some(m),
            _ => {
                self.malformed += 1;
                None
            }
        }
    }

    /// The next well-formed message, waiting at most `timeout`.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Option<LinkMsg> {
        let deadline = Instant::now() + timeout;
        loop {
            let sample = self.subscriber.recv_deadline(deadline).ok().flatten()?;
            if let Some(m) = self.take(sample) {
                return Some(m);
            }
        }
    }

    /// The next well-formed message if one is there.
    pub fn try_recv(&mut self) -> Option<LinkMsg> {
        while let Ok(Some(sample)) = self.subscriber.try_recv() {
            if let Some(m) = self.take(sample) {
                return Some(m);
            }
        }
        None
    }

    /// The next state, waiting at most `timeout` (a notice is malformed here: for links
    /// that carry states only, e.g. the link bench).
    pub fn recv_state_timeout(&mut self, timeout: Duration) -> Option<AgentState> {
        match self.recv_timeout(timeout)? {
            LinkMsg::State(s) => Some(s),
            _ => {
                self.malformed += 1;
                None
            }
        }
    }
}

/// One cut seen from one host: its robot `local` and the neighbour `remote` on the other
/// host, a publication each way.
pub struct Cut {
    pub tx: LinkTx,
    pub rx: LinkRx,
}

impl Cut {
    pub fn open(session: &Session, run: &str, local: usize, remote: usize) -> Result<Cut, HostError> {
        Ok(Cut { tx: LinkTx::open(session, run, local, remote)?, rx: LinkRx::open(session, run, remote, local)? })
    }
}

#[cfg(test)]
mod tests {
    use super::super::session::{free_local_endpoint, SessionSpec};
    use super::*;

    #[test]
    fn states_round_trip_bit_for_bit() {
        let mut s = AgentState::new(
            u64::MAX - 3,
            49,
            123_456_789_012,
            [0.1 + 0.2, -0.0, f64::NAN],
            [1e-310, f64::INFINITY, -1.5],
        );
        s.flags = 0b1010;
        let b = encode_state(&s);
        let back = decode_state(&b).expect("decode");
        assert_eq!((back.run_id, back.agent, back.flags, back.step), (s.run_id, s.agent, s.flags, s.step));
        for (x, y) in s.position.iter().chain(&s.velocity).zip(back.position.iter().chain(&back.velocity)) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert!(decode_state(&b[..71]).is_err());
        assert!(decode_state(&[0u8; 73]).is_err());
    }

    #[test]
    fn a_cut_carries_states_both_ways_in_order() {
        let ep = free_local_endpoint().expect("port");
        let a = SessionSpec { listen: vec![ep.clone()], ..Default::default() }.open().expect("host a");
        let b =
            SessionSpec { connect: vec![ep], connect_deadline: Some(Duration::from_secs(10)), ..Default::default() }
                .open()
                .expect("host b");
        // Robot 49 on host a, robot 50 on host b.
        let mut left = Cut::open(&a, "r1", 49, 50).expect("cut a");
        let mut right = Cut::open(&b, "r1", 50, 49).expect("cut b");
        // Another run's link on the same keys' neighbourhood must not leak in.
        let stray = LinkTx::open(&a, "r2", 49, 50).expect("stray");
        let t = Duration::from_secs(20);
        assert!(left.tx.wait_connected(t) && right.tx.wait_connected(t), "links never matched");
        for k in 0..200u64 {
            let x = k as f64 * 0.1;
            stray.send(&AgentState::new(2, 49, k, [9.0; 3], [9.0; 3])).expect("stray send");
            left.tx.send(&AgentState::new(1, 49, k, [x, 0.0, 0.0], [0.0; 3])).expect("send a");
            right.tx.send(&AgentState::new(1, 50, k, [-x, 0.0, 0.0], [0.0; 3])).expect("send b");
            let got_b = right.rx.recv_state_timeout(t).expect("b receives");
            let got_a = left.rx.recv_state_timeout(t).expect("a receives");
            assert_eq!((got_b.agent, got_b.step, got_b.position[0].to_bits(), got_b.run_id), (49, k, x.to_bits(), 1));
            assert_eq!((got_a.agent, got_a.step, got_a.position[0].to_bits()), (50, k, (-x).to_bits()));
        }
        // A sample claiming to be from another robot is not delivered, and is counted.
        LinkTx::open(&a, "r1", 49, 50).expect("tx").send(&AgentState::new(1, 7, 0, [0.0; 3], [0.0; 3])).expect("send");
        assert!(right.rx.recv_timeout(Duration::from_millis(500)).is_none());
        assert_eq!(right.rx.malformed, 1);
        assert!(left.rx.try_recv().is_none());
        // Notices come in order with the states, from the robot at the other end.
        let lost = LinkMsg::Lost { agent: 49, after: 201, bridge_to: Some(48) };
        left.tx.send(&AgentState::new(1, 49, 200, [0.0; 3], [0.0; 3])).expect("send");
        left.tx.send_msg(&lost).expect("send lost");
        assert_eq!(right.rx.recv_state_timeout(t).map(|s| s.step), Some(200));
        assert_eq!(right.rx.recv_timeout(t), Some(lost));
        right.rx.from = 48;
        left.tx.send_msg(&LinkMsg::Bridged { agent: 48, at: 201 }).expect("send bridged");
        assert_eq!(right.rx.recv_timeout(t), Some(LinkMsg::Bridged { agent: 48, at: 201 }));
    }

    #[test]
    fn notices_round_trip_and_bad_bytes_are_refused() {
        for m in [
            LinkMsg::Lost { agent: 7, after: 151, bridge_to: None },
            LinkMsg::Lost { agent: 0, after: u64::MAX, bridge_to: Some(0) },
            LinkMsg::Bridged { agent: 1999, at: 3 },
            LinkMsg::Alive { agent: 12 },
        ] {
            let b = m.encode();
            assert_eq!(b.len(), NOTICE_BYTES);
            assert_eq!(LinkMsg::decode(&b), Ok(m));
        }
        let mut b = LinkMsg::Bridged { agent: 1, at: 3 }.encode();
        b[0] = 9;
        assert!(LinkMsg::decode(&b).is_err());
        let mut b = LinkMsg::Alive { agent: 1 }.encode();
        b[20] = 1;
        assert!(LinkMsg::decode(&b).is_err_and(|e| e.contains("spare")));
        assert!(LinkMsg::decode(&[0u8; 23]).is_err());
    }
}
