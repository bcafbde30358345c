//! `summary.json`: the figures of one run, the same file for `simulate` and `run`.

use serde::{Deserialize, Serialize};
use wavechain_agent::metrics::{AgentMetrics, ChainMetrics, WINDOW_NAMES};

use crate::setup::Setup;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// "simulate" (in-process) or "run" (one process per robot).
    pub mode: String,
    pub agents: usize,
    pub dims: usize,
    pub c: f64,
    pub t_arrive_secs: f64,
    pub t_min_secs: f64,
    pub dt_secs: f64,
    pub courant: f64,
    pub steps: u64,
    pub steps_done: u64,
    pub duration_secs: f64,
    pub method: String,
    pub target: String,
    pub seed: u64,
    pub record_stride: u64,
    /// How the leaders' plan was made (`refine`) and, if refined, what that did.
    pub plan: PlanSummary,
    pub error: ErrorSummary,
    pub effort: EffortSummary,
    pub perf: PerfSummary,
    /// How the run ended and what of it was recorded (`simulate` and `run` on one host).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordSummary>,
    /// With faults: faulty vs nominal window error, blast radius, lost robots.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<crate::faults::FaultSummary>,
    /// With `[[legs]]` (simulator): each leg's error against its own target.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub legs: Vec<crate::sim::LegError>,
    /// A chain across hosts (`run --hosts`): each host's slice and figures.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hosts: Vec<HostSummary>,
}

/// How a run ended and what its recording (`trajectory.{csv,npy}`) keeps.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RecordSummary {
    /// `completed`, `aborted` (a robot died or hung under `abort`: exit 3),
    /// `interrupted` (exit 130) or `failed` (exit 1).
    pub ended: String,
    /// Frames kept: every recorded step that every robot completed. An aborted run keeps
    /// the same frames for the same fault whatever the timing (a crash at step k: the
    /// recorded steps before k), in `run` and `simulate` alike.
    pub frames: usize,
    /// The last step whose frame is kept (absent: none is).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recorded_through_step: Option<u64>,
}

impl RecordSummary {
    pub fn of(rec: &crate::record::Recording, ended: &str) -> RecordSummary {
        RecordSummary { ended: ended.into(), frames: rec.frames(), recorded_through_step: rec.steps.last().copied() }
    }
}

/// One host of a chain across hosts, in `summary.json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HostSummary {
    pub host: String,
    pub endpoint: String,
    /// Its slice of the chain, robots `first..=last`.
    pub first: usize,
    pub last: usize,
    pub robots: usize,
    /// Steps per second of the slice, from the host's release of step 0 to its last step.
    pub steps_per_sec: f64,
    pub wall_secs: f64,
    /// From the assignment to every robot and relay of the slice connected.
    pub startup_secs: f64,
    /// Per cut of the slice, how long the host's cut robot waited per step for its
    /// remote neighbour's state (median, p99, max in us; see `LinkLatency`). Empty for a
    /// host without a cut (a chain on one host).
    pub links: Vec<LinkLatency>,
    /// Set when the host was lost mid-run (its slice then held as a block under `hold`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lost: Option<String>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ErrorSummary {
    /// max / RMS over agents of `|z_j - p_j|` at the step nearest T.
    pub at_arrival_max: f64,
    pub at_arrival_rms: f64,
    /// Over `[T, T + 2/c]` (T the last arrival time): max over agents and steps, and RMS.
    pub window_max: f64,
    pub window_rms: f64,
    pub window_start_secs: f64,
    pub window_end_secs: f64,
    /// Over `[T + 2/c, T + 4/c]` and `[T + 4/c, T + 6/c]`, when the run lasts that long.
    pub late_window_max: Option<f64>,
    pub later_window_max: Option<f64>,
}

/// The plan of leg 0 (legs refine theirs at their hand-over, the same way).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlanSummary {
    /// "none" (the continuum plan) or "discrete" (refined for the discrete chain).
    pub refine: String,
    /// On the planner's chain model: a bound on any robot's distance from its target
    /// after arrival, of the continuum plan and of the plan used (`predicted_residual`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub continuum_residual: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicted_residual: Option<f64>,
    /// The correction's size: largest leader displacement and acceleration it adds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub correction_max: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub correction_accel_max: Option<f64>,
    /// Basis functions of the left and right leader's correction (0: not corrected).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub basis: Option<[usize; 2]>,
    /// The ridge weight chosen (relative to the normal matrix's largest eigenvalue).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ridge: Option<f64>,
}

impl PlanSummary {
    pub fn of(setup: &Setup) -> PlanSummary {
        let r = setup.plan.refinement();
        PlanSummary {
            refine: setup.scenario.refine().name().to_string(),
            continuum_residual: r.map(|r| r.residual_before),
            predicted_residual: r.map(|r| r.residual_after),
            correction_max: r.map(|r| r.correction_max),
            correction_accel_max: r.map(|r| r.correction_accel_max),
            basis: r.map(|r| r.basis),
            ridge: r.map(|r| r.ridge).filter(|v| v.is_finite()),
        }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EffortSummary {
    /// Peak `|a_j|` over the followers and the run.
    pub follower_accel_max: f64,
    /// Peak `|u''|` over both leaders and the run.
    pub leader_accel_max: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct PerfSummary {
    pub wall_secs: f64,
    pub steps_per_sec: f64,
    pub agent_steps_per_sec: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub startup_secs: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_bytes_per_agent: Option<u64>,
    /// Runtime: neighbour samples used although not of the wanted step (paced mode, lost
    /// content), and samples refused at the receive boundary.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stale_samples: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rejected_samples: Option<u64>,
}

impl Summary {
    pub fn new(mode: &str, setup: &Setup, metrics: &[AgentMetrics], steps_done: u64, perf: PerfSummary) -> Summary {
        let s = &setup.scenario;
        let m = ChainMetrics::combine(metrics);
        let covered = |i: usize| {
            let b = setup.windows.bounds[i];
            (steps_done >= b[1] && m.windows[i].count > 0).then_some(m.windows[i].max())
        };
        debug_assert_eq!(WINDOW_NAMES[0], "window");
        Summary {
            mode: mode.to_string(),
            agents: setup.n_agents,
            dims: setup.dims,
            c: s.wave_speed,
            t_arrive_secs: s.t_arrive_secs,
            t_min_secs: s.t_min_secs(),
            dt_secs: setup.dt_secs,
            courant: s.courant(),
            steps: setup.steps,
            steps_done,
            duration_secs: s.duration_secs(),
            method: setup.plan.spec().method.name().to_string(),
            target: s.target.kind_name().to_string(),
            seed: s.seed,
            record_stride: setup.record_stride,
            plan: PlanSummary::of(setup),
            error: ErrorSummary {
                at_arrival_max: m.at_arrival_max,
                at_arrival_rms: m.at_arrival_rms,
                window_max: m.windows[0].max(),
                window_rms: m.windows[0].rms(),
                window_start_secs: s.t_final_secs(),
                window_end_secs: s.t_final_secs() + 2.0 / s.wave_speed,
                late_window_max: covered(1),
                later_window_max: covered(2),
            },
            effort: EffortSummary { follower_accel_max: m.follower_accel_max, leader_accel_max: m.leader_accel_max },
            perf,
            recording: None,
            faults: None,
            legs: Vec::new(),
            hosts: Vec::new(),
        }
    }
}

/// Per-step wait of one cut as the host of robot `to` measured it (microseconds): for
/// each step k, from the moment its relay forwarded `to`'s step-k state over the link to
/// the moment it republished `from`'s step-k state to `to` (0 when `from`'s state was
/// there first). Both instants are read from the one host's monotonic clock, so no clock
/// is shared between hosts; it is the link's round trip plus whatever the other side
/// took, i.e. what lockstep across the cut costs `to` per step. See `hosts::relay`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct LinkLatency {
    /// The remote robot (on the other host).
    pub from: usize,
    /// The local cut robot (on the measuring host).
    pub to: usize,
    /// Steps measured (every step of the run; the quantiles come from a bounded
    /// reservoir of them, `hosts::latency`).
    pub samples: u64,
    pub median_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}
