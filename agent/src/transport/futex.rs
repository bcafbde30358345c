//! The futex flavour of the wake events ([`super::EventMechanism::Futex`]): one shared
//! segment per run, `/dev/shm/<prefix>wakes`, holding a wake word per robot and the
//! robots' readiness reports, instead of an iceoryx2 event service per robot and one for
//! readiness.
//!
//! Why: at N = 1000 on 2 cores a robot's user-space time per step goes mostly to cold
//! caches and TLB misses after its context switch, and iceoryx2's event ports are a
//! large share of what it would touch: the notifier's bookkeeping of its
//! listeners (their dynamic config), the listener's event bit set and semaphore, a
//! deadline read from the clock per wait, in three services' mappings a robot. Here a
//! wake is one atomic add on one cache line of one mapping and, only when the robot
//! sleeps, one `futex` syscall; the wait is one `futex` syscall with a relative timeout.
//! Start-up needs three services a robot instead of seven (no wake event of its own or
//! of its two neighbours) and no ready event.
//!
//! # The wake word, an event count
//!
//! Bits 1..32 count wakes (wrapping); bit 0 says "its robot is asleep, or about to be".
//! Only the robot sets and clears bit 0; wakers only add 2. A robot remembers the count
//! it consumed last (`seen`):
//!
//! * wake: `fetch_add(2)`; if bit 0 was set, `FUTEX_WAKE`;
//! * wait: if the count differs from `seen`, a wake is pending: consume it. Else set bit 0
//!   (a compare-exchange; its failure means a wake came in: consume it) and `FUTEX_WAIT`
//!   while the word still holds that value. A wake between the load and the sleep changes
//!   the word, so the kernel refuses to sleep (EAGAIN): no wake is lost, whatever the
//!   interleaving. Bit 0 is cleared on the way out.
//!
//! The wait-mask protocol above this (`agent::process::wake`) decides *whether* to wake;
//! this decides *how*, and that a wake sent before the sleep is never missed.
//!
//! # Readiness
//!
//! A robot that has opened its ports sets its `ready` word, adds one to the header's
//! `ready_count` and wakes it; the orchestrator sleeps on `ready_count` and scans the
//! robots it has not seen ready yet whenever it moves.
//!
//! # Life cycle
//!
//! The orchestrator creates the segment (`O_EXCL`: a domain belongs to one run) with the
//! services and removes its name when [`super::ChainServices`] drops; robots map it in
//! [`super::Port::open`] and keep the mapping (valid after the name is gone). A killed
//! orchestrator's segment goes with the domain's other files: its name carries the
//! domain's prefix, and the last robot out removes every such file once no node is left
//! (`remove_domain_if_unused`).

use std::fs::{File, OpenOptions};
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

use memmap2::MmapRaw;
use rustix::io::Errno;
use rustix::thread::futex;

use super::wait::{WaitError, Waited};
use super::{Domain, TransportError};

/// "wcwakes1" in ASCII.
const MAGIC: u64 = 0x7763_7761_6b65_7331;

/// Bit 0 of a wake word: its robot sleeps (or is about to).
const SLEEPER: u32 = 1;
/// One wake adds this (the count lives in bits 1..32).
const ONE_WAKE: u32 = 2;

/// A futex wait's relative timeout: `d`, or the longest one for a `d` past `i64`
/// seconds (rustix's conversion fails only there). The one copy of it, for the board's
/// release word too.
pub(crate) fn timeout(d: Duration) -> futex::Timespec {
    futex::Timespec::try_from(d).unwrap_or(futex::Timespec { tv_sec: i64::MAX, tv_nsec: 999_999_999 })
}

/// The segment's first cache line.
#[repr(C, align(64))]
struct Header {
    magic: AtomicU64,
    n_agents: AtomicU64,
    /// Robots that reported ready; the orchestrator sleeps on it.
    ready_count: AtomicU32,
}

/// One robot's cache line: written by its two neighbours (and the orchestrator) at every
/// wake, so no two robots' words share a line.
#[repr(C, align(64))]
struct Word {
    wake: AtomicU32,
    /// 1 once the robot's ports exist.
    ready: AtomicU32,
}

const _: () = assert!(std::mem::size_of::<Header>() == 64 && std::mem::size_of::<Word>() == 64);

fn path_of(domain: &Domain) -> PathBuf {
    PathBuf::from(format!("/dev/shm/{}wakes", domain.prefix()))
}

fn bytes_for(n_agents: usize) -> usize {
    std::mem::size_of::<Header>() + n_agents * std::mem::size_of::<Word>()
}

/// A mapping of a run's wake segment.
pub(super) struct Wakes {
    map: MmapRaw,
    n_agents: usize,
    /// Set on the orchestrator's mapping: its drop removes the name.
    owned: Option<PathBuf>,
}

// SAFETY: the mapping is plain shared memory whose every field is accessed through
// atomics; the mapping itself never moves while `Wakes` lives.
unsafe impl Send for Wakes {}
// SAFETY: as for `Send`: shared references touch the mapping through atomics only.
unsafe impl Sync for Wakes {}

impl Wakes {
    /// Creates the segment of `domain` for `n_agents` robots (every word 0). Fails if it
    /// exists.
    pub(super) fn create(domain: &Domain, n_agents: usize) -> Result<Wakes, TransportError> {
        let path = path_of(domain);
        let err = |e: std::io::Error| TransportError::CreateService {
            service: path.display().to_string(),
            detail: e.to_string(),
        };
        let file = OpenOptions::new().read(true).write(true).create_new(true).mode(0o600).open(&path).map_err(err)?;
        // From here on the name is ours: removed again if the rest fails (`owned`).
        let made = |file: File| -> std::io::Result<MmapRaw> {
            file.set_len(bytes_for(n_agents) as u64)?;
            MmapRaw::map_raw(&file)
        };
        let map = match made(file) {
            Ok(m) => m,
            Err(e) => {
                let _ = std::fs::remove_file(&path);
                return Err(err(e));
            }
        };
        let wakes = Wakes { map, n_agents, owned: Some(path) };
        wakes.header().n_agents.store(n_agents as u64, Ordering::Relaxed);
        // Last, with release: a robot that sees the magic sees the rest.
        wakes.header().magic.store(MAGIC, Ordering::Release);
        Ok(wakes)
    }

    /// Maps the segment of `domain`, made for `n_agents` robots; robot `agent` asks.
    pub(super) fn open(domain: &Domain, agent: usize, n_agents: usize) -> Result<Wakes, TransportError> {
        let path = path_of(domain);
        let err = |detail: String| TransportError::OpenService { service: path.display().to_string(), agent, detail };
        let file = OpenOptions::new().read(true).write(true).open(&path).map_err(|e| err(e.to_string()))?;
        let len = file.metadata().map_err(|e| err(e.to_string()))?.len();
        if len != bytes_for(n_agents) as u64 {
            return Err(err(format!("{len} bytes, not the {} of {n_agents} robots", bytes_for(n_agents))));
        }
        let map = MmapRaw::map_raw(&file).map_err(|e| err(e.to_string()))?;
        let wakes = Wakes { map, n_agents, owned: None };
        let h = wakes.header();
        if h.magic.load(Ordering::Acquire) != MAGIC || h.n_agents.load(Ordering::Relaxed) != n_agents as u64 {
            return Err(err("not a wake segment of this chain".into()));
        }
        Ok(wakes)
    }

    fn header(&self) -> &Header {
        // SAFETY: the mapping is at least `bytes_for(n)` long, page aligned, and holds only
        // atomics (any bit pattern is valid); it lives as long as `self`.
        unsafe { &*(self.map.as_ptr() as *const Header) }
    }

    fn word(&self, agent: usize) -> &Word {
        // Release-mode check: an index past the segment would touch memory of someone else.
        assert!(agent < self.n_agents, "wake word {agent} of {}", self.n_agents);
        // SAFETY: in bounds (above); as for `header`.
        unsafe { &*(self.map.as_ptr().add(std::mem::size_of::<Header>()) as *const Word).add(agent) }
    }

    /// Wakes robot `agent`: one more wake on its word, and the kernel's wake if it sleeps.
    pub(super) fn wake(&self, agent: usize) {
        let word = &self.word(agent).wake;
        if word.fetch_add(ONE_WAKE, Ordering::Release) & SLEEPER != 0 {
            // A shared futex (the word is in a file mapping of other processes). Its only
            // errors, EFAULT and EINVAL, would mean an unmapped or misaligned word, which
            // the mapping and `Word`'s alignment rule out.
            let _ = futex::wake(word, futex::Flags::empty(), 1);
        }
    }

    /// Robot `agent` reports its ports open.
    pub(super) fn report_ready(&self, agent: usize) {
        self.word(agent).ready.store(1, Ordering::Release);
        let count = &self.header().ready_count;
        count.fetch_add(1, Ordering::Release);
        // As in `wake`, no error to expect; the orchestrator's wait is in slices anyway.
        let _ = futex::wake(count, futex::Flags::empty(), u32::MAX);
    }

    fn ready_count(&self) -> u32 {
        self.header().ready_count.load(Ordering::Acquire)
    }

    fn is_ready(&self, agent: usize) -> bool {
        self.word(agent).ready.load(Ordering::Acquire) != 0
    }
}

impl Drop for Wakes {
    fn drop(&mut self) {
        if let Some(path) = &self.owned {
            // NotFound: a stale-domain sweep got there first; nothing else to do either way.
            let _ = std::fs::remove_file(path);
        }
    }
}

/// A robot's end of the wake segment: it waits on its own word and wakes its
/// neighbours' (which a bridge re-points).
pub(super) struct RobotWakes {
    wakes: Wakes,
    agent: usize,
    neighbours: [Option<usize>; 2],
    /// The wake count consumed last (bits 1..32 of the word).
    seen: u32,
}

impl RobotWakes {
    pub(super) fn open(
        domain: &Domain,
        agent: usize,
        n_agents: usize,
        neighbours: [Option<usize>; 2],
    ) -> Result<RobotWakes, TransportError> {
        let wakes = Wakes::open(domain, agent, n_agents)?;
        let seen = wakes.word(agent).wake.load(Ordering::Acquire) & !SLEEPER;
        Ok(RobotWakes { wakes, agent, neighbours, seen })
    }

    pub(super) fn report_ready(&self) {
        self.wakes.report_ready(self.agent);
    }

    /// Wakes the neighbour on side index `side` (0 left, 1 right), if there is one.
    pub(super) fn wake_side(&self, side: usize) {
        if let Some(nb) = self.neighbours[side] {
            self.wakes.wake(nb);
        }
    }

    pub(super) fn rebind(&mut self, side: usize, other: usize) {
        self.neighbours[side] = Some(other);
    }

    /// Consumes pending wakes without blocking; true if there were any.
    pub(super) fn try_wait(&mut self) -> bool {
        let value = self.wakes.word(self.agent).wake.load(Ordering::Acquire);
        consume(&mut self.seen, value)
    }

    /// One wait: a wake consumed (pending, or arriving within `timeout`), the timeout
    /// run out, or an early return without a wake. No clock is read: the kernel keeps
    /// the relative timeout, and says when it ran out.
    pub(super) fn timed_wait(&mut self, timeout: Duration) -> Result<Waited, WaitError> {
        let (word, seen) = (&self.wakes.word(self.agent).wake, &mut self.seen);
        let value = word.load(Ordering::Acquire);
        if consume(seen, value) {
            return Ok(Waited::Woken);
        }
        let asleep = value | SLEEPER;
        if value & SLEEPER == 0 {
            // Fails only if a waker added to the word since the load: that wake is ours.
            if let Err(now) = word.compare_exchange(value, asleep, Ordering::AcqRel, Ordering::Acquire) {
                return Ok(if consume(seen, now) { Waited::Woken } else { Waited::Early });
            }
        }
        let slept = futex::wait(word, futex::Flags::empty(), asleep, Some(&self::timeout(timeout)));
        // Awake (whatever the reason): no waker needs to make the syscall any more.
        let now = word.fetch_and(!SLEEPER, Ordering::AcqRel);
        match slept {
            // A wake that came with the signal stays pending for the next wait.
            Err(Errno::INTR) => Err(WaitError::Interrupted),
            // Woken, the word changed before the sleep (EAGAIN), or the time ran out with a
            // wake just in: the word tells.
            Ok(()) | Err(Errno::AGAIN) | Err(Errno::TIMEDOUT) if consume(seen, now) => Ok(Waited::Woken),
            Err(Errno::TIMEDOUT) => Ok(Waited::TimedOut),
            Ok(()) | Err(Errno::AGAIN) => Ok(Waited::Early),
            Err(e) => Err(WaitError::Other(format!("futex wait: {e}"))),
        }
    }
}

/// Consumes a pending wake if the count in `value` moved past `seen`.
fn consume(seen: &mut u32, value: u32) -> bool {
    let count = value & !SLEEPER;
    if count == *seen {
        return false;
    }
    *seen = count;
    true
}

/// The orchestrator's end: creates the segment, wakes any robot, collects readiness.
pub(super) struct ChainWakes {
    wakes: Wakes,
    /// `ready_count` as of the last scan.
    counted: u32,
    /// Robots not seen ready yet (a scan looks at these only).
    unseen: Vec<usize>,
}

impl ChainWakes {
    pub(super) fn create(domain: &Domain, n_agents: usize) -> Result<ChainWakes, TransportError> {
        Ok(ChainWakes { wakes: Wakes::create(domain, n_agents)?, counted: 0, unseen: (0..n_agents).collect() })
    }

    pub(super) fn wake(&self, agent: usize) {
        self.wakes.wake(agent);
    }

    /// Reports each robot newly seen ready; with `timeout`, first sleeps up to that long
    /// unless a report came in since the last call.
    pub(super) fn drain_ready(
        &mut self,
        timeout: Option<Duration>,
        mark: &mut dyn FnMut(usize),
    ) -> Result<(), TransportError> {
        if let Some(t) = timeout {
            if self.wakes.ready_count() == self.counted {
                let max = self::timeout(t);
                match futex::wait(&self.wakes.header().ready_count, futex::Flags::empty(), self.counted, Some(&max)) {
                    Ok(()) | Err(Errno::AGAIN) | Err(Errno::TIMEDOUT) | Err(Errno::INTR) => {}
                    Err(e) => {
                        return Err(TransportError::Wait {
                            agent: None,
                            detail: format!("ready count: futex wait: {e}"),
                        })
                    }
                }
            }
        }
        let count = self.wakes.ready_count();
        if count != self.counted {
            self.counted = count;
            let wakes = &self.wakes;
            self.unseen.retain(|&j| {
                let ready = wakes.is_ready(j);
                if ready {
                    mark(j);
                }
                !ready
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn domain() -> Domain {
        Domain::with_events(&Domain::unique_tag("futex-"), super::super::EventMechanism::Futex).unwrap()
    }

    #[test]
    fn a_wake_before_the_wait_is_not_lost_and_is_consumed_once() {
        let d = domain();
        let mut chain = ChainWakes::create(&d, 3).unwrap();
        let mut robot = RobotWakes::open(&d, 1, 3, [Some(0), Some(2)]).unwrap();
        let left = RobotWakes::open(&d, 0, 3, [None, Some(1)]).unwrap();
        assert!(!robot.try_wait());
        left.wake_side(1);
        left.wake_side(1);
        // Two wakes, one wait consumes both; a second wait times out.
        assert!(matches!(robot.timed_wait(Duration::from_secs(5)), Ok(Waited::Woken)));
        assert!(matches!(robot.timed_wait(Duration::from_millis(20)), Ok(Waited::TimedOut)));
        chain.wake(1);
        assert!(robot.try_wait());
        assert!(!robot.try_wait());
        // Readiness: each robot once, whatever the order.
        let mut seen = Vec::new();
        robot.report_ready();
        chain.drain_ready(Some(Duration::from_secs(5)), &mut |j| seen.push(j)).unwrap();
        left.report_ready();
        chain.drain_ready(None, &mut |j| seen.push(j)).unwrap();
        chain.drain_ready(Some(Duration::from_millis(10)), &mut |j| seen.push(j)).unwrap();
        assert_eq!(seen, [1, 0]);
        drop((robot, left));
        drop(chain);
        assert!(!path_of(&d).exists(), "the orchestrator's drop removes the segment");
    }

    #[test]
    fn a_sleeping_robot_is_woken_from_another_thread() {
        let d = domain();
        let chain = ChainWakes::create(&d, 2).unwrap();
        let mut robot = RobotWakes::open(&d, 0, 2, [None, Some(1)]).unwrap();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            chain.wake(0);
            chain
        });
        let woken = robot.timed_wait(Duration::from_secs(10));
        assert!(matches!(woken, Ok(Waited::Woken)), "woken, not timed out");
        drop(t.join().unwrap());
    }

    #[test]
    fn a_segment_of_another_size_or_none_is_refused() {
        let d = domain();
        assert!(matches!(Wakes::open(&d, 0, 4), Err(TransportError::OpenService { .. })));
        let _chain = ChainWakes::create(&d, 4).unwrap();
        assert!(matches!(Wakes::open(&d, 0, 5), Err(TransportError::OpenService { .. })));
        assert!(matches!(ChainWakes::create(&d, 4), Err(TransportError::CreateService { .. })));
        assert!(Wakes::open(&d, 0, 4).is_ok());
    }
}
