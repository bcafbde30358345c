//! The multi-process runtime: one OS process per robot, iceoryx2 between neighbours.
//!
//! [`Swarm`] is the library face of it: launch a chain, step it, read its states,
//! tear it down. The orchestrator is the only component that spawns or signals
//! processes; robots only talk to their neighbours (transport) and write their own slot
//! of the run board.
//!
//! One module per job (no cycles: the submodules only add `impl Swarm` blocks and free
//! functions over the types defined here):
//! - [`launch`]: services, board, spawn, the ready wait; and the teardown (`shutdown`).
//!   Start-up creates the domain's services, fills the board, spawns every robot, waits
//!   for all ready reports (event-driven, bounded); step 0 is released by [`Swarm::grant`].
//! - [`children`]: the robot processes as children: spawn one, reap, signal, wait, and
//!   how an exit reads.
//! - [`supervise`]: the step budget (lockstep or paced), the supervisor tick, chaos
//!   events, early exits and hangs. A robot that exits before finishing ends the run
//!   with an error naming it, its pid and its step; a chain whose slowest robot makes no
//!   progress for `runtime.step_deadline_secs` is hung, and the error names the robot
//!   that holds it.
//! - [`loss`]: the neighbour-loss policy (abort, hold, bridge): marking a robot lost and
//!   linking the two robots around it.
//! - [`legs`]: re-formation: pause at each hand-over, re-plan from the chain's state,
//!   rewrite the leaders' replay.
//! - [`serve`]: a served run: the budget paced by the wall clock, new targets made legs
//!   while the chain runs (`Swarm::serve`).
//!
//! On any end, robots get the stop word, then SIGTERM, then SIGKILL after the grace;
//! all are reaped, dead nodes are cleaned up, and the services are removed.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use wavechain_agent::board::{Board, BoardError};
use wavechain_agent::integrate::Kinematics;
use wavechain_agent::metrics::AgentMetrics;
use wavechain_agent::transport::{ChainServices, Domain, TransportError};

use crate::faults::{ChaosEvent, Counters, Detection, FaultInfo, RobotCounters};
use crate::record::Recording;
use crate::setup::Setup;

mod children;
mod launch;
mod legs;
mod loss;
mod serve;
mod supervise;

pub use launch::{robots_speak, SliceLaunch};
pub use legs::{handover_replay, handovers};
pub use serve::{ServeEnd, ServeEvent, ServeOptions};

/// Domain tags of wavechain runs start with this (stale ones are cleaned at launch).
pub const TAG_BASE: &str = "wcrun-";

/// Which executable the robot processes run.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum RobotBin {
    /// The running `wavechain` binary itself, through its hidden `__robot` subcommand,
    /// with argv[0] set to `wavechain-agent` / `wavechain-leader` (so `ps` tells them
    /// apart). Always the same build as the orchestrator: no stale binary, no layout skew.
    #[default]
    SelfExe,
    /// Dedicated lean binaries `wavechain-agent` and `wavechain-leader` in this directory.
    Dedicated(PathBuf),
    /// The `wavechain` binary at this path (tests use the one cargo built).
    Exe(PathBuf),
    /// The robots at these indices run `wavechain-agent` / `wavechain-leader` from
    /// `dir` (robots of another build or language), the others this binary
    /// (`wavechain conform` puts them at the ends, in the middle, next to a fault).
    Mixed { dir: PathBuf, at: Vec<usize> },
}

/// Where a named run board goes by default: tmpfs. Every robot writes the board every
/// step; in a disk-backed file the kernel's writeback write-protects those pages, and a
/// robot's next write can then block in the filesystem (state D) past the step deadline
/// under heavy IO. (A run's board is anonymous unless a directory is asked for: see
/// [`LaunchOptions::board_dir`].)
pub const BOARD_DIR: &str = "/dev/shm";

/// The board file of the run tagged `tag` in `dir` (`wc_<tag>.board`: under `/dev/shm`
/// it is one of the run's `wc_*` files).
pub fn board_path(dir: &Path, tag: &str) -> PathBuf {
    dir.join(format!("wc_{tag}.board"))
}

#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub robot_bin: RobotBin,
    /// `None` (what runs use): the board is anonymous memory
    /// ([`Board::create_anonymous`]) that the robots open through this process's
    /// `/proc/<pid>/fd/`, so it has no file to leave behind whenever the orchestrator
    /// dies. `Some(dir)`: a named board file in `dir` (tests and `conform` that look at
    /// it, `wavechain host --board-dir`), removed at the end of the run, or by the next
    /// launch's sweep if its orchestrator was killed.
    pub board_dir: Option<PathBuf>,
    /// Install SIGINT/SIGTERM handlers that stop the run (the CLI does; tests need not).
    pub handle_interrupts: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error(transparent)]
    Board(#[from] BoardError),
    #[error("could not start robot {agent} ({exe}): {source}")]
    Spawn { agent: usize, exe: String, source: std::io::Error },
    #[error("robot {agent} (pid {pid}) exited during start-up ({how}) before reporting ready")]
    StartupExit { agent: usize, pid: u32, how: String },
    #[error("start-up timed out after {secs} s: {missing} of {n} robots never reported ready (first: robot {first})")]
    StartupTimeout { secs: f64, missing: usize, n: usize, first: usize },
    #[error("robot {agent} (pid {pid}) died at step {step} ({how})")]
    RobotDied { agent: usize, pid: u32, step: u64, how: String },
    #[error("robot {agent} (pid {pid}) is hung: no progress past step {step} for {secs:.1} s{state}")]
    RobotHung { agent: usize, pid: u32, step: u64, secs: f64, state: String },
    #[error("interrupted by signal {signal} at step {step}")]
    Interrupted { signal: i32, step: u64 },
    #[error("the run's robots are already finished or stopped")]
    Finished,
    #[error("a served run paces the chain itself: its robots must step in lockstep (runtime.real_time_factor = 0 on the board)")]
    ServePaced,
    #[error("leg {leg}: no plan from the chain's state at step {step}: {reason}")]
    Replan { leg: usize, step: u64, reason: String },
}

impl RuntimeError {
    /// Whether the run was aborted by a robot's failure (exit code 3) rather than by
    /// the orchestrator's own trouble.
    pub fn is_robot_failure(&self) -> bool {
        matches!(self, RuntimeError::RobotDied { .. } | RuntimeError::RobotHung { .. })
    }
}

/// A running chain of robot processes.
pub struct Swarm {
    n: usize,
    /// The robots this swarm runs: the whole chain, or one host's slice of a chain across
    /// hosts (the other robots' services and board slots exist, nobody local uses them,
    /// except a relay playing a cut robot's remote neighbour). `children[i]` is robot
    /// `local.start + i`.
    local: Range<usize>,
    steps: u64,
    step_deadline: Duration,
    grace: Duration,
    domain: Domain,
    services: Option<ChainServices>,
    board: Board,
    board_path: PathBuf,
    children: Vec<children::Child>,
    /// Set by SIGCHLD: some child changed state.
    child_events: crate::signals::ChildEvents,
    startup_secs: f64,
    released_at: Option<Instant>,
    last_progress: (u64, Instant),
    shut_down: bool,
    /// Lost robots become fixed points (`on_neighbor_loss = "hold"`) or are bridged over
    /// (`"bridge"`) instead of ending the run.
    hold: bool,
    bridge: bool,
    lost: Vec<bool>,
    detections: Vec<Detection>,
    chaos: Vec<ChaosEvent>,
    /// When the supervisor last looked (a loss seen now happened after it).
    last_tick: Instant,
    /// Paced mode: the budget asked for (the wall clock releases it step by step).
    paced_target: u64,
    /// The followers' law: on every robot's spawn line, its id on the board.
    law: wavechain_agent::law::LawSpec,
}

impl std::fmt::Debug for Swarm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Swarm").field("domain", &self.domain.tag()).field("n", &self.n).finish()
    }
}

impl Swarm {
    /// What this swarm knows about faults, taken before it shuts down.
    pub fn fault_info(&self) -> FaultInfo {
        let per_robot: Vec<RobotCounters> = self
            .local()
            .map(|j| {
                let s = self.board().slot(j);
                let load = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Relaxed);
                RobotCounters {
                    agent: j,
                    dropped: load(&s.dropped),
                    rejected: load(&s.rejected),
                    stale: load(&s.stale),
                }
            })
            .filter(|c| c.dropped + c.rejected + c.stale > 0)
            .collect();
        FaultInfo {
            lost: self.lost_robots(),
            chaos: self.chaos().to_vec(),
            detections: self.detections().to_vec(),
            counters: Counters::default(),
            per_robot,
        }
        .totalled()
    }

    /// Seconds from launch to all robots connected.
    pub fn startup_secs(&self) -> f64 {
        self.startup_secs
    }
    pub fn n_agents(&self) -> usize {
        self.n
    }
    pub fn steps(&self) -> u64 {
        self.steps
    }
    pub fn domain(&self) -> &Domain {
        &self.domain
    }
    /// The robots this swarm runs (`0..n`, or a host's slice).
    pub fn local(&self) -> Range<usize> {
        self.local.clone()
    }
    /// The child process of robot j, if this swarm runs it.
    fn child(&self, j: usize) -> Option<&children::Child> {
        j.checked_sub(self.local.start).and_then(|i| self.children.get(i))
    }
    pub fn pids(&self) -> Vec<u32> {
        self.children.iter().map(|c| c.pid).collect()
    }
    /// The run board's file (the live view maps it to read the chain's progress).
    pub fn board_path(&self) -> &Path {
        &self.board_path
    }
    pub fn board(&self) -> &Board {
        &self.board
    }

    /// Steps completed by every robot (the chain's progress).
    pub fn progress(&self) -> u64 {
        self.local
            .clone()
            .filter(|&j| !self.lost[j])
            .map(|j| self.board.slot(j).progress.load(Ordering::Acquire))
            .min()
            .unwrap_or(0)
    }

    /// Wall-clock seconds since step 0 was released.
    pub fn running_secs(&self) -> f64 {
        self.released_at.map_or(0.0, |t| t.elapsed().as_secs_f64())
    }

    /// The latest completed state of every robot (consistent while paused by `step_to`).
    pub fn states(&self) -> Vec<Kinematics> {
        (0..self.n).map(|j| self.board.state(j)).collect()
    }

    /// Per-robot accounting as written so far.
    pub fn metrics(&self) -> Vec<AgentMetrics> {
        (0..self.n).map(|j| self.board.metrics(j)).collect()
    }

    /// Peak resident memory over the robot processes that reported it, in bytes.
    pub fn peak_rss_bytes_per_agent(&self) -> Option<u64> {
        let v: Vec<u64> = self
            .local
            .clone()
            .map(|j| self.board.slot(j).peak_rss_kib.load(Ordering::Relaxed))
            .filter(|v| *v > 0)
            .collect();
        v.iter().max().map(|m| m * 1024)
    }

    /// Counters summed over robots: (rejected, stale, wait timeouts).
    pub fn counters(&self) -> (u64, u64, u64) {
        let mut c = (0, 0, 0);
        for j in self.local.clone() {
            let s = self.board.slot(j);
            c.0 += s.rejected.load(Ordering::Relaxed);
            c.1 += s.stale.load(Ordering::Relaxed);
            c.2 += s.wait_timeouts.load(Ordering::Relaxed);
        }
        c
    }

    /// The recording: every frame that all robots completed.
    pub fn recording(&self, setup: &Setup) -> (Recording, u64) {
        let done = self.progress();
        let mut rec = Recording::new(setup);
        let per_agent = self.local_records(setup, 0);
        let steps = setup.recorded_steps();
        for (f, step) in steps.into_iter().enumerate() {
            if step >= done {
                break;
            }
            rec.push_leaders(self.board.replay(0, step), self.board.replay(1, step));
            rec.push(step, per_agent.iter().map(|r| r[f]));
        }
        (rec, done.saturating_sub(1))
    }

    /// Each robot of this host's recorded frames from frame `from` on (the whole chain on
    /// one host), a lost robot at its last recorded position from then on (where its
    /// neighbours hold it under the hold policy).
    pub fn local_records(&self, setup: &Setup, from: usize) -> Vec<Vec<[f64; 3]>> {
        let steps = setup.recorded_steps();
        self.local
            .clone()
            .map(|j| {
                let mut r = self.board.records_from(j, from);
                if self.lost[j] {
                    let done_j = self.board.slot(j).progress.load(Ordering::Acquire);
                    let have = steps.iter().take_while(|&&k| k < done_j).count();
                    let last = match have.checked_sub(1) {
                        Some(f) if f >= from => r.get(f - from).copied(),
                        Some(f) => self.board.records_from(j, f).first().copied(),
                        None => None,
                    };
                    if let Some(last) = last {
                        for x in r.iter_mut().skip(have.saturating_sub(from)) {
                            *x = last;
                        }
                    }
                }
                r
            })
            .collect()
    }
}

/// Whether a process is alive (not gone, not a zombie).
pub fn pid_alive(pid: u32) -> bool {
    wavechain_agent::procstat::alive(u64::from(pid))
}

/// The boards in `dir` whose run tag starts with `tag_prefix` ("" for any; for checks
/// that a run left none).
pub fn board_files(dir: &Path, tag_prefix: &str) -> Vec<PathBuf> {
    let wanted = format!("wc_{tag_prefix}");
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "board"))
                .filter(|p| p.file_name().is_some_and(|f| f.to_string_lossy().starts_with(&wanted)))
                .collect()
        })
        .unwrap_or_default()
}
