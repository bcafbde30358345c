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
//! parameters. The layout is `#[repr(C)]` types only: like the messages, it is part of
//! the boundary between processes.

use std::fs::OpenOptions;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use memmap2::MmapRaw;

use crate::fault::FaultRecord;
use crate::integrate::Kinematics;
use crate::metrics::{AgentMetrics, Windows};

const MAGIC: u64 = 0x7761_7665_6368_6169; // "wavechai"
const VERSION: u64 = 5;

/// Robot status values in [`Slot::status`].
pub mod status {
    pub const SPAWNED: u64 = 0;
    pub const READY: u64 = 1;
    pub const RUNNING: u64 = 2;
    /// Completed the last step; waiting for its neighbours to finish reading.
    pub const DONE: u64 = 3;
    /// Stopped early on the orchestrator's stop word.
    pub const STOPPED: u64 = 4;
    /// Ended on an error it could report (see the process's stderr).
    pub const FAILED: u64 = 5;
}

/// The fingerprint of this build's robot code (see `agent/build.rs`).
pub const BUILD_ID: &str = env!("WAVECHAIN_ROBOT_BUILD");

/// [`BUILD_ID`] as a number.
pub fn build_id() -> u64 {
    u64::from_str_radix(BUILD_ID, 16).unwrap_or(0)
}

/// Most manoeuvres (legs) a run on the board may have.
pub const MAX_LEGS: usize = 8;

/// One robot's parameters for one leg: its target point and its forcing.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegParams {
    pub forcing: [f64; 3],
    pub target: [f64; 3],
}

/// Bits of [`Slot::wait_mask`].
pub mod wait {
    /// Waiting for the left neighbour's sample of the current step.
    pub const FROM_LEFT: u64 = 1;
    /// Waiting for the right neighbour's sample.
    pub const FROM_RIGHT: u64 = 2;
    /// Waiting for anything (the budget, the stop word): any publish wakes it.
    pub const ANY: u64 = 4;
}

/// Values of [`Header::on_neighbor_loss`].
pub mod loss {
    pub const ABORT: u64 = 0;
    pub const HOLD: u64 = 1;
    pub const BRIDGE: u64 = 2;
}

/// The run's constants and control words.
#[repr(C)]
#[derive(Debug)]
pub struct Header {
    pub magic: u64,
    pub version: u64,
    pub run_id: u64,
    pub n_agents: u64,
    /// Steps of the run: robots compute states 0..=steps.
    pub steps: u64,
    pub record_stride: u64,
    pub frames: u64,
    pub dt_secs: f64,
    /// `K = (c/h)^2`.
    pub gain: f64,
    pub windows: Windows,
    /// Robots may publish states of steps `< budget` (the orchestrator owns time).
    pub budget: AtomicU64,
    /// Nonzero: stop now.
    pub stop: AtomicU64,
    /// How long one wait of a robot lasts before it re-checks the stop word and its
    /// parent (it then waits again: the orchestrator alone decides when a stall is a hang).
    pub wait_slice_ms: u64,
    /// The orchestrator's pid: a robot whose parent is no longer this process exits.
    pub orchestrator_pid: u64,
    /// What a robot does when a neighbour is lost: [`loss::ABORT`] or [`loss::HOLD`].
    pub on_neighbor_loss: u64,
    /// Fault records on the board (see [`crate::fault`]).
    pub fault_count: u64,
    /// Paced mode: wall-clock nanoseconds per step (0: lockstep, as fast as possible).
    /// A robot then waits for a neighbour's step-k state only until step k's wall-clock
    /// deadline, and otherwise uses the latest sample it has (counted as stale).
    pub paced_ns_per_step: u64,
    /// CLOCK_MONOTONIC nanoseconds at release (paced mode's time origin).
    pub release_mono_ns: AtomicU64,
    /// Post-arrival feedback (see [`crate::feedback`]): from this step on (u64::MAX: never).
    pub feedback_from_step: u64,
    /// Follower damping weight lambda (0: off); one sub-step per step in the runtime.
    pub damping_weight: f64,
    /// Nonzero: the right leader absorbs from `feedback_from_step` on.
    pub absorbing: u64,
    /// The absorbing leader's gain `c/h` and its own target offset `p_{N-1} - p_{N-2}`.
    pub c_over_h: f64,
    pub absorb_offset: [f64; 3],
    /// The orchestrator's robot-code fingerprint ([`BUILD_ID`]); robots of another build refuse.
    pub build_id: u64,
    /// Re-formation: manoeuvres (legs) and the step each takes over at (leg 0 at 0).
    pub n_legs: u64,
    pub handover_steps: [u64; MAX_LEGS],
    pub _reserved: [u64; 8],
}

/// One robot's parameters (written before spawning) and live state (written by it).
#[repr(C)]
#[derive(Debug)]
pub struct Slot {
    // --- parameters: written by the orchestrator before the robot exists ---
    pub start: Kinematics,
    pub forcing: [f64; 3],
    pub target: [f64; 3],
    /// Per leg (see [`Header::handover_steps`]); leg 0 equals `forcing` / `target`.
    pub legs: [LegParams; MAX_LEGS],
    // --- live: written by the robot only ---
    pub status: AtomicU64,
    pub pid: AtomicU64,
    /// Steps completed: the state of step `progress - 1` is final (0: none yet).
    pub progress: AtomicU64,
    /// Messages refused at the receive boundary (wrong run, agent or step, not finite).
    pub rejected: AtomicU64,
    /// Neighbour samples whose content was unusable (dropped, rejected, or the neighbour
    /// lost) and replaced by the last valid one.
    pub stale: AtomicU64,
    /// Incoming messages lost to a drop fault (this robot's or the sender's).
    pub dropped: AtomicU64,
    /// Steps published: the message of step `published - 1` is out (0: none yet).
    pub published: AtomicU64,
    /// Set by the orchestrator when this robot is lost: `published + 1` (0: not lost).
    /// Its neighbours apply the loss policy from its first unpublished step on.
    pub lost_after: AtomicU64,
    /// What this robot is blocked on, so that a neighbour wakes it only when its sample
    /// completes the step ([`wait::FROM_LEFT`] | [`wait::FROM_RIGHT`], or [`wait::ANY`]).
    /// Set by the robot before it sleeps; its neighbours clear their bit after publishing.
    pub wait_mask: AtomicU64,
    /// Bridge loss policy: `other + 1` when the orchestrator links this robot's left / right
    /// side to robot `other` over a lost neighbour (0: not bridged).
    pub bridge_to: [AtomicU64; 2],
    /// Set by the robot once its bridged ports exist: the step it bridged at, plus one.
    pub bridged_at: [AtomicU64; 2],
    /// Forcing for bridged links (spacing 2 on the left, on the right, on both), leg 0.
    pub bridge_forcing: [[f64; 3]; 3],
    /// This robot's fault records: `fault_count` entries from `fault_first`.
    pub fault_first: u64,
    pub fault_count: u64,
    /// Waits that timed out (the robot kept waiting).
    pub wait_timeouts: AtomicU64,
    /// Peak resident set size of the robot process, in KiB (written when it finishes).
    pub peak_rss_kib: AtomicU64,
    /// The latest completed state (valid while the robot is paused at the budget).
    pub state: Kinematics,
    /// Accounting, written at every recorded frame and at the end.
    pub metrics: AgentMetrics,
}

/// A leader's replay table entry: the plan at one step.
pub type ReplayEntry = Kinematics;

/// The shared mapping.
pub struct Board {
    map: MmapRaw,
    n: usize,
    steps: usize,
    frames: usize,
    faults: usize,
}

// Safety: the board is plain shared memory; every field that more than one process
// writes is an atomic, and each non-atomic field has exactly one writer (see module doc).
unsafe impl Send for Board {}
unsafe impl Sync for Board {}

#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    #[error("run board {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("run board {path} is not a wavechain board of this version (or is truncated)")]
    Invalid { path: String },
    #[error("this robot binary is from another build ({mine}) than the orchestrator ({theirs:016x}): rebuild with `cargo build --release --workspace`")]
    OtherBuild { mine: &'static str, theirs: u64 },
}

/// Sizes of the regions, in bytes.
fn layout(n: usize, steps: usize, frames: usize, faults: usize) -> [usize; 6] {
    let header = std::mem::size_of::<Header>();
    let slots = n * std::mem::size_of::<Slot>();
    let replay = 2 * (steps + 1) * std::mem::size_of::<ReplayEntry>();
    let fault = faults * std::mem::size_of::<FaultRecord>();
    let records = n * frames * std::mem::size_of::<[f64; 3]>();
    [header, slots, replay, fault, records, header + slots + replay + fault + records]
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
    pub replay: [&'a [ReplayEntry]; 2],
    /// Step-exact fault records, sorted by robot.
    pub faults: &'a [FaultRecord],
    pub on_neighbor_loss: u64,
    pub paced_ns_per_step: u64,
    pub feedback: FeedbackInit,
    /// Per leg: hand-over step, then each robot's (forcing, target). At most [`MAX_LEGS`].
    pub legs: &'a [(u64, Vec<LegParams>)],
    /// Per robot: forcing with a spacing-2 link on the left, right, both (bridge policy).
    pub bridge_forcing: &'a [[[f64; 3]; 3]],
}

/// Post-arrival feedback settings for the robots (see [`crate::feedback`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedbackInit {
    pub from_step: u64,
    pub damping_weight: f64,
    pub absorbing: bool,
    pub c_over_h: f64,
    pub absorb_offset: [f64; 3],
}

impl Default for FeedbackInit {
    fn default() -> Self {
        FeedbackInit {
            from_step: u64::MAX,
            damping_weight: 0.0,
            absorbing: false,
            c_over_h: 0.0,
            absorb_offset: [0.0; 3],
        }
    }
}

impl Board {
    /// Create (or replace) the board file and fill in everything but the live fields.
    pub fn create(path: &Path, init: &BoardInit) -> Result<Board, BoardError> {
        let n = init.start.len();
        let (steps, frames, faults) = (init.steps as usize, init.frames as usize, init.faults.len());
        let total = layout(n, steps, frames, faults)[5];
        let io = |source| BoardError::Io { path: path.display().to_string(), source };
        let file = OpenOptions::new().read(true).write(true).create(true).truncate(true).open(path).map_err(io)?;
        file.set_len(total as u64).map_err(io)?;
        let map = MmapRaw::map_raw(&file).map_err(io)?;
        let board = Board { map, n, steps, frames, faults };
        // Safety: fresh zeroed mapping of the right size; nothing else maps it yet.
        unsafe {
            let h = board.map.as_mut_ptr() as *mut Header;
            h.write(Header {
                magic: MAGIC,
                version: VERSION,
                run_id: init.run_id,
                n_agents: n as u64,
                steps: init.steps,
                record_stride: init.record_stride,
                frames: init.frames,
                dt_secs: init.dt_secs,
                gain: init.gain,
                windows: init.windows,
                budget: AtomicU64::new(0),
                stop: AtomicU64::new(0),
                wait_slice_ms: init.wait_slice_ms,
                orchestrator_pid: u64::from(std::process::id()),
                on_neighbor_loss: init.on_neighbor_loss,
                fault_count: faults as u64,
                paced_ns_per_step: init.paced_ns_per_step,
                release_mono_ns: AtomicU64::new(0),
                feedback_from_step: init.feedback.from_step,
                damping_weight: init.feedback.damping_weight,
                absorbing: u64::from(init.feedback.absorbing),
                c_over_h: init.feedback.c_over_h,
                absorb_offset: init.feedback.absorb_offset,
                build_id: build_id(),
                n_legs: init.legs.len().min(MAX_LEGS) as u64,
                handover_steps: std::array::from_fn(|i| init.legs.get(i).map_or(u64::MAX, |l| l.0)),
                _reserved: [0; 8],
            });
            for j in 0..n {
                let first = init.faults.partition_point(|f| (f.agent as usize) < j);
                let count = init.faults[first..].iter().take_while(|f| f.agent as usize == j).count();
                board.slot_ptr(j).write(Slot {
                    start: init.start[j],
                    forcing: init.forcing[j],
                    target: init.targets[j],
                    legs: std::array::from_fn(|i| {
                        init.legs
                            .get(i)
                            .map_or(LegParams { forcing: init.forcing[j], target: init.targets[j] }, |l| l.1[j])
                    }),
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
                    bridge_forcing: init.bridge_forcing.get(j).copied().unwrap_or([[0.0; 3]; 3]),
                    fault_first: first as u64,
                    fault_count: count as u64,
                    wait_timeouts: AtomicU64::new(0),
                    peak_rss_kib: AtomicU64::new(0),
                    state: init.start[j],
                    metrics: AgentMetrics::new(),
                });
            }
            for (side, table) in init.replay.iter().enumerate() {
                let dst = board.replay_ptr(side);
                std::ptr::copy_nonoverlapping(table.as_ptr(), dst, table.len().min(steps + 1));
            }
            std::ptr::copy_nonoverlapping(init.faults.as_ptr(), board.fault_ptr(), faults);
        }
        Ok(board)
    }

    /// Map an existing board (a robot process does this once at start).
    pub fn open(path: &Path) -> Result<Board, BoardError> {
        let io = |source| BoardError::Io { path: path.display().to_string(), source };
        let invalid = || BoardError::Invalid { path: path.display().to_string() };
        let file = OpenOptions::new().read(true).write(true).open(path).map_err(io)?;
        let map = MmapRaw::map_raw(&file).map_err(io)?;
        if map.len() < std::mem::size_of::<Header>() {
            return Err(invalid());
        }
        // Safety: size checked; the header is plain data written before any robot exists.
        let h = unsafe { &*(map.as_ptr() as *const Header) };
        if h.magic != MAGIC || h.version != VERSION {
            return Err(invalid());
        }
        let (n, steps, frames, faults) =
            (h.n_agents as usize, h.steps as usize, h.frames as usize, h.fault_count as usize);
        if map.len() < layout(n, steps, frames, faults)[5] {
            return Err(invalid());
        }
        if h.build_id != build_id() {
            return Err(BoardError::OtherBuild { mine: BUILD_ID, theirs: h.build_id });
        }
        Ok(Board { map, n, steps, frames, faults })
    }

    pub fn header(&self) -> &Header {
        // Safety: validated at open/create; the mapping outlives the reference.
        unsafe { &*(self.map.as_ptr() as *const Header) }
    }

    pub fn n_agents(&self) -> usize {
        self.n
    }

    fn slot_ptr(&self, j: usize) -> *mut Slot {
        assert!(j < self.n, "slot {j} out of range ({} agents)", self.n);
        let [h, ..] = layout(self.n, self.steps, self.frames, self.faults);
        // Safety: in bounds by the assert and the layout.
        unsafe { (self.map.as_mut_ptr().add(h) as *mut Slot).add(j) }
    }

    fn replay_ptr(&self, side: usize) -> *mut ReplayEntry {
        assert!(side < 2);
        let [h, s, ..] = layout(self.n, self.steps, self.frames, self.faults);
        // Safety: in bounds by the layout.
        unsafe { (self.map.as_mut_ptr().add(h + s) as *mut ReplayEntry).add(side * (self.steps + 1)) }
    }

    fn fault_ptr(&self) -> *mut FaultRecord {
        let [h, s, r, ..] = layout(self.n, self.steps, self.frames, self.faults);
        // Safety: in bounds by the layout.
        unsafe { self.map.as_mut_ptr().add(h + s + r) as *mut FaultRecord }
    }

    /// Robot j's fault records.
    pub fn faults_of(&self, j: usize) -> Vec<FaultRecord> {
        let slot = self.slot(j);
        let (first, count) = (slot.fault_first as usize, slot.fault_count as usize);
        assert!(first + count <= self.faults, "fault records of robot {j} out of range");
        // Safety: in bounds by the assert; written once before spawning.
        unsafe { std::slice::from_raw_parts(self.fault_ptr().add(first), count).to_vec() }
    }

    fn record_ptr(&self, j: usize) -> *mut [f64; 3] {
        let [h, s, r, f, ..] = layout(self.n, self.steps, self.frames, self.faults);
        // Safety: j < n checked by callers through `slot`; records are agent-major.
        unsafe { (self.map.as_mut_ptr().add(h + s + r + f) as *mut [f64; 3]).add(j * self.frames) }
    }

    /// Shared view of robot j's slot (atomics and parameters).
    pub fn slot(&self, j: usize) -> &Slot {
        // Safety: in bounds; non-atomic fields are only read here.
        unsafe { &*self.slot_ptr(j) }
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
    pub fn replay(&self, side: usize, step: u64) -> ReplayEntry {
        assert!(step as usize <= self.steps, "replay step {step} past the run's {} steps", self.steps);
        // Safety: in bounds; written once before spawning.
        unsafe { *self.replay_ptr(side).add(step as usize) }
    }

    /// Overwrite the leaders' replay from `from_step` on (re-formation: the orchestrator
    /// does this only while both leaders wait on the budget before `from_step`).
    pub fn write_replay(&self, side: usize, from_step: u64, entries: &[ReplayEntry]) {
        let from = from_step as usize;
        assert!(from + entries.len() <= self.steps + 1, "replay past the run's last step");
        // Safety: in bounds by the assert; the leaders do not read these entries now.
        unsafe { std::ptr::copy_nonoverlapping(entries.as_ptr(), self.replay_ptr(side).add(from), entries.len()) }
    }

    /// Robot j's recorded positions, one per frame (frames not reached are zero).
    pub fn records(&self, j: usize) -> Vec<[f64; 3]> {
        let _ = self.slot(j);
        // Safety: in bounds; the writer may still be writing later frames, which are
        // plain f64 stores (a torn value is impossible on x86-64/aarch64 for aligned f64).
        unsafe { std::slice::from_raw_parts(self.record_ptr(j), self.frames).to_vec() }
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
        // Safety: clock_gettime writes into the struct we pass.
        unsafe {
            let mut ts: libc::timespec = std::mem::zeroed();
            libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
            ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
        }
    }
    pub fn stop_requested(&self) -> bool {
        self.header().stop.load(Ordering::Acquire) != 0
    }
    pub fn request_stop(&self) {
        self.header().stop.store(1, Ordering::Release);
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
    /// Publish the completed state of `step` (and make it the latest).
    pub fn complete(&self, step: u64, state: &Kinematics, metrics: &AgentMetrics, frame: Option<usize>) {
        // Safety: single writer per slot (the contract of `Board::writer`).
        unsafe {
            let p = self.board.slot_ptr(self.j);
            std::ptr::addr_of_mut!((*p).state).write(*state);
            if let Some(f) = frame {
                if f < self.board.frames {
                    self.board.record_ptr(self.j).add(f).write(state.position);
                }
                std::ptr::addr_of_mut!((*p).metrics).write(*metrics);
            }
        }
        self.slot().progress.store(step + 1, Ordering::Release);
    }
    pub fn write_metrics(&self, metrics: &AgentMetrics) {
        // Safety: single writer per slot.
        unsafe { std::ptr::addr_of_mut!((*self.board.slot_ptr(self.j)).metrics).write(*metrics) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn init<'a>(start: &'a [Kinematics], f: &'a [[f64; 3]], replay: &'a [ReplayEntry]) -> BoardInit<'a> {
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
        }
    }

    #[test]
    fn a_board_of_another_build_is_refused() {
        let dir = std::env::temp_dir().join(format!("wc-board-test-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("b.board");
        let start = vec![Kinematics::default(); 3];
        let f = vec![[0.0; 3]; 3];
        let replay = vec![Kinematics::default(); 4];
        let board = Board::create(&path, &init(&start, &f, &replay)).unwrap_or_else(|e| panic!("{e}"));
        assert!(Board::open(&path).is_ok());
        // Patch the fingerprint as another build would have written it.
        let mut bytes = std::fs::read(&path).unwrap_or_default();
        let off = std::mem::offset_of!(Header, build_id);
        bytes[off..off + 8].copy_from_slice(&(build_id() ^ 1).to_ne_bytes());
        drop(board);
        std::fs::write(&path, &bytes).unwrap_or_else(|e| panic!("{e}"));
        match Board::open(&path) {
            Err(BoardError::OtherBuild { .. }) => {}
            other => panic!("expected OtherBuild, got {:?}", other.err()),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
