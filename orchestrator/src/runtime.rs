//! The multi-process runtime: one OS process per robot, iceoryx2 between neighbours.
//!
//! [`Swarm`] is the library face of it: launch a chain, step it, read its states,
//! tear it down. The orchestrator is the only component that spawns or signals
//! processes; robots only talk to their neighbours (transport) and write their own slot
//! of the run board.
//!
//! Start-up: create the domain's services, fill the board, spawn every robot, wait for
//! all ready reports (event-driven, bounded), then release step 0 by raising the step
//! budget and waking the two leaders; the wake then travels down the chain.
//!
//! Supervision (a tick every few ms): reap children when SIGCHLD says something
//! changed; a robot that exits before finishing ends the run with an error naming it,
//! its pid and its step; a chain whose slowest robot makes no progress for
//! `runtime.step_deadline_secs` is hung, and the error names the robot that holds it.
//! On any end, robots get the stop word, then SIGTERM, then SIGKILL after the grace;
//! all are reaped, dead nodes are cleaned up, and the services are removed.

use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use wavechain_agent::board::{loss, status, Board, BoardError, BoardInit};
use wavechain_agent::integrate::Kinematics;
use wavechain_agent::metrics::AgentMetrics;
use wavechain_agent::process::RobotArgs;
use wavechain_agent::transport::{cleanup_dead_nodes, cleanup_stale_domains, ChainServices, Domain, TransportError};
use wavechain_leader::End;

use crate::faults::{ChaosEvent, Detection};
use crate::record::Recording;
use crate::setup::Setup;
use crate::signals;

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
}

#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub robot_bin: RobotBin,
    /// Directory for the run board (the run's output directory).
    pub work_dir: PathBuf,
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

struct Child {
    pid: u32,
    /// Set once reaped: the wait status.
    exit: Option<i32>,
}

/// A running chain of robot processes.
pub struct Swarm {
    n: usize,
    steps: u64,
    step_deadline: Duration,
    grace: Duration,
    domain: Domain,
    services: Option<ChainServices>,
    board: Board,
    board_path: PathBuf,
    children: Vec<Child>,
    child_events_seen: u64,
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
}

impl std::fmt::Debug for Swarm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Swarm").field("domain", &self.domain.tag()).field("n", &self.n).finish()
    }
}

/// How often the supervisor looks at the board.
const TICK: Duration = Duration::from_millis(5);
/// How long one robot wait lasts before it re-checks stop word and parent.
const WAIT_SLICE_MS: u64 = 250;

impl Swarm {
    /// Spawn the chain and wait until every robot is connected. Step 0 is not released.
    pub fn launch(setup: &Setup, opts: &LaunchOptions) -> Result<Swarm, RuntimeError> {
        let t0 = Instant::now();
        signals::install_handlers(opts.handle_interrupts);
        raise_fd_limit();
        // Resources of earlier runs whose orchestrator died (e.g. SIGKILL).
        match cleanup_stale_domains(TAG_BASE) {
            Ok(0) => {}
            Ok(k) => tracing::info!("cleaned up {k} stale run domain(s)"),
            Err(e) => tracing::warn!("stale domain cleanup: {e}"),
        }
        let n = setup.n_agents;
        let rt = &setup.scenario.runtime;
        let domain = Domain::new(&Domain::unique_tag(TAG_BASE))?;
        let services = ChainServices::create(&domain, n)?;
        tracing::info!("{n} robots' services created in {:.3} s", t0.elapsed().as_secs_f64());
        std::fs::create_dir_all(&opts.work_dir)
            .map_err(|source| BoardError::Io { path: opts.work_dir.display().to_string(), source })?;
        let board_path = opts.work_dir.join(format!("{}.board", domain.tag()));
        let replay: [Vec<Kinematics>; 2] = [End::Left, End::Right].map(|end| {
            (0..=setup.steps)
                .map(|k| {
                    let s = setup.plan.leader(end, setup.t_of(k));
                    Kinematics { position: s.position, velocity: s.velocity, acceleration: s.acceleration }
                })
                .collect()
        });
        let start: Vec<Kinematics> = (0..n)
            .map(|j| Kinematics {
                position: setup.start_position[j],
                velocity: setup.start_velocity[j],
                acceleration: [0.0; 3],
            })
            .collect();
        let run_id = run_id_of(domain.tag());
        let board = Board::create(
            &board_path,
            &BoardInit {
                run_id,
                steps: setup.steps,
                record_stride: setup.record_stride,
                frames: setup.recorded_steps().len() as u64,
                dt_secs: setup.dt_secs,
                gain: setup.gain,
                windows: setup.windows,
                wait_slice_ms: WAIT_SLICE_MS,
                start: &start,
                forcing: &setup.forcing,
                targets: &setup.targets,
                replay: [&replay[0], &replay[1]],
                faults: &crate::faults::records(&setup.scenario),
                paced_ns_per_step: paced_ns_per_step(setup),
                legs: &setup
                    .legs
                    .iter()
                    .map(|l| {
                        let params = (0..n)
                            .map(|j| wavechain_agent::board::LegParams { forcing: l.forcing[j], target: l.targets[j] })
                            .collect();
                        (l.handover_step, params)
                    })
                    .collect::<Vec<_>>(),
                feedback: wavechain_agent::board::FeedbackInit {
                    from_step: setup.post.from_step,
                    damping_weight: setup.post.damping_weight,
                    absorbing: setup.post.absorbing,
                    c_over_h: setup.post.c_over_h,
                    absorb_offset: setup.post.absorb_offset,
                },
                on_neighbor_loss: match setup.scenario.on_neighbor_loss {
                    wavechain_config::NeighborLoss::Hold => loss::HOLD,
                    wavechain_config::NeighborLoss::Bridge => loss::BRIDGE,
                    wavechain_config::NeighborLoss::Abort => loss::ABORT,
                },
                bridge_forcing: &wavechain_agent::law::bridge_forcings(setup.gain, &setup.targets),
            },
        )?;
        let mut swarm = Swarm {
            n,
            steps: setup.steps,
            step_deadline: Duration::from_secs_f64(rt.step_deadline_secs),
            grace: Duration::from_secs_f64(rt.shutdown_grace_secs),
            domain,
            services: Some(services),
            board,
            board_path,
            children: Vec::with_capacity(n),
            child_events_seen: signals::child_events(),
            startup_secs: 0.0,
            released_at: None,
            last_progress: (0, Instant::now()),
            shut_down: false,
            hold: setup.scenario.on_neighbor_loss != wavechain_config::NeighborLoss::Abort,
            bridge: setup.scenario.on_neighbor_loss == wavechain_config::NeighborLoss::Bridge,
            lost: vec![false; n],
            detections: Vec::new(),
            chaos: crate::faults::chaos_schedule(&setup.scenario),
            last_tick: Instant::now(),
            paced_target: 0,
        };
        // From here on, Drop tears everything down if anything fails.
        for j in 0..n {
            let pid = swarm.spawn_robot(j, &opts.robot_bin)?;
            swarm.children.push(Child { pid, exit: None });
        }
        tracing::info!("{n} robots spawned at {:.3} s", t0.elapsed().as_secs_f64());
        if rt.pin {
            crate::affinity::pin_chain(&swarm.pids());
        }
        swarm.wait_all_ready(Duration::from_secs_f64(rt.startup_deadline_secs))?;
        swarm.startup_secs = t0.elapsed().as_secs_f64();
        swarm.last_progress = (0, Instant::now());
        Ok(swarm)
    }

    fn spawn_robot(&self, j: usize, bin: &RobotBin) -> Result<u32, RuntimeError> {
        let leader = j == 0 || j + 1 == self.n;
        let name = if leader { "wavechain-leader" } else { "wavechain-agent" };
        let args = RobotArgs { board: self.board_path.clone(), index: j, domain: self.domain.tag().to_string() };
        let (exe, hidden) = match bin {
            RobotBin::SelfExe => (std::env::current_exe().unwrap_or_else(|_| PathBuf::from("wavechain")), true),
            RobotBin::Exe(p) => (p.clone(), true),
            RobotBin::Dedicated(dir) => (dir.join(name), false),
        };
        let mut cmd = Command::new(&exe);
        cmd.arg0(name);
        if hidden {
            cmd.arg("__robot").arg(name);
        }
        cmd.args(args.to_args()).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::inherit());
        // No pre_exec hook: without one, std spawns with posix_spawn (vfork-like), which
        // stays cheap however many mappings and descriptors the orchestrator holds. The
        // robot sets its own parent-death signal first thing (see agent::process).
        let child =
            cmd.spawn().map_err(|source| RuntimeError::Spawn { agent: j, exe: exe.display().to_string(), source })?;
        // We reap by pid ourselves (waitpid); the std handle is not needed.
        Ok(child.id())
    }

    fn wait_all_ready(&mut self, deadline: Duration) -> Result<(), RuntimeError> {
        let until = Instant::now() + deadline;
        loop {
            let services = self.services.as_mut().ok_or(RuntimeError::Finished)?;
            match services.wait_ready(Duration::from_millis(50)) {
                Ok(()) => return Ok(()),
                Err(TransportError::NotReady { missing, n_agents }) => {
                    self.reap();
                    if let Some((j, c)) = self.children.iter().enumerate().find(|(_, c)| c.exit.is_some()) {
                        return Err(RuntimeError::StartupExit { agent: j, pid: c.pid, how: describe_exit(c.exit) });
                    }
                    if Instant::now() >= until {
                        return Err(RuntimeError::StartupTimeout {
                            secs: deadline.as_secs_f64(),
                            missing: missing.len(),
                            n: n_agents,
                            first: missing.first().copied().unwrap_or(0),
                        });
                    }
                }
                Err(e) => return Err(e.into()),
            }
        }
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
    pub fn pids(&self) -> Vec<u32> {
        self.children.iter().map(|c| c.pid).collect()
    }
    pub fn board(&self) -> &Board {
        &self.board
    }

    /// Steps completed by every robot (the chain's progress).
    pub fn progress(&self) -> u64 {
        (0..self.n)
            .filter(|&j| !self.lost[j])
            .map(|j| self.board.slot(j).progress.load(Ordering::Acquire))
            .min()
            .unwrap_or(0)
    }

    /// Robots lost during the run (crashed, killed, or hung past the deadline) under the
    /// hold policy, and how each was detected.
    pub fn detections(&self) -> &[Detection] {
        &self.detections
    }

    /// The chaos schedule with what was fired.
    pub fn chaos(&self) -> &[ChaosEvent] {
        &self.chaos
    }

    pub fn lost_robots(&self) -> Vec<usize> {
        (0..self.n).filter(|&j| self.lost[j]).collect()
    }

    /// Mark robot j lost: its neighbours hold it fixed from its first unpublished step.
    fn mark_lost(&mut self, j: usize, how: String, since: Instant) {
        // Bridge: link the two robots around a single lost follower (written before the
        // loss is published, so they see it together with it). A lost leader, or a gap of
        // two or more, is held instead.
        let mut how = how;
        if self.bridge && j > 0 && j + 1 < self.n && !self.lost[j - 1] && !self.lost[j + 1] {
            let (l, r) = (j - 1, j + 1);
            let left_bridged = self.board.slot(l).bridge_to[1].load(Ordering::Acquire) != 0;
            let right_bridged = self.board.slot(r).bridge_to[0].load(Ordering::Acquire) != 0;
            if !left_bridged && !right_bridged {
                self.board.slot(l).bridge_to[1].store(r as u64 + 1, Ordering::Release);
                self.board.slot(r).bridge_to[0].store(l as u64 + 1, Ordering::Release);
                how.push_str(&format!("; bridged {l} <-> {r}"));
            }
        }
        let slot = self.board.slot(j);
        let published = slot.published.load(Ordering::Acquire);
        slot.lost_after.store(published + 1, Ordering::Release);
        self.lost[j] = true;
        let now = Instant::now();
        self.detections.push(Detection {
            agent: j,
            pid: self.children[j].pid,
            how,
            last_published_step: published.checked_sub(1),
            detected_at_secs: self.released_at.map_or(0.0, |t| (now - t).as_secs_f64()),
            latency_secs: (now - since).as_secs_f64(),
        });
        tracing::info!("robot {j} lost after step {:?}; its neighbours hold it fixed", published.checked_sub(1));
        if let Some(services) = self.services.as_mut() {
            for nb in [j.checked_sub(1), (j + 1 < self.n).then_some(j + 1)].into_iter().flatten() {
                let _ = services.notify(nb);
            }
        }
    }

    /// Paced mode: steps the wall clock allows so far (budget = steps publishable).
    fn paced_budget(&self) -> u64 {
        let ns = self.board.header().paced_ns_per_step.max(1);
        let t0 = self.board.header().release_mono_ns.load(Ordering::Acquire);
        (Board::mono_ns().saturating_sub(t0) / ns + 1).min(self.paced_target)
    }

    /// Fire the chaos events that are due.
    fn fire_chaos(&mut self) {
        let Some(released) = self.released_at else { return };
        let now = released.elapsed().as_secs_f64();
        for i in 0..self.chaos.len() {
            let e = &self.chaos[i];
            if e.fired_at_secs.is_some() || e.at_secs > now {
                continue;
            }
            let (agent, signal) = (e.agent, e.signal);
            let step = self.board.slot(agent).progress.load(Ordering::Acquire);
            if let Err(err) = self.signal_robot(agent, signal) {
                tracing::warn!("chaos: signal {signal} to robot {agent}: {err}");
            }
            self.chaos[i].fired_at_secs = Some(now);
            self.chaos[i].step_at_fire = Some(step);
        }
    }

    /// Allow robots to publish states of steps `< budget` and wake the leaders.
    pub fn grant(&mut self, budget: u64) -> Result<(), RuntimeError> {
        let mut budget = budget.min(self.steps + 1);
        if self.released_at.is_none() {
            self.released_at = Some(Instant::now());
            self.board.header().release_mono_ns.store(Board::mono_ns(), Ordering::Release);
        }
        if self.board.header().paced_ns_per_step > 0 {
            // Paced: the budget follows the wall clock up to what was asked.
            self.paced_target = budget;
            budget = budget.min(self.paced_budget());
        }
        self.board.set_budget(budget);
        let services = self.services.as_mut().ok_or(RuntimeError::Finished)?;
        services.notify(0)?;
        services.notify(self.n - 1)?;
        self.last_progress = (self.progress(), Instant::now());
        Ok(())
    }

    /// Run until every robot has completed step `k` (then they pause there).
    pub fn step_to(&mut self, k: u64) -> Result<(), RuntimeError> {
        self.grant(k + 1)?;
        self.supervise(k.min(self.steps) + 1, &mut |_| {})
    }

    /// Run to the end of the scenario; `progress` gets the chain's step now and then.
    pub fn run_to_end(&mut self, progress: &mut dyn FnMut(u64)) -> Result<(), RuntimeError> {
        self.grant(self.steps + 1)?;
        self.supervise(self.steps + 1, progress)
    }

    /// Run a scenario to its end, re-planning at each re-formation hand-over: the chain
    /// pauses at the hand-over step, the next leg's plan is made from the robots' states
    /// there (as the simulator does), the leaders' replay is rewritten, and the run goes on.
    pub fn run_scenario(&mut self, setup: &Setup, progress: &mut dyn FnMut(u64)) -> Result<(), RuntimeError> {
        for i in 1..setup.legs.len() {
            let k = setup.legs[i].handover_step;
            if k > self.steps {
                break;
            }
            self.grant(k + 1)?;
            self.supervise(k + 1, progress)?;
            let states = self.states();
            let pos: Vec<[f64; 3]> = states.iter().map(|s| s.position).collect();
            let vel: Vec<[f64; 3]> = states.iter().map(|s| s.velocity).collect();
            let plan = setup.leg_plan(i, &pos, &vel).map_err(|e| RuntimeError::Replan {
                leg: i,
                step: k,
                reason: e.to_string(),
            })?;
            for (side, end) in [(0, End::Left), (1, End::Right)] {
                let entries: Vec<Kinematics> = (k + 1..=self.steps)
                    .map(|step| {
                        let s = plan.leader(end, setup.leg_time(i, step));
                        Kinematics { position: s.position, velocity: s.velocity, acceleration: s.acceleration }
                    })
                    .collect();
                self.board.write_replay(side, k + 1, &entries);
            }
            tracing::info!("leg {i}: re-planned from the chain's state at step {k}");
        }
        self.run_to_end(progress)
    }

    /// Wall-clock seconds since step 0 was released.
    pub fn running_secs(&self) -> f64 {
        self.released_at.map_or(0.0, |t| t.elapsed().as_secs_f64())
    }

    fn supervise(&mut self, target_progress: u64, progress_cb: &mut dyn FnMut(u64)) -> Result<(), RuntimeError> {
        let mut last_cb = Instant::now();
        loop {
            let p = self.progress();
            if p >= target_progress {
                progress_cb(p.saturating_sub(1));
                return Ok(());
            }
            if let Some(signal) = signals::interrupted() {
                return Err(RuntimeError::Interrupted { signal, step: p.saturating_sub(1) });
            }
            self.fire_chaos();
            if self.board.header().paced_ns_per_step > 0 {
                let b = self.paced_budget();
                if b > self.board.budget() {
                    self.board.set_budget(b);
                    if let Some(services) = self.services.as_mut() {
                        services.notify(0)?;
                        services.notify(self.n - 1)?;
                    }
                }
            }
            if signals::child_events() != self.child_events_seen {
                self.reap();
                self.handle_exits()?;
            }
            let now = Instant::now();
            // Robots waiting on the budget (paced, or paused) are not stalled.
            let waiting_on_budget = p >= self.board.budget();
            if p != self.last_progress.0 || waiting_on_budget {
                self.last_progress = (p, now);
            } else if now - self.last_progress.1 > self.step_deadline {
                // A stall may be a death whose SIGCHLD we have not seen yet.
                self.reap();
                self.handle_exits()?;
                let hung = self.hung_error((now - self.last_progress.1).as_secs_f64());
                match (&hung, self.hold) {
                    (RuntimeError::RobotHung { agent, secs, .. }, true) => {
                        // Loss by deadline: make it a real loss, then hold it fixed.
                        let (agent, since) = (*agent, self.last_progress.1);
                        let _ = self.signal_robot(agent, libc::SIGKILL);
                        self.wait_one(agent, Duration::from_secs(5));
                        self.mark_lost(agent, format!("hung (no progress for {secs:.1} s), killed"), since);
                        self.last_progress = (self.progress(), Instant::now());
                    }
                    _ => return Err(hung),
                }
            }
            if now - last_cb > Duration::from_millis(100) {
                progress_cb(p.saturating_sub(1));
                last_cb = now;
            }
            self.last_tick = Instant::now();
            std::thread::sleep(TICK);
        }
    }

    /// Reap every child that changed state (non-blocking, by pid: other swarms in the
    /// same process keep their own children).
    fn reap(&mut self) {
        self.child_events_seen = signals::child_events();
        for c in self.children.iter_mut().filter(|c| c.exit.is_none()) {
            let mut st: libc::c_int = 0;
            // Safety: waitpid on our own child's pid.
            let r = unsafe { libc::waitpid(c.pid as libc::pid_t, &mut st, libc::WNOHANG) };
            if r == c.pid as libc::pid_t {
                c.exit = Some(st);
            } else if r < 0 {
                // ECHILD: somebody else reaped it; treat as gone.
                c.exit = Some(-1);
            }
        }
    }

    /// Robots that exited without finishing: under hold they become lost, else the run ends.
    fn handle_exits(&mut self) -> Result<(), RuntimeError> {
        while let Some(e) = self.early_exit() {
            match (&e, self.hold) {
                (RuntimeError::RobotDied { agent, how, .. }, true) => {
                    let (agent, how) = (*agent, how.clone());
                    self.mark_lost(agent, format!("exited ({how})"), self.last_tick);
                }
                _ => return Err(e),
            }
        }
        Ok(())
    }

    fn wait_one(&mut self, j: usize, max: Duration) {
        let until = Instant::now() + max;
        while self.children[j].exit.is_none() && Instant::now() < until {
            self.reap();
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The first robot that exited without finishing its run, as an error.
    fn early_exit(&self) -> Option<RuntimeError> {
        self.children.iter().enumerate().find_map(|(j, c)| {
            if self.lost[j] {
                return None;
            }
            let st = c.exit?;
            let slot = self.board.slot(j);
            let finished = slot.status.load(Ordering::Acquire) == status::DONE;
            let clean = libc::WIFEXITED(st) && libc::WEXITSTATUS(st) == 0;
            if finished && clean {
                return None;
            }
            Some(RuntimeError::RobotDied {
                agent: j,
                pid: c.pid,
                step: slot.progress.load(Ordering::Acquire).saturating_sub(1),
                how: describe_exit(Some(st)),
            })
        })
    }

    fn hung_error(&self, secs: f64) -> RuntimeError {
        // The robot holding the chain is the least advanced one; among equals prefer a
        // stopped or dead process, then the lowest index.
        let mut best: Option<(u64, bool, usize)> = None;
        for j in (0..self.n).filter(|&j| !self.lost[j]) {
            let p = self.board.slot(j).progress.load(Ordering::Acquire);
            let state = proc_state(self.children[j].pid);
            let odd = !matches!(state, Some('S') | Some('R'));
            let key = (p, !odd, j);
            if best.is_none_or(|b| key < b) {
                best = Some(key);
            }
        }
        let (p, _, j) = best.unwrap_or((0, true, 0));
        let pid = self.children[j].pid;
        let state = match proc_state(pid) {
            Some('T') | Some('t') => " (process is stopped)".to_string(),
            Some('Z') => " (process is a zombie)".to_string(),
            Some(c) => format!(" (process state {c})"),
            None => " (process is gone)".to_string(),
        };
        RuntimeError::RobotHung { agent: j, pid, step: p.saturating_sub(1), secs, state }
    }

    /// Send a signal to robot j (crash simulation in tests and fault experiments).
    pub fn signal_robot(&self, j: usize, signal: i32) -> std::io::Result<()> {
        // A launch that failed part-way has fewer children than robots.
        let Some(c) = self.children.get(j) else {
            return Ok(());
        };
        if c.exit.is_some() {
            return Ok(());
        }
        // Safety: kill on our own child's pid, not yet reaped (so not reused).
        if unsafe { libc::kill(c.pid as libc::pid_t, signal) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(())
    }

    /// The latest completed state of every robot (consistent while paused by `step_to`).
    pub fn states(&self) -> Vec<Kinematics> {
        (0..self.n).map(|j| self.board.slot(j).state).collect()
    }

    /// Per-robot accounting as written so far.
    pub fn metrics(&self) -> Vec<AgentMetrics> {
        (0..self.n).map(|j| self.board.slot(j).metrics).collect()
    }

    /// Peak resident memory over the robot processes that reported it, in bytes.
    pub fn peak_rss_bytes_per_agent(&self) -> Option<u64> {
        let v: Vec<u64> =
            (0..self.n).map(|j| self.board.slot(j).peak_rss_kib.load(Ordering::Relaxed)).filter(|v| *v > 0).collect();
        v.iter().max().map(|m| m * 1024)
    }

    /// Counters summed over robots: (rejected, stale, wait timeouts).
    pub fn counters(&self) -> (u64, u64, u64) {
        let mut c = (0, 0, 0);
        for j in 0..self.n {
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
        let mut per_agent: Vec<Vec<[f64; 3]>> = (0..self.n).map(|j| self.board.records(j)).collect();
        let steps = setup.recorded_steps();
        // A lost robot is recorded at its last recorded position from then on (where its
        // neighbours hold it under the hold policy).
        for (j, r) in per_agent.iter_mut().enumerate().filter(|(j, _)| self.lost[*j]) {
            let done_j = self.board.slot(j).progress.load(Ordering::Acquire);
            let have = steps.iter().take_while(|&&k| k < done_j).count();
            if have > 0 {
                let last = r[have - 1];
                for x in r.iter_mut().skip(have) {
                    *x = last;
                }
            }
        }
        for (f, step) in steps.into_iter().enumerate() {
            if step >= done {
                break;
            }
            rec.push(step, per_agent.iter().map(|r| r[f]));
        }
        (rec, done.saturating_sub(1))
    }

    /// Stop every robot and release every resource of the run. Idempotent.
    pub fn shutdown(&mut self) {
        if self.shut_down {
            return;
        }
        self.shut_down = true;
        let t0 = Instant::now();
        self.reap();
        tracing::info!(
            "shutdown: {} of {} robots already exited",
            self.children.iter().filter(|c| c.exit.is_some()).count(),
            self.n
        );
        self.board.request_stop();
        // Wake the robots still running so they see the stop word at once (a notifier is
        // created per robot on first use, so robots that are gone cost nothing).
        if let Some(s) = self.services.as_mut() {
            for (j, c) in self.children.iter().enumerate() {
                if c.exit.is_none() {
                    let _ = s.notify(j);
                }
            }
        }
        self.wait_exit(self.grace / 2);
        for j in 0..self.n {
            let _ = self.signal_robot(j, libc::SIGTERM);
        }
        self.wait_exit(self.grace / 2);
        for j in 0..self.n {
            let _ = self.signal_robot(j, libc::SIGKILL);
        }
        self.wait_exit(Duration::from_secs(10));
        tracing::info!("robots gone {:.3} s after stop", t0.elapsed().as_secs_f64());
        if let Err(e) = cleanup_dead_nodes(&self.domain) {
            tracing::warn!("cleaning up dead robots of {}: {e}", self.domain.tag());
        }
        self.services = None; // removes the services (and the domain's last files)
        let _ = std::fs::remove_file(&self.board_path);
        tracing::info!("run resources released {:.3} s after stop", t0.elapsed().as_secs_f64());
    }

    /// Reap until every child is gone or `max` passes.
    fn wait_exit(&mut self, max: Duration) {
        let until = Instant::now() + max;
        loop {
            self.reap();
            if self.children.iter().all(|c| c.exit.is_some()) || Instant::now() >= until {
                return;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn describe_exit(st: Option<i32>) -> String {
    match st {
        None => "still running".into(),
        Some(-1) => "reaped elsewhere".into(),
        Some(st) if libc::WIFSIGNALED(st) => format!("killed by signal {}", libc::WTERMSIG(st)),
        Some(st) if libc::WIFEXITED(st) => format!("exit code {}", libc::WEXITSTATUS(st)),
        Some(st) => format!("wait status {st}"),
    }
}

/// The process state letter from /proc (R, S, T, Z, ...), None if it is gone.
fn proc_state(pid: u32) -> Option<char> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) S ..." — comm may contain spaces, so split after the last ')'.
    text.rsplit_once(')').and_then(|(_, rest)| rest.trim_start().chars().next())
}

/// Wall-clock nanoseconds per step in paced mode (0: lockstep).
fn paced_ns_per_step(setup: &Setup) -> u64 {
    let rtf = setup.scenario.runtime.real_time_factor;
    if rtf > 0.0 {
        ((setup.dt_secs / rtf) * 1e9).round().max(1.0) as u64
    } else {
        0
    }
}

/// A 64-bit run id from the domain tag (FNV-1a): messages of other runs are rejected.
fn run_id_of(tag: &str) -> u64 {
    tag.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Each robot costs the orchestrator a few descriptors (its service handles): lift the
/// soft limit to the hard one.
fn raise_fd_limit() {
    // Safety: plain getrlimit/setrlimit on our own process.
    unsafe {
        let mut r: libc::rlimit = std::mem::zeroed();
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) == 0 && r.rlim_cur < r.rlim_max {
            r.rlim_cur = r.rlim_max;
            libc::setrlimit(libc::RLIMIT_NOFILE, &r);
        }
    }
}

/// Whether `dir` holds `wavechain-agent` and `wavechain-leader` of this very build
/// (each asked for its `--build-id`).
pub fn dedicated_matches(dir: &Path) -> bool {
    ["wavechain-agent", "wavechain-leader"].iter().all(|name| {
        let exe = dir.join(name);
        exe.is_file()
            && Command::new(&exe).arg("--build-id").stdin(Stdio::null()).stderr(Stdio::null()).output().is_ok_and(|o| {
                o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == wavechain_agent::board::BUILD_ID
            })
    })
}

/// Where the board of a run in `dir` would be (for tests checking cleanup).
pub fn board_files(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .map(|rd| rd.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "board")).collect())
        .unwrap_or_default()
}
