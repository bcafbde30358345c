//! Fault injection declared in a scenario: `[[fault]]` tables (or `--fault` flags), and
//! what a robot does when it loses a neighbour (`on_neighbor_loss`).
//!
//! ```toml
//! on_neighbor_loss = "hold"      # abort (default) | hold | bridge
//! [[fault]]
//! kind = "crash"                 # the robot SIGKILLs itself right after publishing this step
//! agent = 37
//! at_secs = 1.0                  # or at_step = 400
//! [[fault]]
//! kind = "drop"                  # each message on the robot's links lost with probability p
//! agent = [10, 20]               # an inclusive range; or "leaders", "left-leader", "right-leader"
//! p = 0.1
//! ```
//!
//! A table is parsed into a [`Fault`]: the robots it hits ([`AgentSel`]) and a
//! [`FaultKind`] variant holding exactly that kind's keys, already checked on their own
//! (a probability in [0, 1], a finite time >= 0, `at_step` or `at_secs` but not both, ...).
//! What needs the rest of the scenario (a robot index within N, a step within the run) is
//! checked by [`validate`]. Parsing reports every problem of a table, each at its own key.
//!
//! Step-exact kinds (`crash`, `drop`, `delay`, `sensor-noise`, `actuator-noise`,
//! `corrupt`) act inside the robot at a step, with randomness from the scenario seed split
//! per robot and per fault, so the same scenario and seed give the same trajectory bit for
//! bit. Wall-clock kinds (`kill`, `freeze`) are sent by the orchestrator at a time after
//! step 0 is released: chaos mode, not step-exact.

mod flag;
mod parse;

use serde::{Deserialize, Serialize};

use crate::Problem;
pub use flag::fault_flag_to_toml;
pub(crate) use parse::parse_all;

/// What a robot does when a neighbour is lost (crashed, killed, or frozen past the deadline).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NeighborLoss {
    /// End the run with a report naming the robot, its pid and step.
    #[default]
    Abort,
    /// The lost robot becomes a fixed point at its last valid position.
    Hold,
    /// The two robots around the gap link to each other (spacing and gain adjusted).
    Bridge,
}

impl NeighborLoss {
    /// The TOML name, e.g. `hold`.
    pub fn name(self) -> &'static str {
        match self {
            NeighborLoss::Abort => "abort",
            NeighborLoss::Hold => "hold",
            NeighborLoss::Bridge => "bridge",
        }
    }
}

/// Names of the fault kinds, as written in TOML.
pub const FAULT_KINDS: &[&str] =
    &["crash", "kill", "freeze", "drop", "delay", "sensor-noise", "actuator-noise", "corrupt"];

/// Longest `delay` accepted, in steps.
pub const MAX_DELAY_STEPS: u64 = 10_000;
/// Most faults one scenario may declare.
pub const MAX_FAULTS: usize = 10_000;

/// One `[[fault]]` table: which robots, and what happens to them.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// The robots it hits.
    pub agent: AgentSel,
    /// What happens, with exactly the keys of that kind.
    pub kind: FaultKind,
}

/// A moment of a run: a step, or a time (seconds of simulated time for step-exact kinds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum At {
    /// `at_step` / `until_step`.
    Step(u64),
    /// `at_secs` / `until_secs` (finite, >= 0).
    Secs(f64),
}

impl At {
    /// The first step at or after this moment (`ceil(t/dt - 1e-9)`).
    pub fn first_step(self, dt_secs: f64) -> u64 {
        match self {
            At::Step(k) => k,
            At::Secs(t) => (t / dt_secs - 1e-9).ceil().max(0.0) as u64,
        }
    }
    /// The last step at or before this moment (`floor(t/dt + 1e-9)`).
    pub fn last_step(self, dt_secs: f64) -> u64 {
        match self {
            At::Step(k) => k,
            At::Secs(t) => (t / dt_secs + 1e-9).floor().max(0.0) as u64,
        }
    }
}

/// When a lasting fault acts: from `at_step` / `at_secs` (default step 0) to
/// `until_step` / `until_secs` (inclusive; default the end of the run).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Window {
    pub from: Option<At>,
    pub until: Option<At>,
}

/// Gaussian noise and a constant bias (at least one of them given).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Standard deviation (finite, >= 0; 0 if not given).
    pub sigma: f64,
    /// Added to each component (finite; 0 if not given).
    pub bias: [f64; 3],
}

/// What a fault does; one variant per kind, holding exactly its keys.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// The robot SIGKILLs itself right after publishing step `at`.
    Crash { at: At },
    /// The orchestrator SIGKILLs the robot `at_secs` of wall clock after release.
    Kill { at_secs: f64 },
    /// SIGSTOP at `at_secs` of wall clock after release, SIGCONT `duration_secs` later.
    Freeze { at_secs: f64, duration_secs: f64 },
    /// Each message to and from the robot is lost with probability `p` (in [0, 1]).
    Drop { p: f64, window: Window },
    /// Neighbours see the robot's state `steps` (1..=[`MAX_DELAY_STEPS`]) late.
    Delay { steps: u64, window: Window },
    /// Noise on the robot's relative measurements.
    SensorNoise { noise: Noise, window: Window },
    /// Noise on its applied acceleration.
    ActuatorNoise { noise: Noise, window: Window },
    /// It publishes `value` once, at step `at`.
    Corrupt { at: At, value: CorruptValue },
}

impl FaultKind {
    /// The TOML name, e.g. `sensor-noise`.
    pub fn name(&self) -> &'static str {
        match self {
            FaultKind::Crash { .. } => "crash",
            FaultKind::Kill { .. } => "kill",
            FaultKind::Freeze { .. } => "freeze",
            FaultKind::Drop { .. } => "drop",
            FaultKind::Delay { .. } => "delay",
            FaultKind::SensorNoise { .. } => "sensor-noise",
            FaultKind::ActuatorNoise { .. } => "actuator-noise",
            FaultKind::Corrupt { .. } => "corrupt",
        }
    }
    /// Sent by the orchestrator at a wall-clock time (not step-exact).
    pub fn is_wall_clock(&self) -> bool {
        matches!(self, FaultKind::Kill { .. } | FaultKind::Freeze { .. })
    }
    /// The window of a lasting kind (drop, delay, noise).
    pub fn window(&self) -> Option<&Window> {
        match self {
            FaultKind::Drop { window, .. }
            | FaultKind::Delay { window, .. }
            | FaultKind::SensorNoise { window, .. }
            | FaultKind::ActuatorNoise { window, .. } => Some(window),
            _ => None,
        }
    }
    /// When a step-exact fault starts: its instant, or its window's start.
    fn start(&self) -> Option<At> {
        match self {
            FaultKind::Crash { at } | FaultKind::Corrupt { at, .. } => Some(*at),
            other => other.window().and_then(|w| w.from),
        }
    }
}

impl Fault {
    /// First step a step-exact fault acts on (0 for wall-clock kinds).
    pub fn start_step(&self, dt_secs: f64) -> u64 {
        self.kind.start().map_or(0, |a| a.first_step(dt_secs))
    }
    /// Last step (inclusive) a step-exact fault acts on: its window's end, else `steps`.
    pub fn end_step(&self, dt_secs: f64, steps: u64) -> u64 {
        match self.kind.window().and_then(|w| w.until) {
            Some(a) => a.last_step(dt_secs).min(steps),
            None => steps,
        }
    }
}

/// Which robots a fault hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentSel {
    /// One robot, by index.
    One(usize),
    /// An inclusive range `[first, last]`, `first <= last`.
    Range { first: usize, last: usize },
    /// `leaders`: both ends.
    Leaders,
    /// `left-leader`: robot 0.
    LeftLeader,
    /// `right-leader`: robot N-1.
    RightLeader,
}

impl AgentSel {
    /// Whether every robot it names exists in a chain of `n`; else why not.
    pub fn check(&self, n: usize) -> Result<(), String> {
        let last = match self {
            AgentSel::One(j) => *j,
            AgentSel::Range { last, .. } => *last,
            AgentSel::Leaders | AgentSel::LeftLeader | AgentSel::RightLeader => return Ok(()),
        };
        if last < n {
            Ok(())
        } else {
            Err(format!("robot {last} is out of range: the chain has robots 0..={}", n.saturating_sub(1)))
        }
    }

    /// The robot indices in a chain of `n` (of a validated scenario: all exist).
    pub fn indices(&self, n: usize) -> Vec<usize> {
        let right = n.saturating_sub(1);
        match *self {
            AgentSel::One(j) => vec![j],
            AgentSel::Range { first, last } => (first..=last).collect(),
            AgentSel::Leaders => vec![0, right],
            AgentSel::LeftLeader => vec![0],
            AgentSel::RightLeader => vec![right],
        }
    }
}

/// What a corrupt robot publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CorruptValue {
    #[default]
    Nan,
    Inf,
    /// Finite but absurd (1e300): the receive boundary's plausibility bound rejects it.
    Absurd,
}

impl CorruptValue {
    fn name(self) -> &'static str {
        match self {
            CorruptValue::Nan => "nan",
            CorruptValue::Inf => "inf",
            CorruptValue::Absurd => "absurd",
        }
    }
}

/// What the fault checks may rely on: the chain length and the run's timing, when those
/// are sound themselves (else the checks that need them are skipped, not guessed).
pub(crate) struct Context {
    pub agents: Option<usize>,
    /// `(dt_secs, steps, duration_secs)`.
    pub timing: Option<(f64, u64, f64)>,
}

/// Problems of parsed faults against the rest of the scenario; keys `fault[i].field`,
/// `i` the fault's index as written.
pub(crate) fn validate(faults: &[(usize, &Fault)], cx: &Context, out: &mut Vec<Problem>) {
    for (i, f) in faults {
        let key = |field: &str| format!("fault[{i}].{field}");
        if let Some(n) = cx.agents {
            if let Err(m) = f.agent.check(n) {
                out.push(Problem::new(key("agent"), m));
            }
        }
        let Some((dt, steps, duration)) = cx.timing else { continue };
        if f.kind.is_wall_clock() {
            continue;
        }
        if let Some(Window { from, until: Some(until) }) = f.kind.window() {
            let (first, last) = (from.map_or(0, |a| a.first_step(dt)), until.last_step(dt));
            if last < first {
                let field = if matches!(until, At::Step(_)) { "until_step" } else { "until_secs" };
                out.push(Problem::new(key(field), format!("ends at step {last}, before it starts at step {first}")));
            }
        }
        if let Some(at) = f.kind.start() {
            match at {
                At::Step(k) if k > steps => {
                    out.push(Problem::new(key("at_step"), format!("step {k} is past the run's last step {steps}")))
                }
                At::Secs(t) if t > duration => {
                    out.push(Problem::new(key("at_secs"), format!("{t} s is past the run's duration of {duration} s")))
                }
                _ => {}
            }
        }
    }
}
