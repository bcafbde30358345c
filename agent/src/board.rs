//! The run board: one file-backed shared mapping per run that the orchestrator creates
//! before spawning and every robot maps. It carries what is not neighbour-to-neighbour
//! traffic: the run's constants, each robot's parameters and start state, the leaders'
//! replay tables, the control words the orchestrator writes (step budget, stop), each
//! robot's live status and counters, and the recording.
//!
//! Why a file and not a topic: the recording must survive a robot's crash (the page
//! cache keeps what a SIGKILLed process wrote), the orchestrator must not hold thousands
//! of subscriber ports (file descriptors, see the design note), and a robot writing its
//! own slot costs no syscall. Every robot writes only its own slot and its own records;
//! the orchestrator writes only the header's control words and, before spawning, the
//! parameters. The layout (`#[repr(C)]` types, checked at compile time, versioned by a
//! hash of itself) is in [`crate::protocol::layout`]; after creation every word another
//! process may write is an atomic, so no reference this module hands out aliases a plain
//! write.

use std::fs::OpenOptions;
use std::path::Path;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Duration;

use memmap2::MmapRaw;
use rustix::thread::futex;

use crate::integrate::Kinematics;
use crate::metrics::{AgentMetrics, Windows};
pub use crate::protocol::layout::{
    loss, status, wait, AtomicKinematics, AtomicLegParams, AtomicMetrics, FaultRecord, Header, LegParams, RecordEntry,
    ReplayEntry, Slot, MAX_LEGS,
};
use crate::protocol::LAYOUT_VERSION;

const MAGIC: u64 = 0x7761_7665_6368_6169; // "wavechai"

/// The shared mapping.
pub struct Board {
    map: MmapRaw,
    n: usize,
    steps: usize,
    frames: usize,
    faults: usize,
    /// The regions' offsets, computed (with checked arithmetic) once at create or open.
    layout: Layout,
    /// The memfd of an anonymous board, held open so that others can open it by path.
    anonymous: Option<std::fs::File>,
}

// SAFETY: the board is plain shared memory; after `create` every field that any process
// writes is an atomic, and the others are never written again (see `protocol::layout`).
unsafe impl Send for Board {}
// SAFETY: as for `Send`: shared references only read plain fields or use atomics.
unsafe impl Sync for Board {}

#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    #[error("run board {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("run board {path} is not a wavechain run board (bad magic number)")]
    NotABoard { path: String },
    #[error("run board {path} is truncated: {len} bytes, its header needs {need}")]
    Truncated { path: String, len: usize, need: usize },
    #[error("run board {path} has layout version {found:016x}, this robot reads {expected:016x}: the orchestrator and the robots lay the board out differently")]
    OtherVersion { path: String, found: u64, expected: u64 },
    #[error("run board {path}: header field `{key}` = {value} is out of range")]
    BadHeader { path: String, key: &'static str, value: u64 },
    #[error("run board {path}: a header of {n} robots, {steps} steps, {frames} frames and {faults} fault records does not fit in memory (a corrupt or foreign header)")]
    Oversized { path: String, n: usize, steps: usize, frames: usize, faults: usize },
    #[error("run board {path}: robot {agent}'s fault records {first}+{count} lie outside the board's {faults}")]
    BadFaultRange { path: String, agent: usize, first: u64, count: u64, faults: u64 },
    #[error("the run board is for law id {theirs:016x}, this robot was told law `{mine}` (id {mine_id:016x}): the spawn line and the board disagree")]
    OtherLaw { mine: String, mine_id: u64, theirs: u64 },
}

/// Byte offsets of the regions, and the total size.
#[derive(Debug, Clone, Copy)]
struct Layout {
    slots: usize,
    replay: usize,
    faults: usize,
    records: usize,
    total: usize,
}

/// The regions' offsets for these counts, or `None` if any size overflows `usize` (a
/// corrupt or foreign header: its counts must not wrap past the length check).
fn checked_layout(n: usize, steps: usize, frames: usize, faults: usize) -> Option<Layout> {
    let bytes = |count: usize, size: usize| count.checked_mul(size);
    let slots = std::mem::size_of::<Header>();
    let replay = slots.checked_add(bytes(n, std::mem::size_of::<Slot>())?)?;
    let fault =
        replay.checked_add(bytes(steps.checked_add(1)?.checked_mul(2)?, std::mem::size_of::<ReplayEntry>())?)?;
    let records = fault.checked_add(bytes(faults, std::mem::size_of::<FaultRecord>())?)?;
    let total = records.checked_add(bytes(n.checked_mul(frames)?, std::mem::size_of::<RecordEntry>())?)?;
    Some(Layout { slots, replay, faults: fault, records, total })
}

/// What the orchestrator fills the board with.
pub struct BoardInit<'a> {
    pub run_id: u64,
    pub steps: u64,
    pub record_stride: u64,
    pub frames: u64,
    pub dt_secs: f64,
    pub gain: f64,
    pub windows: Windows,
    pub wait_slice_ms: u64,
    pub start: &'a [Kinematics],
    pub forcing: &'a [[f64; 3]],
    pub targets: &'a [[f64; 3]],
    /// The two leaders' plans at every step 0..=steps.
    pub replay: [&'a [Kinematics]; 2],
    /// Step-exact fault records, sorted by robot.
    pub faults: &'a [FaultRecord],
    pub on_neighbor_loss: u64,
    pub paced_ns_per_step: u64,
    pub feedback: FeedbackInit,
    /// Per leg: hand-over step, then each robot's (forcing, target). At most [`MAX_LEGS`].
    pub legs: &'a [(u64, Vec<LegParams>)],
    /// Per robot: forcing with a spacing-2 link on the left, right, both (bridge policy).
    pub bridge_forcing: &'a [[[f64; 3]; 3]],
    /// [`crate::law::LawSpec::id`] of the run's follower law.
    pub law_id: u64,
}

/// Post-arrival feedback settings for the robots (see [`crate::feedback`]).
pub type FeedbackInit = crate::feedback::Settings;

impl Board {
    /// Create (or replace) the board file and fill in everything but the live fields.
    pub fn create(path: &Path, init: &BoardInit) -> Result<Board, BoardError> {
        let io = |source| BoardError::Io { path: path.display().to_string(), source };
        let file = OpenOptions::new().read(true).write(true).create(true).truncate(true).open(path).map_err(io)?;
        Board::fill(file, path, init, false)
    }

    /// Create a board with no name in any file system: a memfd this process holds open,
    /// which other processes open as `/proc/<pid>/fd/<fd>` (the returned path) while this
    /// process lives. Its memory goes with the last process that maps it, however they
    /// end, so no file of it can outlive a killed orchestrator.
    pub fn create_anonymous(name: &str, init: &BoardInit) -> Result<(Board, std::path::PathBuf), BoardError> {
        let io = |source: std::io::Error| BoardError::Io { path: format!("memfd {name}"), source };
        let fd = rustix::fs::memfd_create(name, rustix::fs::MemfdFlags::CLOEXEC).map_err(|e| io(e.into()))?;
        let path = std::path::PathBuf::from(format!(
            "/proc/{}/fd/{}",
            std::process::id(),
            std::os::fd::AsRawFd::as_raw_fd(&fd)
        ));
        let board = Board::fill(std::fs::File::from(fd), &path, init, true)?;
        Ok((board, path))
    }

    /// Whether the board has no name of its own ([`Board::create_anonymous`]).
    pub fn is_anonymous(&self) -> bool {
        self.anonymous.is_some()
    }

    fn fill(file: std::fs::File, path: &Path, init: &BoardInit, anonymous: bool) -> Result<Board, BoardError> {
        let n = init.start.len();
        let (steps, frames, faults) = (init.steps as usize, init.frames as usize, init.faults.len());
        let l = checked_layout(n, steps, frames, faults).ok_or_else(|| BoardError::Oversized {
            path: path.display().to_string(),
            n,
            steps,
            frames,
            faults,
        })?;
        let total = l.total;
        let io = |source| BoardError::Io { path: path.display().to_string(), source };
        file.set_len(total as u64).map_err(io)?;
        let map = MmapRaw::map_raw(&file).map_err(io)?;
        let anonymous = anonymous.then_some(file);
        let board = Board { map, n, steps, frames, faults, layout: l, anonymous };
        let feedback = &init.feedback;
        // SAFETY: fresh zeroed mapping of the right size; nothing else maps it yet. These
        // are the only plain writes to the board; everything written later is atomic.
        unsafe {
            let h = board.map.as_mut_ptr() as *mut Header;
            h.write(Header {
                magic: MAGIC,
                version: LAYOUT_VERSION,
                law_id: init.law_id,
                run_id: init.run_id,
                n_agents: n as u64,
                steps: init.steps,
                record_stride: init.record_stride,
                frames: init.frames,
                dt_secs: init.dt_secs,
                gain: init.gain,
                windows: init.windows,
                wait_slice_ms: init.wait_slice_ms,
                orchestrator_pid: u64::from(std::process::id()),
                on_neighbor_loss: init.on_neighbor_loss,
                fault_count: faults as u64,
                paced_ns_per_step: init.paced_ns_per_step,
                feedback_from_step: feedback.from_step,
                damping_weight: feedback.damping_weight,
                absorbing: u64::from(feedback.absorbing),
                c_over_h: feedback.c_over_h,
                absorb_offset: feedback.absorb_offset,
                n_legs: AtomicU64::new(init.legs.len().clamp(1, MAX_LEGS) as u64),
                handover_steps: std::array::from_fn(|i| {
                    AtomicU64::new(match init.legs.get(i) {
                        Some(l) => l.0,
                        None if i == 0 => 0,
                        None => u64::MAX,
                    })
                }),
                budget: AtomicU64::new(0),
                stop: AtomicU64::new(0),
                release_mono_ns: AtomicU64::new(0),
            });
            for j in 0..n {
                let first = init.faults.partition_point(|f| (f.agent as usize) < j);
                let count = init.faults[first..].iter().take_while(|f| f.agent as usize == j).count();
                let leg0 = LegParams { forcing: init.forcing[j], target: init.targets[j] };
                board.slot_ptr(j).write(Slot {
                    start: init.start[j],
                    legs: std::array::from_fn(|i| AtomicLegParams::new(&init.legs.get(i).map_or(leg0, |l| l.1[j]))),
                    bridge_forcing: init.bridge_forcing.get(j).copied().unwrap_or([[0.0; 3]; 3]),
                    fault_first: first as u64,
                    fault_count: count as u64,
                    status: AtomicU64::new(status::SPAWNED),
                    pid: AtomicU64::new(0),
                    progress: AtomicU64::new(0),
                    rejected: AtomicU64::new(0),
                    stale: AtomicU64::new(0),
                    dropped: AtomicU64::new(0),
                    published: AtomicU64::new(0),
                    lost_after: AtomicU64::new(0),
                    wait_mask: AtomicU64::new(0),
                    bridge_to: [AtomicU64::new(0), AtomicU64::new(0)],
                    bridged_at: [AtomicU64::new(0), AtomicU64::new(0)],
                    wait_timeouts: AtomicU64::new(0),
                    peak_rss_kib: AtomicU64::new(0),
                    services_ready: AtomicU32::new(0),
                    reserved: 0,
                    state: AtomicKinematics::new(&init.start[j]),
                    metrics: AtomicMetrics::new(&AgentMetrics::new()),
                });
            }
            for (side, table) in init.replay.iter().enumerate() {
                let dst = board.replay_ptr(side);
                for (i, e) in table.iter().take(steps + 1).enumerate() {
                    dst.add(i).write(AtomicKinematics::new(e));
                }
            }
            std::ptr::copy_nonoverlapping(init.faults.as_ptr(), board.fault_ptr(), faults);
            // The records region stays zero: all-zero bits are 0.0 in every AtomicVec3.
        }
        Ok(board)
    }

    /// Map an existing board (a robot process does this once at start). A file that is
    /// not a board, is truncated, or has another layout version is refused with a
    /// clear error before anything else is read.
    pub fn open(path: &Path) -> Result<Board, BoardError> {
        let name = || path.display().to_string();
        let io = |source| BoardError::Io { path: name(), source };
        let file = OpenOptions::new().read(true).write(true).open(path).map_err(io)?;
        let map = MmapRaw::map_raw(&file).map_err(io)?;
        let need = std::mem::size_of::<Header>();
        if map.len() < need {
            return Err(BoardError::Truncated { path: name(), len: map.len(), need });
        }
        // The header's first words, read before any reference to it exists: only once the
        // version matches is the rest known to be laid out as `Header` says.
        // SAFETY: in bounds (checked above), aligned (page-aligned mapping).
        let word = |i: usize| unsafe { std::ptr::read_volatile((map.as_ptr() as *const u64).add(i)) };
        if word(0) != MAGIC {
            return Err(BoardError::NotABoard { path: name() });
        }
        if word(1) != LAYOUT_VERSION {
            return Err(BoardError::OtherVersion { path: name(), found: word(1), expected: LAYOUT_VERSION });
        }
        // SAFETY: size and version checked; the header's plain fields were written before
        // any robot existed and are never written again.
        let h = unsafe { &*(map.as_ptr() as *const Header) };
        let count = |key: &'static str, v: u64| {
            usize::try_from(v).map_err(|_| BoardError::BadHeader { path: name(), key, value: v })
        };
        let (n, steps, frames, faults) = (
            count("n_agents", h.n_agents)?,
            count("steps", h.steps)?,
            count("frames", h.frames)?,
            count("fault_count", h.fault_count)?,
        );
        let Some(l) = checked_layout(n, steps, frames, faults) else {
            return Err(BoardError::Oversized { path: name(), n, steps, frames, faults });
        };
        if map.len() < l.total {
            return Err(BoardError::Truncated { path: name(), len: map.len(), need: l.total });
        }
        if n < 2 {
            return Err(BoardError::BadHeader { path: name(), key: "n_agents", value: h.n_agents });
        }
        let board = Board { map, n, steps, frames, faults, layout: l, anonymous: None };
        // Each slot's fault range lies in the fault region (read by `faults_of`).
        for j in 0..n {
            let s = board.slot(j);
            let end = s.fault_first.checked_add(s.fault_count);
            if end.is_none_or(|e| e > h.fault_count) {
                return Err(BoardError::BadFaultRange {
                    path: name(),
                    agent: j,
                    first: s.fault_first,
                    count: s.fault_count,
                    faults: h.fault_count,
                });
            }
        }
        Ok(board)
    }

    /// Whether the run's law is `spec` (the one on this robot's spawn line).
    pub fn check_law(&self, spec: &crate::law::LawSpec) -> Result<(), BoardError> {
        let theirs = self.header().law_id;
        if theirs == spec.id() {
            Ok(())
        } else {
            Err(BoardError::OtherLaw { mine: spec.to_text(), mine_id: spec.id(), theirs })
        }
    }

    pub fn header(&self) -> &Header {
        // SAFETY: validated at open/create; the mapping outlives the reference; plain
        // fields are constant, the control words atomic.
        unsafe { &*(self.map.as_ptr() as *const Header) }
    }

    pub fn n_agents(&self) -> usize {
        self.n
    }

    fn region<T>(&self, offset: usize) -> *mut T {
        // SAFETY: every region offset is within the mapping (checked at open/create).
        unsafe { self.map.as_mut_ptr().add(offset) as *mut T }
    }

    fn slot_ptr(&self, j: usize) -> *mut Slot {
        assert!(j < self.n, "slot {j} out of range ({} agents)", self.n);
        let l = self.layout;
        // SAFETY: in bounds by the assert and the layout.
        unsafe { self.region::<Slot>(l.slots).add(j) }
    }

    fn replay_ptr(&self, side: usize) -> *mut ReplayEntry {
        assert!(side < 2);
        let l = self.layout;
        // SAFETY: in bounds by the layout.
        unsafe { self.region::<ReplayEntry>(l.replay).add(side * (self.steps + 1)) }
    }

    fn fault_ptr(&self) -> *mut FaultRecord {
        self.region(self.layout.faults)
    }

    /// Robot j's fault records.
    pub fn faults_of(&self, j: usize) -> Vec<FaultRecord> {
        let slot = self.slot(j);
        let (first, count) = (slot.fault_first as usize, slot.fault_count as usize);
        // Checked at open and create: `first + count <= faults`.
        assert!(first.checked_add(count).is_some_and(|e| e <= self.faults), "fault records of robot {j} out of range");
        // SAFETY: in bounds by the assert; written once before spawning.
        unsafe { std::slice::from_raw_parts(self.fault_ptr().add(first), count).to_vec() }
    }

    /// Robot j's recorded positions, one per frame (shared: written by robot j only).
    fn records_of(&self, j: usize) -> &[RecordEntry] {
        let _ = self.slot(j);
        let l = self.layout;
        // SAFETY: j < n (checked by `slot`); records are agent-major; atomics only.
        unsafe { std::slice::from_raw_parts(self.region::<RecordEntry>(l.records).add(j * self.frames), self.frames) }
    }

    /// Shared view of robot j's slot: atomics, and parameters that are never written again.
    pub fn slot(&self, j: usize) -> &Slot {
        // SAFETY: in bounds; see `protocol::layout` for why a reference is sound.
        unsafe { &*self.slot_ptr(j) }
    }

    /// Robot j's latest completed state.
    pub fn state(&self, j: usize) -> Kinematics {
        self.slot(j).state.load()
    }

    /// Robot j's accounting as last written.
    pub fn metrics(&self, j: usize) -> AgentMetrics {
        self.slot(j).metrics.load()
    }

    /// Robot j's writer: only robot j (or the simulator of it) may hold one.
    ///
    /// # Safety
    /// At most one `SlotWriter` for a given j may exist at a time, across all processes.
    pub unsafe fn writer(&self, j: usize) -> SlotWriter<'_> {
        let _ = self.slot(j);
        SlotWriter { board: self, j }
    }

    /// Leader replay entry: side 0 = left (agent 0), 1 = right (agent N-1).
    pub fn replay(&self, side: usize, step: u64) -> Kinematics {
        assert!(step as usize <= self.steps, "replay step {step} past the run's {} steps", self.steps);
        // SAFETY: in bounds; atomics.
        unsafe { (*self.replay_ptr(side).add(step as usize)).load() }
    }

    /// Legs on the board now (at least 1; grows in a served run, see [`Header::n_legs`]).
    pub fn n_legs(&self) -> usize {
        (self.header().n_legs.load(Ordering::Acquire) as usize).clamp(1, MAX_LEGS)
    }

    /// Robot j's legs `from..n_legs()`: each one's hand-over step and (forcing, target).
    pub fn legs_of(&self, j: usize, from: usize) -> Vec<(u64, LegParams)> {
        let (h, slot) = (self.header(), self.slot(j));
        (from..self.n_legs()).map(|i| (h.handover_steps[i].load(Ordering::Relaxed), slot.legs[i].load())).collect()
    }

    /// Add leg `n_legs()` (a served run): its hand-over step and every robot's (forcing,
    /// target), published with `n_legs` (Release). Only while the budget is at or below
    /// `handover_step`: a robot picks the leg up after its next budget wait, before it
    /// computes that step. `false` (nothing written) when the table is full or `params`
    /// is not one entry a robot.
    pub fn push_leg(&self, handover_step: u64, params: &[LegParams]) -> bool {
        let i = self.n_legs();
        if i >= MAX_LEGS || params.len() != self.n_agents() || self.budget() > handover_step {
            return false;
        }
        for (j, p) in params.iter().enumerate() {
            self.slot(j).legs[i].store(p);
        }
        let h = self.header();
        h.handover_steps[i].store(handover_step, Ordering::Relaxed);
        h.n_legs.store(i as u64 + 1, Ordering::Release);
        true
    }

    /// Overwrite the leaders' replay from `from_step` on (re-formation: the orchestrator
    /// does this only while both leaders wait on the budget before `from_step`; raising
    /// the budget afterwards releases these stores to them).
    pub fn write_replay(&self, side: usize, from_step: u64, entries: &[Kinematics]) {
        let from = from_step as usize;
        assert!(from + entries.len() <= self.steps + 1, "replay past the run's last step");
        for (i, e) in entries.iter().enumerate() {
            // SAFETY: in bounds by the assert; atomics.
            unsafe { (*self.replay_ptr(side).add(from + i)).store(e) }
        }
    }

    /// Robot j's recorded positions, one per frame (frames not reached are zero).
    pub fn records(&self, j: usize) -> Vec<[f64; 3]> {
        self.records_from(j, 0)
    }

    /// Robot j's recorded frames from frame `from` on (none past the last frame).
    pub fn records_from(&self, j: usize, from: usize) -> Vec<[f64; 3]> {
        self.records_of(j).iter().skip(from).map(RecordEntry::load).collect()
    }

    pub fn frames(&self) -> usize {
        self.frames
    }

    pub fn budget(&self) -> u64 {
        self.header().budget.load(Ordering::Acquire)
    }
    pub fn set_budget(&self, b: u64) {
        self.header().budget.store(b, Ordering::Release);
    }
    /// CLOCK_MONOTONIC now, in nanoseconds (the same clock in every process of the host).
    pub fn mono_ns() -> u64 {
        let ts = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }
    pub fn stop_requested(&self) -> bool {
        self.header().stop.load(Ordering::Acquire) != 0
    }
    pub fn request_stop(&self) {
        raise_stop(self.stop_word());
    }
    /// The stop word itself, for a signal handler that holds only the word
    /// (`crate::orphan`); it raises it with [`raise_stop`].
    pub fn stop_word(&self) -> &AtomicU64 {
        &self.header().stop
    }

    /// Tells robot j that its services and its neighbours' exist (the orchestrator, once
    /// it has created them; see [`Slot::services_ready`]), and wakes it if it sleeps on it.
    pub fn release_services(&self, j: usize) {
        let word = &self.slot(j).services_ready;
        word.store(1, Ordering::Release);
        // A shared (not PRIVATE) futex: the word is in a file mapping of other processes.
        // The only errors are EFAULT and EINVAL (an unmapped or misaligned word), which the
        // mapping and the layout's alignment check rule out; a robot that misses the wake
        // anyway sees the 1 at the end of its wait slice.
        let _ = futex::wake(word, futex::Flags::empty(), 1);
    }
}

/// Robot j's exclusive writing rights on its slot and records.
pub struct SlotWriter<'a> {
    board: &'a Board,
    j: usize,
}

impl SlotWriter<'_> {
    pub fn slot(&self) -> &Slot {
        self.board.slot(self.j)
    }
    pub fn set_status(&self, s: u64) {
        self.slot().status.store(s, Ordering::Release);
    }
    /// Publish the completed state of `step` (and make it the latest): the state, the
    /// frame's record and the metrics first, then `progress` with release ordering, so a
    /// reader that sees the progress sees them.
    pub fn complete(&self, step: u64, state: &Kinematics, metrics: &AgentMetrics, frame: Option<usize>) {
        let slot = self.slot();
        slot.state.store(state);
        if let Some(f) = frame {
            if let Some(r) = self.board.records_of(self.j).get(f) {
                r.store(state.position);
            }
            slot.metrics.store(metrics);
        }
        slot.progress.store(step + 1, Ordering::Release);
    }
    pub fn write_metrics(&self, metrics: &AgentMetrics) {
        self.slot().metrics.store(metrics);
    }

    /// Waits at most `max` for [`Board::release_services`] of this robot; whether it came.
    pub fn wait_services(&self, max: Duration) -> bool {
        let word = &self.slot().services_ready;
        if word.load(Ordering::Acquire) != 0 {
            return true;
        }
        let max = crate::transport::futex_timeout(max);
        // Sleeps only while the word is still 0. EAGAIN (it changed first), EINTR (a
        // signal) and ETIMEDOUT (the slice ran out) all mean: look at the word again.
        let _ = futex::wait(word, futex::Flags::empty(), 0, Some(&max));
        word.load(Ordering::Acquire) != 0
    }
}

/// Raise a board's stop word ([`Board::stop_word`]): what [`Board::request_stop`] does,
/// callable from a signal handler (one atomic store).
pub fn raise_stop(word: &AtomicU64) {
    word.store(1, Ordering::Release);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn init<'a>(start: &'a [Kinematics], f: &'a [[f64; 3]], replay: &'a [Kinematics]) -> BoardInit<'a> {
        BoardInit {
            run_id: 1,
            steps: 3,
            record_stride: 1,
            frames: 4,
            dt_secs: 0.1,
            gain: 1.0,
            windows: Windows::new(0.2, 2.0, 0.1),
            wait_slice_ms: 10,
            start,
            forcing: f,
            targets: f,
            replay: [replay, replay],
            faults: &[],
            on_neighbor_loss: loss::ABORT,
            paced_ns_per_step: 0,
            feedback: FeedbackInit::default(),
            legs: &[],
            bridge_forcing: &[],
            law_id: crate::law::LawSpec::reference().id(),
        }
    }

    struct Scratch(std::path::PathBuf);
    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A fresh board file; returns (dir guard, path, file bytes).
    fn board_file(tag: &str) -> (Scratch, std::path::PathBuf, Vec<u8>) {
        let dir = std::env::temp_dir().join(format!("wc-board-test-{}-{tag}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("b.board");
        let start = vec![Kinematics::default(); 3];
        let f = vec![[0.0; 3]; 3];
        let replay = vec![Kinematics::default(); 4];
        let board = Board::create(&path, &init(&start, &f, &replay)).unwrap_or_else(|e| panic!("{e}"));
        assert!(Board::open(&path).is_ok());
        drop(board);
        let bytes = std::fs::read(&path).unwrap_or_default();
        (Scratch(dir), path, bytes)
    }

    fn patched(path: &Path, bytes: &[u8], off: usize, word: u64) {
        let mut b = bytes.to_vec();
        b[off..off + 8].copy_from_slice(&word.to_ne_bytes());
        std::fs::write(path, &b).unwrap_or_else(|e| panic!("{e}"));
    }

    #[test]
    fn a_board_of_another_law_is_refused() {
        let (_guard, path, _bytes) = board_file("law");
        let board = Board::open(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(board.check_law(&crate::law::LawSpec::reference()).is_ok());
        let other = crate::law::LawSpec::new("saturated", vec![("a_max".into(), 2.0)]);
        match board.check_law(&other) {
            Err(e @ BoardError::OtherLaw { .. }) => assert!(e.to_string().contains("saturated"), "{e}"),
            other => panic!("expected OtherLaw, got {:?}", other.err()),
        }
    }

    #[test]
    fn a_board_of_another_layout_version_is_refused() {
        let (_guard, path, bytes) = board_file("version");
        patched(&path, &bytes, std::mem::offset_of!(Header, version), LAYOUT_VERSION ^ 0x40);
        let err = Board::open(&path).err().unwrap_or_else(|| panic!("another version was accepted"));
        assert!(matches!(err, BoardError::OtherVersion { found, .. } if found == LAYOUT_VERSION ^ 0x40), "{err}");
        assert!(err.to_string().contains("layout version"), "{err}");
    }

    #[test]
    fn a_truncated_board_is_refused() {
        let (_guard, path, bytes) = board_file("trunc");
        // Cut inside the header, and inside the records (header intact).
        for len in [40, bytes.len() - 8] {
            std::fs::write(&path, &bytes[..len]).unwrap_or_else(|e| panic!("{e}"));
            let err = Board::open(&path).err().unwrap_or_else(|| panic!("a board of {len} bytes was accepted"));
            assert!(matches!(err, BoardError::Truncated { len: l, .. } if l == len), "{err}");
            assert!(err.to_string().contains("truncated"), "{err}");
        }
        std::fs::write(&path, vec![0u8; bytes.len()]).unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(Board::open(&path), Err(BoardError::NotABoard { .. })));
    }

    #[test]
    fn crafted_header_counts_are_refused_before_any_pointer_is_formed() {
        let (_guard, path, bytes) = board_file("crafted");
        let n_at = std::mem::offset_of!(Header, n_agents);
        let steps_at = std::mem::offset_of!(Header, steps);
        let frames_at = std::mem::offset_of!(Header, frames);
        let faults_at = std::mem::offset_of!(Header, fault_count);
        // Counts whose sizes overflow, and products that wrap to a small number (2^64 / 64
        // slots of 64-byte multiples: n * frames * 24 wraps).
        for (at, value) in [
            (n_at, u64::MAX),
            (steps_at, u64::MAX),
            (frames_at, u64::MAX / 2),
            (faults_at, u64::MAX / 3),
            (frames_at, 1 << 62),
            (n_at, 1 << 61),
        ] {
            patched(&path, &bytes, at, value);
            match Board::open(&path) {
                Err(e @ (BoardError::Oversized { .. } | BoardError::BadHeader { .. })) => {
                    assert!(e.to_string().contains("run board"), "{e}")
                }
                Err(BoardError::Truncated { need, .. }) => assert!(need > bytes.len(), "{need}"),
                other => panic!("header field at {at} = {value} was accepted: {:?}", other.err()),
            }
        }
        // A slot whose fault range lies outside the fault region.
        let slot0 = std::mem::size_of::<Header>();
        patched(&path, &bytes, slot0 + std::mem::offset_of!(Slot, fault_first), u64::MAX);
        let err = Board::open(&path).err().unwrap_or_else(|| panic!("a wrapping fault range was accepted"));
        assert!(matches!(err, BoardError::BadFaultRange { agent: 0, .. }), "{err}");
        // One robot is no chain.
        patched(&path, &bytes, n_at, 1);
        assert!(matches!(Board::open(&path), Err(BoardError::BadHeader { key: "n_agents", .. })));
        // And the file unchanged opens.
        std::fs::write(&path, &bytes).unwrap_or_else(|e| panic!("{e}"));
        assert!(Board::open(&path).is_ok());
    }

    #[test]
    fn what_a_writer_completes_is_what_readers_see() {
        let (_guard, path, _) = board_file("rw");
        let board = Board::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let k = Kinematics { position: [1.0, -2.0, 0.5], velocity: [0.25; 3], acceleration: [-0.0; 3] };
        let mut m = AgentMetrics::new();
        m.observe(&board.header().windows, 2, [1.0; 3], [0.0; 3], [3.0; 3]);
        // SAFETY: the only writer of slot 1 in this test.
        let w = unsafe { board.writer(1) };
        w.complete(2, &k, &m, Some(2));
        assert_eq!(board.state(1), k);
        assert_eq!(board.metrics(1), m);
        assert_eq!(board.records(1)[2], k.position);
        assert_eq!(board.slot(1).progress.load(Ordering::Acquire), 3);
        board.write_replay(1, 2, &[k, k]);
        assert_eq!(board.replay(1, 3), k);
    }
}
