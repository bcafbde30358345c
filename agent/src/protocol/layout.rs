//! The run board's layout: the `#[repr(C)]` types of the shared mapping and the meaning
//! of its words. [`crate::board`] maps it; this module only says what is where.
//!
//! Soundness rule: after [`crate::board::Board::create`] returns, every field that any
//! process still writes is an atomic (f64 values as their bits in an `AtomicU64`, see
//! [`AtomicF64`]); every other field (the run's constants, a robot's parameters, the
//! fault records) is written once, before any robot exists, and never again. So a `&`
//! reference into the board never aliases a plain write of another process.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

use crate::metrics::{AgentMetrics, ErrorAcc, Windows};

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

/// Fault kinds of a [`FaultRecord`] (the step-exact ones; kill/freeze stay in the orchestrator).
pub mod fault_kind {
    pub const CRASH: u32 = 1;
    pub const DROP: u32 = 2;
    pub const DELAY: u32 = 3;
    pub const SENSOR_NOISE: u32 = 4;
    pub const ACTUATOR_NOISE: u32 = 5;
    pub const CORRUPT: u32 = 6;
}

/// What a corrupt robot publishes ([`FaultRecord::value`]).
pub mod corrupt {
    pub const NAN: u32 = 0;
    pub const INF: u32 = 1;
    pub const ABSURD: u32 = 2;
}

/// Most manoeuvres (legs) a run on the board may have: a scenario's `[[legs]]`, or the
/// targets a served run accepts (`wavechain run --serve`: leg 0 and up to 31 more).
pub const MAX_LEGS: usize = 32;

/// A robot's state at one step, as it crosses a process boundary (start states, leader
/// replay entries, the latest state on the board, final-state files).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub acceleration: [f64; 3],
}

/// One robot's parameters for one leg: its target point and its forcing.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegParams {
    pub forcing: [f64; 3],
    pub target: [f64; 3],
}

/// One fault acting on one robot, as laid out on the board.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct FaultRecord {
    /// One of [`fault_kind`].
    pub kind: u32,
    pub agent: u32,
    /// Index of the `[[fault]]` table it came from.
    pub fault: u32,
    /// For corrupt: one of [`corrupt`].
    pub value: u32,
    pub start_step: u64,
    /// Inclusive.
    pub end_step: u64,
    pub seed: u64,
    /// drop: probability.
    pub p: f64,
    /// delay: steps.
    pub delay_steps: u64,
    /// noise: standard deviation and bias.
    pub sigma: f64,
    pub bias: [f64; 3],
}

/// [`LegParams`] shared between processes: a served run (`--serve`) adds a leg while the
/// robots run, before it raises the budget past the leg's hand-over step.
#[repr(C)]
#[derive(Debug, Default)]
pub struct AtomicLegParams {
    forcing: AtomicVec3,
    target: AtomicVec3,
}

impl AtomicLegParams {
    pub fn new(p: &LegParams) -> AtomicLegParams {
        AtomicLegParams { forcing: AtomicVec3::new(p.forcing), target: AtomicVec3::new(p.target) }
    }
    #[inline]
    pub fn load(&self) -> LegParams {
        LegParams { forcing: self.forcing.load(), target: self.target.load() }
    }
    #[inline]
    pub fn store(&self, p: &LegParams) {
        self.forcing.store(p.forcing);
        self.target.store(p.target);
    }
}

/// An f64 shared between processes: its bits in an `AtomicU64`.
#[repr(transparent)]
#[derive(Debug, Default)]
pub struct AtomicF64(AtomicU64);

impl AtomicF64 {
    pub fn new(v: f64) -> AtomicF64 {
        AtomicF64(AtomicU64::new(v.to_bits()))
    }
    #[inline]
    pub fn load(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
    #[inline]
    pub fn store(&self, v: f64) {
        self.0.store(v.to_bits(), Ordering::Relaxed)
    }
}

/// A point shared between processes (relaxed per component: a reader synchronises on a
/// counter the writer releases afterwards, e.g. [`Slot::progress`] or the step budget).
#[repr(C)]
#[derive(Debug, Default)]
pub struct AtomicVec3([AtomicF64; 3]);

impl AtomicVec3 {
    pub fn new(v: [f64; 3]) -> AtomicVec3 {
        AtomicVec3(v.map(AtomicF64::new))
    }
    #[inline]
    pub fn load(&self) -> [f64; 3] {
        std::array::from_fn(|i| self.0[i].load())
    }
    #[inline]
    pub fn store(&self, v: [f64; 3]) {
        for (a, x) in self.0.iter().zip(v) {
            a.store(x);
        }
    }
}

/// [`Kinematics`] shared between processes.
#[repr(C)]
#[derive(Debug, Default)]
pub struct AtomicKinematics {
    position: AtomicVec3,
    velocity: AtomicVec3,
    acceleration: AtomicVec3,
}

impl AtomicKinematics {
    pub fn new(k: &Kinematics) -> AtomicKinematics {
        AtomicKinematics {
            position: AtomicVec3::new(k.position),
            velocity: AtomicVec3::new(k.velocity),
            acceleration: AtomicVec3::new(k.acceleration),
        }
    }
    #[inline]
    pub fn load(&self) -> Kinematics {
        Kinematics {
            position: self.position.load(),
            velocity: self.velocity.load(),
            acceleration: self.acceleration.load(),
        }
    }
    #[inline]
    pub fn store(&self, k: &Kinematics) {
        self.position.store(k.position);
        self.velocity.store(k.velocity);
        self.acceleration.store(k.acceleration);
    }
}

/// Words of an [`AgentMetrics`] on the board.
const METRIC_WORDS: usize = 12;

/// [`AgentMetrics`] shared between processes, word by word.
#[repr(C)]
#[derive(Debug, Default)]
pub struct AtomicMetrics([AtomicU64; METRIC_WORDS]);

impl AtomicMetrics {
    pub fn new(m: &AgentMetrics) -> AtomicMetrics {
        AtomicMetrics(metric_words(m).map(AtomicU64::new))
    }
    pub fn load(&self) -> AgentMetrics {
        let w: [u64; METRIC_WORDS] = std::array::from_fn(|i| self.0[i].load(Ordering::Relaxed));
        let f = |i: usize| f64::from_bits(w[i]);
        let acc = |i: usize| ErrorAcc { max_sq: f(i), sum_sq: f(i + 1), count: w[i + 2] };
        AgentMetrics { at_arrival: f(0), windows: [acc(1), acc(4), acc(7)], accel_max: f(10), last_step: w[11] }
    }
    pub fn store(&self, m: &AgentMetrics) {
        for (a, w) in self.0.iter().zip(metric_words(m)) {
            a.store(w, Ordering::Relaxed);
        }
    }
}

fn metric_words(m: &AgentMetrics) -> [u64; METRIC_WORDS] {
    let [a, b, c] = m.windows;
    [
        m.at_arrival.to_bits(),
        a.max_sq.to_bits(),
        a.sum_sq.to_bits(),
        a.count,
        b.max_sq.to_bits(),
        b.sum_sq.to_bits(),
        b.count,
        c.max_sq.to_bits(),
        c.sum_sq.to_bits(),
        c.count,
        m.accel_max.to_bits(),
        m.last_step,
    ]
}

/// The run's constants and control words.
#[repr(C)]
#[derive(Debug)]
pub struct Header {
    pub magic: u64,
    /// [`super::LAYOUT_VERSION`] of the writer.
    pub version: u64,
    /// The run's follower law: [`crate::law::LawSpec::id`] of the spec on every robot's
    /// spawn line (`--law`); a robot told another law refuses the board.
    pub law_id: u64,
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
    /// How long one wait of a robot lasts before it re-checks the stop word and its
    /// parent (it then waits again: the orchestrator alone decides when a stall is a hang).
    pub wait_slice_ms: u64,
    /// The orchestrator's pid: a robot whose parent is no longer this process exits.
    pub orchestrator_pid: u64,
    /// What a robot does when a neighbour is lost: one of [`loss`].
    pub on_neighbor_loss: u64,
    /// Fault records on the board.
    pub fault_count: u64,
    /// Paced mode: wall-clock nanoseconds per step (0: lockstep, as fast as possible).
    /// A robot then waits for a neighbour's step-k state only until step k's wall-clock
    /// deadline, and otherwise uses the latest sample it has (counted as stale).
    pub paced_ns_per_step: u64,
    /// Post-arrival feedback (see [`crate::feedback`]): from this step on (u64::MAX: never).
    pub feedback_from_step: u64,
    /// Follower damping weight lambda (0: off); one sub-step per step in the runtime.
    pub damping_weight: f64,
    /// Nonzero: the right leader absorbs from `feedback_from_step` on.
    pub absorbing: u64,
    /// The absorbing leader's gain `c/h` and its own target offset `p_{N-1} - p_{N-2}`.
    pub c_over_h: f64,
    pub absorb_offset: [f64; 3],
    /// Re-formation: manoeuvres (legs) and the step each takes over at (leg 0 at 0).
    /// Live in a served run: the orchestrator writes a new leg's `handover_steps` entry
    /// and every slot's `legs` entry, then stores `n_legs` (Release), and only then
    /// raises the budget past that hand-over step; a robot loads `n_legs` (Acquire) after
    /// each budget wait and picks up the legs it does not have yet.
    pub n_legs: AtomicU64,
    pub handover_steps: [AtomicU64; MAX_LEGS],
    // --- control words: written by the orchestrator while the robots run ---
    /// Robots may publish states of steps `< budget` (the orchestrator owns time).
    pub budget: AtomicU64,
    /// Nonzero: stop now.
    pub stop: AtomicU64,
    /// CLOCK_MONOTONIC nanoseconds at release (paced mode's time origin).
    pub release_mono_ns: AtomicU64,
}

/// One robot's parameters (written before spawning) and live state (written by it).
#[repr(C)]
#[derive(Debug)]
pub struct Slot {
    // --- parameters: written by the orchestrator before the robot exists ---
    pub start: Kinematics,
    /// Per leg (see [`Header::handover_steps`]); a served run writes a new leg's entry
    /// while the robot runs (see [`Header::n_legs`]).
    pub legs: [AtomicLegParams; MAX_LEGS],
    /// Forcing for bridged links (spacing 2 on the left, on the right, on both), leg 0.
    pub bridge_forcing: [[f64; 3]; 3],
    /// This robot's fault records: `fault_count` entries from `fault_first`.
    pub fault_first: u64,
    pub fault_count: u64,
    // --- live: written by the robot (and the few control words noted) ---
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
    /// Stored (Release) after the sample is in its subscribers' queues, so a neighbour
    /// that reads it (Acquire) finds the sample: neighbours try a receive only when it
    /// says there is one (`process::gather`). A cut's relay stores it for the remote
    /// robot it plays.
    pub published: AtomicU64,
    /// Written by the orchestrator when this robot is lost: `published + 1` (0: not
    /// lost). Its neighbours apply the loss policy from its first unpublished step on.
    pub lost_after: AtomicU64,
    /// What this robot is blocked on, so that a neighbour wakes it only when its sample
    /// completes the step ([`wait::FROM_LEFT`] | [`wait::FROM_RIGHT`], or [`wait::ANY`]).
    /// Set by the robot before it sleeps; its neighbours clear their bit after publishing.
    pub wait_mask: AtomicU64,
    /// Bridge loss policy, written by the orchestrator: `other + 1` when it links this
    /// robot's left / right side to robot `other` over a lost neighbour (0: not bridged).
    pub bridge_to: [AtomicU64; 2],
    /// Set by the robot once its bridged ports exist: the step it bridged at, plus one.
    pub bridged_at: [AtomicU64; 2],
    /// Wait slices that ran out while the robot waited for its neighbours' step or a
    /// bridge (in lockstep, each one a stall); not the waits for the release, through a
    /// pause or lingering at the end of a run.
    pub wait_timeouts: AtomicU64,
    /// Peak resident set size of the robot process, in KiB (written when it finishes).
    pub peak_rss_kib: AtomicU64,
    /// Written by the orchestrator: 1 once this robot's services and its neighbours'
    /// exist (0 until then). The orchestrator spawns every robot before it creates the
    /// services, and wakes the robot with a futex wake on this word; the robot waits on
    /// it (a futex wait, in bounded slices) before it opens them.
    pub services_ready: AtomicU32,
    /// Zero; keeps the slot a multiple of 8 bytes.
    pub reserved: u32,
    /// The latest completed state (consistent while the robot is paused at the budget).
    pub state: AtomicKinematics,
    /// Accounting, written at every recorded frame and at the end.
    pub metrics: AtomicMetrics,
}

/// A leader's replay table entry: the plan at one step (rewritten at a re-formation
/// hand-over while the leaders wait on the budget, hence atomic).
pub type ReplayEntry = AtomicKinematics;

/// One recorded position.
pub type RecordEntry = AtomicVec3;
