//! One host's slice of a chain across hosts, as the host daemon runs it: the one-host
//! runtime (`runtime::Swarm::launch_slice`: the host's own iceoryx2 domain and run board,
//! its robots spawned and supervised by the same code as a one-host run) plus one
//! [`Relay`] per cut of the slice. Stepped by the daemon between control requests
//! ([`SliceRun::tick`]); its recording goes back to the orchestrator ([`SliceRun::recording`]).

use std::path::Path;
use std::time::{Duration, Instant};

use zenoh::Session;

use super::assign::CONTROL_TIMEOUT;
use super::protocol::{replay_fingerprint, Assignment, Handover, Slice, SliceRecording, SliceStates, WireMetrics};
use super::relay::{Relay, RelaySpec};
use crate::runtime::{LaunchOptions, RobotBin, SliceLaunch, Swarm};
use crate::setup::Setup;

/// How long the links of a slice may take to connect once it is released.
pub(crate) const CONNECT_TIMEOUT: Duration = Duration::from_secs(20);

/// How much longer than the step deadline a cut robot waits on a link that carries
/// nothing before its relay gives up on the link (`relay::RelaySpec::silence`): the other
/// host's supervisor has its step deadline to judge its own robots (a loss it finds comes
/// over the link as a notice) and this much more; the orchestrator's hung check (the step
/// deadline plus its control timeout) comes later, so under `hold` the chain runs on
/// before the orchestrator would call it hung.
const LINK_GRACE: Duration = Duration::from_secs(CONTROL_TIMEOUT.as_secs() / 2);

/// A slice on this host.
pub struct SliceRun {
    pub slice: Slice,
    setup: Setup,
    // Relays before the swarm: dropped first, so their ports go before the services do.
    relays: Vec<Relay>,
    swarm: Swarm,
    budget: Option<u64>,
    released_at: Option<Instant>,
    wall_secs: Option<f64>,
    startup_secs: f64,
}

impl SliceRun {
    /// Launches the slice's robots (board under `board_dir`, or anonymous) and its relays; returns once
    /// every robot and relay is connected on the host. Step 0 is not released.
    pub fn start(
        session: &Session,
        a: &Assignment,
        setup: Setup,
        board_dir: Option<&Path>,
    ) -> Result<SliceRun, String> {
        let t0 = Instant::now();
        let opts = LaunchOptions {
            robot_bin: RobotBin::SelfExe,
            board_dir: board_dir.map(Path::to_path_buf),
            handle_interrupts: true,
        };
        let launch = SliceLaunch { first: a.slice.first, last: a.slice.last, run_id: SliceLaunch::run_id_of(&a.run) };
        let swarm =
            Swarm::launch_slice(&setup, &opts, Some(launch)).map_err(|e| format!("starting {}: {e}", a.slice))?;
        let n = setup.n_agents;
        let mut cuts = Vec::new();
        if a.slice.first > 0 {
            cuts.push((a.slice.first, a.slice.first - 1));
        }
        if a.slice.last + 1 < n {
            cuts.push((a.slice.last, a.slice.last + 1));
        }
        // The step deadline as the orchestrator applies it (a paced step may take its
        // wall-clock period before anything moves), then the grace.
        let rt = &setup.scenario.runtime;
        let mut deadline = Duration::from_secs_f64(rt.step_deadline_secs);
        if rt.real_time_factor > 0.0 {
            deadline += Duration::from_secs_f64((setup.dt_secs / rt.real_time_factor).min(3600.0));
        }
        let hold = setup.scenario.on_neighbor_loss != wavechain_config::NeighborLoss::Abort;
        let mut relays = Vec::new();
        for (local, remote) in cuts {
            let spec = RelaySpec {
                run: a.run.clone(),
                board: swarm.board_path().to_path_buf(),
                domain: swarm.domain().tag().to_string(),
                n_agents: n,
                steps: setup.steps,
                local,
                remote,
                silence: deadline + LINK_GRACE,
                hold,
            };
            relays.push(Relay::start(session, spec)?);
        }
        Ok(SliceRun {
            slice: a.slice,
            setup,
            relays,
            swarm,
            budget: None,
            released_at: None,
            wall_secs: None,
            startup_secs: t0.elapsed().as_secs_f64(),
        })
    }

    pub fn startup_secs(&self) -> f64 {
        self.startup_secs
    }

    /// The robots may step up to `to_step` (applied at once if released, else at release).
    pub fn set_budget(&mut self, to_step: u64) -> Result<(), String> {
        self.budget = Some(to_step);
        if self.released_at.is_some() {
            self.swarm.grant(to_step.saturating_add(1)).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// Step 0 may start: every link of the slice must be connected (bounded), then the
    /// budget (the whole run unless the orchestrator set one) is granted.
    pub fn release(&mut self) -> Result<(), String> {
        let until = Instant::now() + CONNECT_TIMEOUT;
        while let Some(r) = self.relays.iter().find(|r| !r.connected()) {
            if let Some(e) = r.failure() {
                return Err(e);
            }
            if Instant::now() >= until {
                return Err(format!(
                    "the link of robots {} <-> {} did not connect within {} s",
                    r.local,
                    r.remote,
                    CONNECT_TIMEOUT.as_secs()
                ));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.released_at = Some(Instant::now());
        let to_step = self.budget.unwrap_or(self.setup.steps);
        self.swarm.grant(to_step.saturating_add(1)).map_err(|e| e.to_string())
    }

    /// One look at the slice: `Ok(true)` once every robot completed the last step.
    pub fn tick(&mut self) -> Result<bool, String> {
        if self.wall_secs.is_some() {
            return Ok(true);
        }
        if let Some(e) = self.relays.iter().find_map(Relay::failure) {
            return Err(e);
        }
        let done = self.swarm.tick(self.setup.steps + 1).map_err(|e| e.to_string())?;
        if done {
            self.wall_secs = Some(self.released_at.map_or(0.0, |t| t.elapsed().as_secs_f64()));
        }
        Ok(done)
    }

    /// The slowest and fastest robot's last completed step (0 before step 0 completed).
    pub fn steps_min_max(&self) -> (u64, u64) {
        let b = self.swarm.board();
        let p: Vec<u64> = self
            .swarm
            .local()
            .map(|j| b.slot(j).progress.load(std::sync::atomic::Ordering::Acquire).saturating_sub(1))
            .collect();
        (p.iter().copied().min().unwrap_or(0), p.iter().copied().max().unwrap_or(0))
    }

    /// The slice's robots lost so far (under `hold`/`bridge`), and the robots across a
    /// cut whose silent link a relay gave up on (held here).
    pub fn lost(&self) -> Vec<usize> {
        let mut lost = self.swarm.lost_robots();
        lost.extend(self.relays.iter().filter_map(Relay::gave_up).map(|g| g.remote));
        lost.sort_unstable();
        lost
    }

    /// The slice's fault information: its supervisor's, plus one detection per robot
    /// across a cut held because its link went silent.
    fn faults(&self) -> crate::faults::FaultInfo {
        let mut f = self.swarm.fault_info();
        for g in self.relays.iter().filter_map(Relay::gave_up) {
            f.lost.push(g.remote);
            f.detections.push(crate::faults::Detection {
                agent: g.remote,
                pid: 0,
                how: format!(
                    "across the cut from robot {}: nothing came over the link for {:.1} s (its host out of reach); held",
                    g.local, g.silent_secs
                ),
                last_published_step: g.last_step,
                detected_at_secs: self.released_at.map_or(0.0, |t| g.at.saturating_duration_since(t).as_secs_f64()),
                latency_secs: g.silent_secs,
            });
        }
        f.lost.sort_unstable();
        f
    }

    /// Each cut's per-step waits so far, the left cut first.
    pub fn links(&self) -> Vec<super::protocol::LinkLatency> {
        self.relays.iter().map(Relay::latency).collect()
    }

    /// Robots `first..=last` of another host are lost: the relays next to them hold them.
    pub fn remote_host_lost(&self, first: usize, last: usize) {
        for r in self.relays.iter().filter(|r| (first..=last).contains(&r.remote)) {
            r.remote_host_lost();
        }
    }

    /// The slice's robots' states at `step`, if every one of them completed `step` and
    /// none went further (the budget paused them there: the states are consistent).
    pub fn states(&self, run: &str, step: u64) -> Result<SliceStates, String> {
        let (lo, hi) = self.steps_min_max();
        if self.swarm.progress() != step + 1 || lo != step || hi != step {
            return Err(format!("{} is not paused at step {step} (its robots are at steps {lo}..={hi})", self.slice));
        }
        let b = self.swarm.board();
        let states: Vec<_> = self.swarm.local().map(|j| b.state(j)).collect();
        Ok(SliceStates {
            run: run.to_string(),
            slice: self.slice,
            step,
            positions: states.iter().map(|s| s.position).collect(),
            velocities: states.iter().map(|s| s.velocity).collect(),
        })
    }

    /// A hand-over (`[[legs]]`): a slice holding a leader re-plans the leg from the
    /// chain's states (the one-host rule, `runtime::handover_replay`) and rewrites its
    /// board's replay from the step after the hand-over, as a one-host run does; only if
    /// its entries have the orchestrator's fingerprint. A slice without a leader has
    /// nothing of the plan on its board that its robots read, so it only checks the step.
    pub fn hand_over(&self, h: &Handover) -> Result<(), String> {
        let n = self.setup.n_agents;
        let here = self.states(&h.run, h.step)?;
        if h.leg == 0 || h.leg >= self.setup.legs.len() || self.setup.legs[h.leg].handover_step != h.step {
            return Err(format!("leg {} does not hand over at step {} in this scenario", h.leg, h.step));
        }
        if h.positions.len() != n || h.velocities.len() != n {
            return Err(format!("{} states sent for a chain of {n} robots", h.positions.len()));
        }
        // The states sent for this slice's robots must be the ones its board holds.
        let ours = self.slice.first..=self.slice.last;
        let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        if bits(&h.positions[ours.clone()]) != bits(&here.positions)
            || bits(&h.velocities[ours]) != bits(&here.velocities)
        {
            return Err(format!(
                "the states sent for {} are not the ones of its robots at step {}",
                self.slice, h.step
            ));
        }
        if !self.slice.contains(0) && !self.slice.contains(n - 1) {
            return Ok(());
        }
        let replay = crate::runtime::handover_replay(&self.setup, h.leg, &h.positions, &h.velocities)
            .map_err(|e| e.to_string())?;
        let mine = replay_fingerprint(&replay);
        if mine != h.replay_fingerprint {
            return Err(format!(
                "leg {}: this host's replay from step {} is {mine}, the orchestrator's {}: the same states gave different numbers",
                h.leg,
                h.step + 1,
                h.replay_fingerprint
            ));
        }
        self.swarm.write_replay_from(h.step + 1, &replay);
        Ok(())
    }

    /// What the slice's robots recorded: every frame from `from_frame` on that the whole
    /// slice completed.
    pub fn recording(&self, run: &str, from_frame: u64) -> SliceRecording {
        let b = self.swarm.board();
        let done = self.swarm.progress();
        let from = from_frame as usize;
        let records = self.swarm.local_records(&self.setup, from);
        let mut steps = Vec::new();
        let mut positions = Vec::new();
        // One page at most: a reply stays within `MAX_REPLY_BYTES` whatever the slice.
        let page = super::protocol::recording_page_frames(self.slice.len());
        for (f, step) in self.setup.recorded_steps().into_iter().enumerate().skip(from).take(page) {
            if step >= done {
                break;
            }
            steps.push(step);
            positions.extend(records.iter().map(|r| r[f - from]));
        }
        let states: Vec<_> = self.swarm.local().map(|j| b.state(j)).collect();
        SliceRecording {
            run: run.to_string(),
            slice: self.slice,
            steps,
            positions,
            final_position: states.iter().map(|s| s.position).collect(),
            final_velocity: states.iter().map(|s| s.velocity).collect(),
            metrics: self.swarm.local().map(|j| WireMetrics::from(&b.metrics(j))).collect(),
            wall_secs: self.wall_secs.unwrap_or_else(|| self.released_at.map_or(0.0, |t| t.elapsed().as_secs_f64())),
            startup_secs: self.startup_secs,
            links: self.links(),
            faults: self.faults(),
        }
    }

    /// Stops the relays and the robots and releases every resource of the slice.
    pub fn stop(mut self) {
        for r in &mut self.relays {
            r.stop();
        }
        self.swarm.shutdown();
    }
}
