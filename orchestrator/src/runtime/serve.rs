//! Serving (`wavechain run --serve`): a chain kept running at the wall clock's pace and
//! given new targets while it runs (docs/serve.md).
//!
//! The robots step in lockstep (the board's `paced_ns_per_step` is 0); the orchestrator
//! paces the chain by raising the step budget with the wall clock, so a served run is
//! real time and still reproducible bit for bit by the simulator. A new target starts a
//! leg at the hand-over step `k` = the budget on the board when it is accepted: no robot
//! has computed step `k` (only the orchestrator raises the budget), so the leg's forcing
//! and target reach every robot before it computes `k` ([`Board::push_leg`]). The chain
//! is paused once step `k` is complete, the leg's plan is made (and refined) from the
//! robots' states there as a `[[legs]]` run's is, the leaders' replay is rewritten, and
//! the budget follows the wall clock again (the steps the pause held back run at once:
//! the arrival keeps its wall-clock time).
//!
//! [`Board::push_leg`]: wavechain_agent::board::Board::push_leg

use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

use wavechain_agent::board::LegParams;
use wavechain_config::first_step_at;

use super::legs::handover_replay;
use super::{RuntimeError, Swarm};
use crate::serve::{validate_target, TargetError};
use crate::setup::Setup;

/// How often the serve loop paces the budget, looks at the chain and for a target.
const TICK: Duration = Duration::from_millis(2);

/// What a served run reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum ServeEvent {
    /// A target became leg `leg`: it took over at `handover_step`, the chain arrives at
    /// `arrive_step`.
    Accepted { leg: usize, handover_step: u64, arrive_step: u64 },
    /// A target was refused; the chain goes on as it was.
    Refused(TargetError),
    /// The chain completed leg `leg`'s arrival step `step`.
    Arrived { leg: usize, step: u64 },
}

/// How a served run ended (each a clean end: the recording is complete up to `step`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServeEnd {
    /// SIGINT or SIGTERM (with the CLI's handlers).
    Interrupted { step: u64 },
    /// The target source closed: the chain completed its last leg's window (arrival +
    /// 2/c, as the legs' error windows), then stopped.
    Drained { step: u64 },
    /// The run's last step (`duration_secs`: the board's bound).
    Horizon { step: u64 },
}

impl ServeEnd {
    /// The last step every robot completed.
    pub fn step(&self) -> u64 {
        match *self {
            ServeEnd::Interrupted { step } | ServeEnd::Drained { step } | ServeEnd::Horizon { step } => step,
        }
    }
}

/// The pace of a served run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServeOptions {
    /// Wall-clock nanoseconds per step (at least 1).
    pub ns_per_step: u64,
}

impl ServeOptions {
    /// `real_time_factor` simulated seconds per wall-clock second (> 0; else real time).
    pub fn paced(setup: &Setup, real_time_factor: f64) -> ServeOptions {
        let rtf = if real_time_factor > 0.0 && real_time_factor.is_finite() { real_time_factor } else { 1.0 };
        ServeOptions { ns_per_step: ((setup.dt_secs / rtf) * 1e9).round().max(1.0) as u64 }
    }
}

/// The pacing clock of one served run.
struct Pace {
    origin: Instant,
    ns_per_step: u64,
}

impl Pace {
    /// Steps publishable by now.
    fn budget(&self) -> u64 {
        let ns = u64::try_from(self.origin.elapsed().as_nanos()).unwrap_or(u64::MAX);
        (ns / self.ns_per_step).saturating_add(1)
    }
}

impl Swarm {
    /// Serve the chain: paced at `opts`, each target from `targets` checked
    /// ([`validate_target`]) and, if good, made the next leg (pushed onto `setup`, as a
    /// `[[legs]]` entry). Ends cleanly on SIGINT/SIGTERM (when the launch installed the
    /// handlers), when `targets` is closed (after the last leg's window) or at the run's
    /// last step. `Err` only as a run does: a robot's death or hang, or a plan that fails
    /// at the hand-over although the target's trial plan did not.
    pub fn serve(
        &mut self,
        setup: &mut Setup,
        targets: &Receiver<Vec<[f64; 3]>>,
        opts: &ServeOptions,
        events: &mut dyn FnMut(ServeEvent),
    ) -> Result<ServeEnd, RuntimeError> {
        if self.board.header().paced_ns_per_step != 0 {
            return Err(RuntimeError::ServePaced);
        }
        let pace = Pace { origin: Instant::now(), ns_per_step: opts.ns_per_step.max(1) };
        self.grant(1)?;
        let mut cap = self.steps + 1;
        let mut draining = false;
        let mut arrived = 0;
        loop {
            match self.paced_tick(&pace, cap) {
                Ok(false) => {}
                Ok(true) => {
                    let step = self.progress().saturating_sub(1);
                    self.report_arrivals(setup, &mut arrived, events);
                    return Ok(if draining { ServeEnd::Drained { step } } else { ServeEnd::Horizon { step } });
                }
                Err(RuntimeError::Interrupted { step, .. }) => return Ok(ServeEnd::Interrupted { step }),
                Err(e) => return Err(e),
            }
            self.report_arrivals(setup, &mut arrived, events);
            if !draining {
                match targets.try_recv() {
                    Ok(points) => match self.take_target(setup, points, &pace) {
                        Ok(event) => events(event),
                        Err(RuntimeError::Interrupted { step, .. }) => return Ok(ServeEnd::Interrupted { step }),
                        Err(e) => return Err(e),
                    },
                    Err(TryRecvError::Empty) => {}
                    Err(TryRecvError::Disconnected) => {
                        draining = true;
                        cap = drain_end(setup).min(self.steps) + 1;
                    }
                }
            }
            std::thread::sleep(TICK);
        }
    }

    /// One look of the serve loop: the budget raised to what the wall clock allows (at
    /// most `cap`), then the supervisor's tick. `Ok(true)` once the chain's progress
    /// reached `cap`.
    fn paced_tick(&mut self, pace: &Pace, cap: u64) -> Result<bool, RuntimeError> {
        let b = pace.budget().min(cap).min(self.steps + 1);
        if b > self.board.budget() {
            // Not `grant`: raising the budget is no progress, the stall clock runs on.
            self.board.set_budget(b);
            let services = self.services.as_mut().ok_or(RuntimeError::Finished)?;
            services.notify(self.local.start)?;
            services.notify(self.local.end - 1)?;
        }
        self.tick(cap)
    }

    /// A target: checked, then the next leg (hand-over at the budget on the board), or
    /// refused with nothing changed.
    fn take_target(
        &mut self,
        setup: &mut Setup,
        points: Vec<[f64; 3]>,
        pace: &Pace,
    ) -> Result<ServeEvent, RuntimeError> {
        let k = self.board.budget();
        let (pos, vel) = self.positions_velocities();
        let spec = match validate_target(setup, points, k, &pos, &vel) {
            Ok(spec) => spec,
            Err(e) => return Ok(ServeEvent::Refused(e)),
        };
        let arrive_step = first_step_at(spec.t_arrive_secs, setup.dt_secs);
        let leg = setup.legs.len();
        let added = setup.push_leg(spec, k);
        let params: Vec<LegParams> =
            (0..self.n).map(|j| LegParams { forcing: added.forcing[j], target: added.targets[j] }).collect();
        if !self.board.push_leg(k, &params) {
            return Err(RuntimeError::Replan { leg, step: k, reason: "the board's leg table refused the leg".into() });
        }
        // Pause once step k is complete: the plan starts from the chain's state there.
        while !self.paced_tick(pace, k + 1)? {
            std::thread::sleep(TICK);
        }
        let (pos, vel) = self.positions_velocities();
        let replay = handover_replay(setup, leg, &pos, &vel)?;
        self.write_replay_from(k + 1, &replay);
        tracing::info!(
            "served leg {leg}: re-planned from the chain's state at step {k}, arrival at step {arrive_step}"
        );
        Ok(ServeEvent::Accepted { leg, handover_step: k, arrive_step })
    }

    fn positions_velocities(&self) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        let states = self.states();
        (states.iter().map(|s| s.position).collect(), states.iter().map(|s| s.velocity).collect())
    }

    /// [`ServeEvent::Arrived`] for each leg from `*arrived` on whose arrival step the
    /// chain completed.
    fn report_arrivals(&self, setup: &Setup, arrived: &mut usize, events: &mut dyn FnMut(ServeEvent)) {
        let done = self.progress();
        while let Some(leg) = setup.legs.get(*arrived) {
            let step = first_step_at(leg.t_arrive_secs, setup.dt_secs);
            if step >= done {
                break;
            }
            events(ServeEvent::Arrived { leg: *arrived, step });
            *arrived += 1;
        }
    }
}

/// The step a drained run ends at: the end of the last leg's error window (its arrival
/// plus 2/c, as `sim::LegWindows` has it).
fn drain_end(setup: &Setup) -> u64 {
    let last = setup.legs.last().map_or(setup.scenario.t_arrive_secs, |l| l.t_arrive_secs);
    ((last + 2.0 / setup.scenario.wave_speed) / setup.dt_secs + 1e-9).floor() as u64
}
