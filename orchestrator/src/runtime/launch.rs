//! Bringing a run up and down: the domain's services, the run board, spawning every
//! robot, the bounded wait for their ready reports; and the teardown that releases all
//! of it (stop word, SIGTERM, SIGKILL, reap, dead-node cleanup, services, board file).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rustix::process::Signal;
use wavechain_agent::board::{loss, Board, BoardError, BoardInit, FeedbackInit, LegParams};
use wavechain_agent::integrate::Kinematics;
use wavechain_agent::transport::{
    cleanup_dead_nodes, cleanup_stale_domains, remove_domain_if_last, ChainServices, Domain, TransportError,
};
use wavechain_config::NeighborLoss;
use wavechain_leader::End;

use super::children::{describe_exit, Child};
use super::{LaunchOptions, RuntimeError, Swarm, TAG_BASE};
use crate::setup::Setup;
use crate::signals;

/// How long one robot wait lasts before it re-checks stop word and parent.
const WAIT_SLICE_MS: u64 = 250;

/// One host's part of a chain across hosts: the robots `first..=last` (the chain's
/// services and board are made whole, so every robot keeps its index, neighbours and
/// board slot), under a run id every host of the run shares (so that a state relayed
/// from another host passes the receiving robot's run check like a local one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SliceLaunch {
    pub first: usize,
    pub last: usize,
    pub run_id: u64,
}

impl SliceLaunch {
    /// The run id of a chain across hosts, from the run's name (the same on every host).
    pub fn run_id_of(run: &str) -> u64 {
        run_id_of(run)
    }
}

impl Swarm {
    /// Spawn the chain and wait until every robot is connected. Step 0 is not released.
    pub fn launch(setup: &Setup, opts: &LaunchOptions) -> Result<Swarm, RuntimeError> {
        Swarm::launch_slice(setup, opts, None)
    }

    /// [`Swarm::launch`] of the robots of `slice` only (`None`: the whole chain). The
    /// supervisor, progress and teardown cover those robots; the robots at the slice's ends
    /// see the neighbours beyond it through whoever opens those robots' ports (the relay
    /// of a chain across hosts, `crate::hosts::relay`). They do not know they are at a cut.
    /// Kept whole: one ordered sequence on the swarm it builds (stale resources, board,
    /// spawn, services released as they appear, pinning) whose order its comments explain.
    pub fn launch_slice(
        setup: &Setup,
        opts: &LaunchOptions,
        slice: Option<SliceLaunch>,
    ) -> Result<Swarm, RuntimeError> {
        let t0 = Instant::now();
        signals::install_handlers(opts.handle_interrupts);
        // Resources of earlier runs whose orchestrator died (e.g. SIGKILL): never waits.
        match cleanup_stale_domains(TAG_BASE) {
            Ok(0) => {}
            Ok(k) => tracing::info!("cleaned up {k} stale run domain(s)"),
            Err(e) => tracing::warn!("stale domain cleanup: {e}"),
        }
        for dir in std::iter::once(Path::new(super::BOARD_DIR)).chain(opts.board_dir.as_deref()) {
            match remove_stale_boards(dir) {
                0 => {}
                k => tracing::info!("removed {k} stale run board(s) in {}", dir.display()),
            }
        }
        let n = setup.n_agents;
        let rt = &setup.scenario.runtime;
        let domain = Domain::new(&Domain::unique_tag(TAG_BASE))?;
        let replay: [Vec<Kinematics>; 2] =
            [End::Left, End::Right].map(|end| setup.replay(&setup.plan, 0, end, 0..=setup.steps));
        let start: Vec<Kinematics> = (0..n)
            .map(|j| Kinematics {
                position: setup.start_position[j],
                velocity: setup.start_velocity[j],
                acceleration: [0.0; 3],
            })
            .collect();
        let run_id = slice.map_or_else(|| run_id_of(domain.tag()), |s| s.run_id);
        let local = slice.map_or(0..n, |s| s.first..s.last + 1);
        let init = BoardInit {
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
                    let params = (0..n).map(|j| LegParams { forcing: l.forcing[j], target: l.targets[j] }).collect();
                    (l.handover_step, params)
                })
                .collect::<Vec<_>>(),
            feedback: FeedbackInit {
                from_step: setup.post.from_step,
                damping_weight: setup.post.damping_weight,
                absorbing: setup.post.absorbing,
                c_over_h: setup.post.c_over_h,
                absorb_offset: setup.post.absorb_offset,
            },
            on_neighbor_loss: match setup.scenario.on_neighbor_loss {
                NeighborLoss::Hold => loss::HOLD,
                NeighborLoss::Bridge => loss::BRIDGE,
                NeighborLoss::Abort => loss::ABORT,
            },
            bridge_forcing: &wavechain_agent::law::bridge_forcings(setup.gain, &setup.targets),
            law_id: setup.law.id(),
        };
        let (board, board_path) = match &opts.board_dir {
            None => Board::create_anonymous(&format!("wc_{}.board", domain.tag()), &init)?,
            Some(dir) => {
                std::fs::create_dir_all(dir)
                    .map_err(|source| BoardError::Io { path: dir.display().to_string(), source })?;
                let path = super::board_path(dir, domain.tag());
                (Board::create(&path, &init)?, path)
            }
        };
        let mut swarm = Swarm {
            n,
            local: local.clone(),
            steps: setup.steps,
            step_deadline: Duration::from_secs_f64(rt.step_deadline_secs),
            grace: Duration::from_secs_f64(rt.shutdown_grace_secs),
            domain,
            services: None,
            board,
            board_path,
            children: Vec::with_capacity(n),
            child_events: signals::ChildEvents::new(),
            startup_secs: 0.0,
            released_at: None,
            last_progress: (0, Instant::now()),
            shut_down: false,
            hold: setup.scenario.on_neighbor_loss != NeighborLoss::Abort,
            bridge: setup.scenario.on_neighbor_loss == NeighborLoss::Bridge,
            lost: vec![false; n],
            detections: Vec::new(),
            // A host signals its own robots only.
            chaos: crate::faults::chaos_schedule(&setup.scenario)
                .into_iter()
                .filter(|e| local.contains(&e.agent))
                .collect(),
            last_tick: Instant::now(),
            paced_target: 0,
            law: setup.law.clone(),
        };
        // From here on, Drop tears everything down if anything fails.
        //
        // The robots are spawned before their services exist: each service holds a few
        // descriptors in this process (about 6 per robot), every spawned child inherits
        // the whole descriptor table and closes it again at exec, so spawning after the
        // services cost O(N) per robot, O(N^2) in all (1.5 s of CPU at N = 1000). A robot
        // maps the board and waits on its slot's `services_ready` word; each is released
        // as soon as its own and its neighbours' services exist, while the rest are
        // still being created (releasing all of them at the end is slower: 1000 robots
        // opening their ports at once contend for the same files).
        tracing::info!("run board created at {:.3} s", t0.elapsed().as_secs_f64());
        if rt.template && Swarm::can_template(&opts.robot_bin) {
            swarm.spawn_from_template(&opts.robot_bin, Duration::from_secs_f64(rt.startup_deadline_secs))?;
        } else {
            for j in local.clone() {
                let pid = swarm.spawn_robot(j, &opts.robot_bin)?;
                swarm.children.push(Child { pid, exit: None });
            }
        }
        tracing::info!("{} robots spawned at {:.3} s", local.len(), t0.elapsed().as_secs_f64());
        let board = &swarm.board;
        let services = ChainServices::create_with(&swarm.domain, n, &mut |j| {
            // Robot j-1's right neighbour now exists too.
            if j >= 1 {
                board.release_services(j - 1);
            }
        })?;
        swarm.board.release_services(n - 1);
        swarm.services = Some(services);
        tracing::info!("{n} robots' services created at {:.3} s", t0.elapsed().as_secs_f64());
        swarm.wait_all_ready(Duration::from_secs_f64(rt.startup_deadline_secs))?;
        // Pinned once all are ready, not as they start: robots start in chain order (their
        // services are created in that order), so with slices pinned from the start the
        // first slice's core went idle while the last slice was still starting (one core
        // of two idle for about a second at N = 1000). A robot has one thread, so pinning
        // its pid pins all of it.
        if rt.pin {
            crate::affinity::pin_chain(&swarm.pids());
        }
        swarm.startup_secs = t0.elapsed().as_secs_f64();
        swarm.last_progress = (0, Instant::now());
        Ok(swarm)
    }

    fn wait_all_ready(&mut self, deadline: Duration) -> Result<(), RuntimeError> {
        let until = Instant::now() + deadline;
        loop {
            let services = self.services.as_mut().ok_or(RuntimeError::Finished)?;
            match services.wait_ready_among(self.local.clone(), Duration::from_millis(50)) {
                Ok(()) => return Ok(()),
                Err(TransportError::NotReady { missing, n_agents }) => {
                    if let Some(signal) = signals::interrupted() {
                        return Err(RuntimeError::Interrupted { signal, step: 0 });
                    }
                    self.reap();
                    if let Some((i, c)) = self.children.iter().enumerate().find(|(_, c)| c.exit.is_some()) {
                        let agent = self.local.start + i;
                        return Err(RuntimeError::StartupExit { agent, pid: c.pid, how: describe_exit(c.exit) });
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
                Err(e) => {
                    // A robot's exit can interrupt the wait (SIGCHLD): name it, not the wait.
                    self.reap();
                    if let Some((i, c)) = self.children.iter().enumerate().find(|(_, c)| c.exit.is_some()) {
                        let agent = self.local.start + i;
                        return Err(RuntimeError::StartupExit { agent, pid: c.pid, how: describe_exit(c.exit) });
                    }
                    return Err(e.into());
                }
            }
        }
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
            self.local.len()
        );
        self.board.request_stop();
        // Wake the robots still running so they see the stop word at once (a notifier is
        // created per robot on first use, so robots that are gone cost nothing).
        if let Some(s) = self.services.as_mut() {
            for (i, c) in self.children.iter().enumerate() {
                if c.exit.is_none() {
                    let _ = s.notify(self.local.start + i);
                }
            }
        }
        self.wait_exit(self.grace / 2);
        for j in self.local.clone() {
            let _ = self.signal_robot(j, Signal::TERM.as_raw());
        }
        self.wait_exit(self.grace / 2);
        for j in self.local.clone() {
            let _ = self.signal_robot(j, Signal::KILL.as_raw());
        }
        self.wait_exit(Duration::from_secs(10));
        tracing::info!("robots gone {:.3} s after stop", t0.elapsed().as_secs_f64());
        if let Err(e) = cleanup_dead_nodes(&self.domain) {
            tracing::warn!("cleaning up dead robots of {}: {e}", self.domain.tag());
        }
        match self.services.take() {
            // Dropping the services removes them (and the domain's last files).
            Some(services) => drop(services),
            // The launch failed before the services existed, or part-way through creating
            // them (which removes what it had created): remove what the robots released
            // by then left, and the domain's last file.
            None => {
                if let Err(e) = remove_domain_if_last(&self.domain, Duration::from_secs(2)) {
                    tracing::warn!("removing the files of {}: {e}", self.domain.tag());
                }
            }
        }
        if !self.board.is_anonymous() {
            let _ = std::fs::remove_file(&self.board_path);
        }
        tracing::info!("run resources released {:.3} s after stop", t0.elapsed().as_secs_f64());
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Removes the run boards in `dir` (`wc_<TAG_BASE><pid>-...board`) whose orchestrator
/// (the pid in the tag) is gone: a board is made before any robot or node of its run, so
/// the domain's node liveness cannot speak for it, and the creator's pid is all that
/// marks it as in use. Robots of such a run that are still leaving keep their mapping; the
/// last of them finds the file gone, which is what it was about to do. A pid reused by
/// another live process keeps its dead run's board (a leak, not a block: every run has its
/// own tag). Returns how many it removed.
pub fn remove_stale_boards(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(board_creator) else {
            continue;
        };
        if !wavechain_agent::procstat::alive(pid) && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// The creator's pid of a run board's file name (`wc_wcrun-<pid>-<seq>-<hex>.board`).
fn board_creator(file_name: &str) -> Option<u64> {
    let tag = file_name.strip_prefix("wc_")?.strip_suffix(".board")?;
    let pid = tag.strip_prefix(TAG_BASE)?.split('-').next()?;
    pid.parse().ok().filter(|&p| p > 0)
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

/// Whether `dir` holds `wavechain-agent` and `wavechain-leader` that speak this
/// orchestrator's protocol (board/wire layout version) and know every law this binary
/// knows (the law set), of whatever build: each is asked `--protocol` (bounded: a binary
/// that does not answer within 5 s is refused). The error names the binary and what
/// differs.
///
/// `dir` may also be one executable serving as both (a user's `wavechain`-like binary,
/// asked `__robot wavechain-agent --protocol`).
pub fn robots_speak(dir: &Path) -> Result<(), String> {
    let need = wavechain_agent::law::registry().names();
    for name in ["wavechain-agent", "wavechain-leader"] {
        let (exe, hidden) = if dir.is_dir() { (dir.join(name), false) } else { (dir.to_path_buf(), true) };
        if !exe.is_file() {
            return Err(format!("{} not found", exe.display()));
        }
        let answer = ask_protocol(&exe, hidden.then_some(name)).map_err(|e| format!("{}: {e}", exe.display()))?;
        wavechain_agent::process::protocol_matches(&answer, &need).map_err(|e| format!("{}: {e}", exe.display()))?;
    }
    Ok(())
}

/// `exe --protocol`, with a deadline.
fn ask_protocol(exe: &Path, hidden: Option<&str>) -> Result<String, String> {
    let mut cmd = Command::new(exe);
    if let Some(name) = hidden {
        cmd.arg("__robot").arg(name);
    }
    let mut child = cmd
        .arg("--protocol")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start it: {e}"))?;
    match super::children::wait_within(&mut child, Instant::now() + Duration::from_secs(5)) {
        Ok(Some(st)) => {
            let mut out = String::new();
            if let Some(mut o) = child.stdout.take() {
                let _ = std::io::Read::read_to_string(&mut o, &mut out);
            }
            if st.success() {
                Ok(out)
            } else {
                Err(format!("`--protocol` failed ({st})"))
            }
        }
        Ok(None) => Err("no answer to `--protocol` within 5 s".into()),
        Err(e) => Err(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_board_is_stale_only_once_its_creator_is_gone() {
        assert_eq!(board_creator("wc_wcrun-4242-3-1f2e.board"), Some(4242));
        assert_eq!(board_creator("wc_wcrun-4242-3-1f2e_x.event"), None);
        assert_eq!(board_creator("wc_other-4242-3.board"), None);
        assert_eq!(board_creator("wc_wcrun-0-1-2.board"), None);
        let dir = std::env::temp_dir().join(format!("wc-stale-boards-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        // A process that has come and gone (reaped): its pid is free.
        let mut gone = Command::new("true").spawn().unwrap_or_else(|e| panic!("{e}"));
        let dead = gone.id();
        let _ = gone.wait();
        let live = std::process::id();
        let dead_board = crate::runtime::board_path(&dir, &format!("{TAG_BASE}{dead}-0-ab"));
        let live_board = crate::runtime::board_path(&dir, &format!("{TAG_BASE}{live}-0-ab"));
        let other = dir.join("wc_notarun.board");
        for p in [&dead_board, &live_board, &other] {
            std::fs::write(p, b"x").unwrap_or_else(|e| panic!("{e}"));
        }
        assert_eq!(remove_stale_boards(&dir), 1);
        assert!(!dead_board.exists(), "the dead run's board is left");
        assert!(live_board.exists() && other.exists(), "a live run's board or a foreign file was removed");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
