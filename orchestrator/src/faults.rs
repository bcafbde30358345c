//! The orchestrator's side of fault injection: expanding `[[fault]]` tables into the
//! robots' step-exact records, the wall-clock chaos schedule (kill, freeze), and the
//! report (`faults.json`, blast radius).

use serde::{Deserialize, Serialize};
use wavechain_agent::fault::{corrupt, kind, split_seed, FaultRecord};
use wavechain_agent::metrics::AgentMetrics;
use wavechain_config::{CorruptValue, Fault, FaultKind, Noise, Scenario};

/// The board's record of a step-exact fault for robot `agent` (the encoding is the
/// board's, `wavechain_agent::fault`); `None` for the wall-clock kinds.
fn record(f: &Fault, index: usize, agent: usize, s: &Scenario) -> Option<FaultRecord> {
    let (dt, steps) = (s.dt_secs(), s.steps());
    let base = FaultRecord {
        kind: 0,
        agent: agent as u32,
        fault: index as u32,
        value: corrupt::NAN,
        start_step: f.start_step(dt),
        end_step: f.end_step(dt, steps),
        seed: split_seed(s.seed, agent as u64, index as u64),
        p: 0.0,
        delay_steps: 0,
        sigma: 0.0,
        bias: [0.0; 3],
    };
    let noisy = |k: u32, n: &Noise| FaultRecord { kind: k, sigma: n.sigma, bias: n.bias, ..base };
    Some(match &f.kind {
        FaultKind::Crash { .. } => FaultRecord { kind: kind::CRASH, ..base },
        FaultKind::Drop { p, .. } => FaultRecord { kind: kind::DROP, p: *p, ..base },
        FaultKind::Delay { steps, .. } => FaultRecord { kind: kind::DELAY, delay_steps: *steps, ..base },
        FaultKind::SensorNoise { noise, .. } => noisy(kind::SENSOR_NOISE, noise),
        FaultKind::ActuatorNoise { noise, .. } => noisy(kind::ACTUATOR_NOISE, noise),
        FaultKind::Corrupt { value, .. } => FaultRecord {
            kind: kind::CORRUPT,
            value: match value {
                CorruptValue::Nan => corrupt::NAN,
                CorruptValue::Inf => corrupt::INF,
                CorruptValue::Absurd => corrupt::ABSURD,
            },
            ..base
        },
        FaultKind::Kill { .. } | FaultKind::Freeze { .. } => return None,
    })
}

/// Step-exact fault records for the board, sorted by robot.
pub fn records(s: &Scenario) -> Vec<FaultRecord> {
    let mut out: Vec<FaultRecord> = s
        .fault
        .iter()
        .enumerate()
        .flat_map(|(i, f)| f.agent.indices(s.agents).into_iter().filter_map(move |j| record(f, i, j, s)))
        .collect();
    out.sort_by_key(|r| (r.agent, r.fault));
    out
}

/// One orchestrator action at a wall-clock time after release.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChaosEvent {
    pub at_secs: f64,
    pub agent: usize,
    pub signal: i32,
    pub fault: usize,
    pub fired_at_secs: Option<f64>,
    /// The robot's progress (steps completed) when the signal was sent; for SIGSTOP,
    /// once the robot was seen stopped (within 0.1 s of the signal).
    pub step_at_fire: Option<u64>,
}

/// The kill / freeze schedule, in time order (a freeze is SIGSTOP then SIGCONT).
pub fn chaos_schedule(s: &Scenario) -> Vec<ChaosEvent> {
    let mut out = Vec::new();
    for (i, f) in s.fault.iter().enumerate() {
        let agents = f.agent.indices(s.agents);
        let ev = |agent, at_secs, signal| ChaosEvent {
            at_secs,
            agent,
            signal,
            fault: i,
            fired_at_secs: None,
            step_at_fire: None,
        };
        match f.kind {
            FaultKind::Kill { at_secs } => out.extend(agents.iter().map(|&j| ev(j, at_secs, libc::SIGKILL))),
            FaultKind::Freeze { at_secs, duration_secs } => {
                out.extend(agents.iter().map(|&j| ev(j, at_secs, libc::SIGSTOP)));
                out.extend(agents.iter().map(|&j| ev(j, at_secs + duration_secs, libc::SIGCONT)));
            }
            _ => {}
        }
    }
    out.sort_by(|a, b| a.at_secs.total_cmp(&b.at_secs));
    out
}

/// The fields of `faults.json` that are wall-clock facts of real processes, as paths
/// (`list[].field`): a `run` and a `simulate` of the same step-exact faults write the
/// same file but for these (`simulate` has no processes and writes 0 in them). The
/// wall-clock faults' own fields (`signals`, their `takes_effect`) exist only in `run`,
/// which alone runs them.
pub const WALL_CLOCK_FIELDS: &[&str] =
    &["detections[].pid", "detections[].detected_at_secs", "detections[].latency_secs"];

/// A lost robot, as the supervisor saw it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Detection {
    pub agent: usize,
    pub pid: u32,
    /// "exited (killed by signal 9)" or "hung (no progress for 5.0 s)".
    pub how: String,
    /// Its last published step (None: it published none).
    pub last_published_step: Option<u64>,
    /// Wall-clock seconds after release when the supervisor detected it.
    pub detected_at_secs: f64,
    /// Seconds from the loss (death seen, or last progress) to the detection.
    pub latency_secs: f64,
}

/// A detection's `how` for a robot that crashed (a `crash` fault: it SIGKILLs itself
/// after publishing its crash step), as the supervisor words an exit (`exited (...)`),
/// and the bridge made around it. `simulate` reports its crashes with it.
pub fn crash_how(bridged: Option<[usize; 2]>) -> String {
    let mut how = format!("exited (killed by signal {})", libc::SIGKILL);
    if let Some([l, r]) = bridged {
        how.push_str(&format!("; bridged {l} <-> {r}"));
    }
    how
}

#[derive(Debug, Clone, Serialize)]
pub struct FaultEntry {
    pub index: usize,
    pub spec: Fault,
    pub agents: Vec<usize>,
    /// step-exact: the step it acts from; wall-clock: when it was sent.
    pub takes_effect: String,
    pub step_exact: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct Counters {
    /// Incoming messages lost to drop faults.
    pub dropped: u64,
    /// Messages refused at the receive boundary (wrong run/sender/step, non-finite, implausible, corrupt).
    pub rejected: u64,
    /// Steps at which a robot used the last valid content of a neighbour instead of a fresh one.
    pub stale: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct FaultReport {
    pub on_neighbor_loss: String,
    /// Whether the faults changed the recorded trajectory (false: every frame equals the
    /// fault-free run's bit for bit). Absent where the recording was not compared (a
    /// chain across hosts).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_changed: Option<bool>,
    pub faults: Vec<FaultEntry>,
    pub counters: Counters,
    pub detections: Vec<Detection>,
    /// Per robot: (dropped, rejected, stale) for robots with any.
    pub per_robot: Vec<RobotCounters>,
    /// The wall-clock faults' signals (kill; freeze: stop, then continue), as sent.
    pub signals: Vec<SignalSent>,
}

/// One signal of the chaos schedule, and whether and when it was sent.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SignalSent {
    pub fault: usize,
    pub agent: usize,
    /// `SIGKILL`, `SIGSTOP` or `SIGCONT`.
    pub signal: String,
    /// When it was due, seconds of wall clock after release.
    pub due_secs: f64,
    /// When it was sent (None: the run ended first).
    pub sent_at_secs: Option<f64>,
    /// The robot's progress (steps completed) when it was sent; for SIGSTOP, once the
    /// robot was seen stopped (it may finish a step or two between the signal and the
    /// stop), so a frozen robot's is the same at its SIGSTOP and its SIGCONT.
    pub robot_progress: Option<u64>,
}

/// The chaos schedule as `faults.json` reports it.
pub fn signals_sent(chaos: &[ChaosEvent]) -> Vec<SignalSent> {
    chaos
        .iter()
        .map(|e| SignalSent {
            fault: e.fault,
            agent: e.agent,
            signal: match e.signal {
                libc::SIGKILL => "SIGKILL".into(),
                libc::SIGSTOP => "SIGSTOP".into(),
                libc::SIGCONT => "SIGCONT".into(),
                s => format!("signal {s}"),
            },
            due_secs: e.at_secs,
            sent_at_secs: e.fired_at_secs,
            robot_progress: e.step_at_fire,
        })
        .collect()
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RobotCounters {
    pub agent: usize,
    pub dropped: u64,
    pub rejected: u64,
    pub stale: u64,
}

/// Faulty vs nominal, and who ended up off target.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FaultSummary {
    pub nominal_window_max: f64,
    pub faulty_window_max: f64,
    pub blast_radius: BlastRadius,
    pub lost: Vec<usize>,
    /// As `faults.json`'s: whether the faults changed the recorded trajectory.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_changed: Option<bool>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BlastRadius {
    /// Robots (not lost) whose window error exceeds the nominal one by more than `tolerance`.
    pub robots: usize,
    /// How far along the chain from the nearest faulted robot the farthest of them is.
    pub extent: usize,
    pub tolerance: f64,
    pub indices: Vec<usize>,
}

pub fn entries(s: &Scenario, chaos: &[ChaosEvent]) -> Vec<FaultEntry> {
    let dt = s.dt_secs();
    s.fault
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let wall = f.kind.is_wall_clock();
            let takes_effect = if wall {
                match chaos.iter().find(|e| e.fault == i && e.fired_at_secs.is_some()) {
                    Some(e) => format!(
                        "sent at {:.3} s wall clock (robot at step {}); not step-exact",
                        e.fired_at_secs.unwrap_or(0.0),
                        e.step_at_fire.unwrap_or(0)
                    ),
                    None => "not sent (the run ended first)".into(),
                }
            } else {
                format!("step {} (t = {} s)", f.start_step(dt), f.start_step(dt) as f64 * dt)
            };
            FaultEntry { index: i, spec: f.clone(), agents: f.agent.indices(s.agents), takes_effect, step_exact: !wall }
        })
        .collect()
}

pub fn blast(s: &Scenario, faulty: &[AgentMetrics], nominal: &[AgentMetrics], lost: &[usize]) -> FaultSummary {
    let faulted: Vec<usize> = s.fault.iter().flat_map(|f| f.agent.indices(s.agents)).collect();
    let tol = s.blast_tolerance;
    let mut indices = Vec::new();
    for (j, (f, n)) in faulty.iter().zip(nominal).enumerate() {
        if lost.contains(&j) {
            continue;
        }
        // NaN (a robot that diverged) counts as off target.
        let (e, nominal) = (f.windows[0].max(), n.windows[0].max());
        let off = e.is_nan() || e > nominal + tol;
        if off {
            indices.push(j);
        }
    }
    let extent = indices.iter().map(|&j| faulted.iter().map(|&f| j.abs_diff(f)).min().unwrap_or(0)).max().unwrap_or(0);
    let wmax = |m: &[AgentMetrics]| {
        m.iter().map(|a| a.windows[0].max()).fold(0.0f64, |a, b| if b.is_nan() { f64::NAN } else { a.max(b) })
    };
    FaultSummary {
        nominal_window_max: wmax(nominal),
        faulty_window_max: wmax(faulty),
        blast_radius: BlastRadius { robots: indices.len(), extent, tolerance: tol, indices },
        lost: lost.to_vec(),
        trajectory_changed: None,
    }
}

/// What a swarm knows about faults (its own robots': the whole chain on one host, a slice
/// on a host of a chain across hosts), taken before it shuts down.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultInfo {
    pub lost: Vec<usize>,
    pub chaos: Vec<ChaosEvent>,
    pub detections: Vec<Detection>,
    pub counters: Counters,
    pub per_robot: Vec<RobotCounters>,
}

impl FaultInfo {
    /// The slices' fault information as one chain's (slices in chain order).
    pub fn merge(parts: impl IntoIterator<Item = FaultInfo>) -> FaultInfo {
        let mut all = FaultInfo::default();
        for p in parts {
            all.lost.extend(p.lost);
            all.chaos.extend(p.chaos);
            all.detections.extend(p.detections);
            all.per_robot.extend(p.per_robot);
        }
        all.chaos.sort_by(|a, b| a.at_secs.total_cmp(&b.at_secs));
        all.totalled()
    }

    pub(crate) fn totalled(mut self) -> FaultInfo {
        self.counters = Counters {
            dropped: self.per_robot.iter().map(|c| c.dropped).sum(),
            rejected: self.per_robot.iter().map(|c| c.rejected).sum(),
            stale: self.per_robot.iter().map(|c| c.stale).sum(),
        };
        self
    }
}
