//! The scenario schema: types, defaults, serde mapping and resolved quantities. The
//! formations it names are in `formation`; its checks in `validate`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::formation::{InitialSpec, TargetSpec};

/// A complete scenario. Every field has a default, so an empty TOML file is valid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// N, the number of robots, counting both leaders. Valid 3..=100_000.
    pub agents: usize,
    /// Space dimensions 1..=3; `None` takes the target's natural dimensions.
    pub dims: Option<u8>,
    /// Wave speed c (> 0).
    pub wave_speed: f64,
    /// Arrival time T, must exceed [`Scenario::t_min_secs`].
    pub t_arrive_secs: f64,
    /// Which leaders steer.
    pub method: Method,
    /// The smooth step used to blend the plan to rest.
    pub smooth_step: SmoothStep,
    /// Gevrey order sigma > 1 (only used with `smooth_step = "gevrey"`).
    pub gevrey_sigma: f64,
    /// Courant number nu = dt*c/h in (0, 1]; `None` -> 0.5 unless `dt_secs` is given.
    pub courant: Option<f64>,
    /// Time step; give this or `courant`, not both.
    pub dt_secs: Option<f64>,
    /// Simulated time; `None` -> T + 2/c.
    pub duration_secs: Option<f64>,
    /// Time integrator of the chain.
    pub integrator: Integrator,
    /// Record every k-th step; `None` -> about 400 frames.
    pub record_stride: Option<u64>,
    /// Seed for anything random.
    pub seed: u64,
    /// How a closed target curve is sampled.
    pub closed_curve: ClosedCurve,
    /// Whether the leaders' plans are corrected for the discrete chain (see [`Refine`]);
    /// `None` -> `discrete` with the Verlet integrator, `none` with RK4 (see
    /// [`Scenario::refine`]). The paper's presets set `none`.
    pub refine: Option<Refine>,
    /// The formation to reach.
    pub target: TargetSpec,
    /// Where the robots start (at rest).
    pub initial: InitialSpec,
    /// Knobs of the multi-process runtime.
    pub runtime: RuntimeSpec,
    /// What a robot does when it loses a neighbour (see [`crate::NeighborLoss`]).
    pub on_neighbor_loss: crate::NeighborLoss,
    /// Injected faults (`[[fault]]` tables or `--fault` flags), see [`crate::Fault`].
    pub fault: Vec<crate::Fault>,
    /// A robot is in a fault's blast radius when its window error exceeds the
    /// fault-free run's by more than this (length units).
    pub blast_tolerance: f64,
    /// Feedback after the last arrival (`[post_arrival]`), see [`crate::PostArrivalSpec`].
    pub post_arrival: crate::PostArrivalSpec,
    /// Further manoeuvres after the first target (`[[legs]]`), see [`crate::LegSpec`].
    pub legs: Vec<crate::LegSpec>,
    /// The followers' law (`[law]`: `kind` and its parameters), see [`crate::LawTable`].
    pub law: crate::LawTable,
    /// A chain across hosts (`[hosts]`): which `wavechain host` daemons run its slices.
    /// Used by `run` and `experiment`; the `--hosts`, `--slices`, `--slice-weights`,
    /// `--zenoh-config` and `--keys` flags override it.
    pub hosts: HostsSpec,
    /// The chain as a ROS 2 node (`[ros2]`, `--ros2`): `run`, `simulate` and `replay`
    /// publish it; every other command refuses `ros2.enabled = true` (`docs/ros2.md`).
    pub ros2: Ros2Spec,
}

/// `[ros2]`: the orchestrator as the ROS 2 node `wavechain` (`docs/ros2.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2Spec {
    /// Publish the chain on ROS 2 (`--ros2` sets it).
    pub enabled: bool,
    /// The namespace of the topics: `<namespace>/chain`, `/markers`, `/error`, `/target`.
    pub namespace: String,
    /// Reliability of the published topics.
    pub qos: Ros2Qos,
    /// At most this many frames a second of wall clock (> 0, at most [`MAX_ROS2_RATE_HZ`]).
    pub rate_hz: f64,
}

/// The default of `ros2.rate_hz`: the Foxglove live view's frame rate.
pub const DEFAULT_ROS2_RATE_HZ: f64 = 30.0;
/// The largest `ros2.rate_hz`.
pub const MAX_ROS2_RATE_HZ: f64 = 1000.0;

impl Default for Ros2Spec {
    fn default() -> Self {
        Ros2Spec {
            enabled: false,
            namespace: "/wavechain".into(),
            qos: Ros2Qos::Reliable,
            rate_hz: DEFAULT_ROS2_RATE_HZ,
        }
    }
}

/// `ros2.qos`: the reliability of the published topics (history: keep the last frames).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ros2Qos {
    /// Every frame is resent until each reliable subscriber has it (RViz's default).
    #[default]
    Reliable,
    /// Frames are sent once (`ros2 topic echo --qos-reliability best_effort` matches it).
    BestEffort,
}

/// `[hosts]`: the hosts of a chain across hosts, in chain order (`docs/hosts.md`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HostsSpec {
    /// Each host daemon's endpoint (`tls/ADDR:PORT`, or `tcp/` on loopback); empty: the
    /// chain runs on this host.
    pub endpoints: Vec<String>,
    /// Slice sizes, one per host, adding up to `agents` [default: equal slices].
    pub slices: Option<Vec<usize>>,
    /// Slice weights, one per host (sizes proportional to them); not with `slices`.
    pub slice_weights: Option<Vec<f64>>,
    /// A zenoh configuration file (JSON5) for the orchestrator's session, passed as is
    /// (relative to the working directory).
    pub zenoh_config: Option<PathBuf>,
    /// The orchestrator's key bundle (`DIR/orchestrator` made by `wavechain keys init`):
    /// mutual TLS to `tls/` endpoints (relative to the working directory).
    pub keys: Option<PathBuf>,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            agents: 100,
            dims: None,
            wave_speed: 2.0,
            t_arrive_secs: 2.0,
            method: Method::OneSided,
            smooth_step: SmoothStep::Poly7,
            gevrey_sigma: 1.1,
            courant: None,
            dt_secs: None,
            duration_secs: None,
            integrator: Integrator::Verlet,
            record_stride: None,
            seed: 0,
            closed_curve: ClosedCurve::Coincide,
            refine: None,
            target: TargetSpec::default(),
            initial: InitialSpec::Origin,
            runtime: RuntimeSpec::default(),
            on_neighbor_loss: crate::NeighborLoss::Abort,
            fault: Vec::new(),
            blast_tolerance: 0.01,
            post_arrival: crate::PostArrivalSpec::default(),
            legs: Vec::new(),
            law: crate::LawTable::default(),
            hosts: HostsSpec::default(),
            ros2: Ros2Spec::default(),
        }
    }
}

/// Default Courant number when neither `courant` nor `dt_secs` is given.
pub const DEFAULT_COURANT: f64 = 0.5;

impl Scenario {
    /// Resolved space dimensions: `dims`, else the larger of the target's and the
    /// initial curve's natural dimensions.
    pub fn dims(&self) -> usize {
        match self.dims {
            Some(d) => usize::from(d),
            None => {
                let initial = match &self.initial {
                    InitialSpec::Curve { curve } => curve.natural_dims(),
                    InitialSpec::State { state, .. } => (0..3)
                        .rev()
                        .find(|&d| state.positions.iter().chain(&state.velocities).any(|p| p[d] != 0.0))
                        .map_or(1, |d| d + 1),
                    _ => 1,
                };
                let legs = self.legs.iter().map(|l| l.target.natural_dims()).max().unwrap_or(1);
                self.target.natural_dims().max(initial).max(legs)
            }
        }
    }

    /// Resolved refinement: `refine`, else `discrete` for the Verlet chain (the plans
    /// then arrive on the discrete chain, `docs/refine.md`) and `none` for RK4.
    pub fn refine(&self) -> Refine {
        self.refine.unwrap_or(match self.integrator {
            Integrator::Verlet => Refine::Discrete,
            Integrator::Rk4 => Refine::None,
        })
    }

    /// Grid spacing h = 1/(N-1).
    pub fn h(&self) -> f64 {
        1.0 / (self.agents as f64 - 1.0)
    }

    /// Minimum arrival time: 2/c one-sided, 1/c two-sided.
    pub fn t_min_secs(&self) -> f64 {
        match self.method {
            Method::OneSided => 2.0 / self.wave_speed,
            Method::TwoSided => 1.0 / self.wave_speed,
        }
    }

    /// Resolved Courant number nu = dt*c/h.
    pub fn courant(&self) -> f64 {
        match (self.courant, self.dt_secs) {
            (Some(nu), _) => nu,
            (None, Some(dt)) => dt * self.wave_speed / self.h(),
            (None, None) => DEFAULT_COURANT,
        }
    }

    /// Resolved time step: `dt_secs`, else courant*h/c.
    pub fn dt_secs(&self) -> f64 {
        match self.dt_secs {
            Some(dt) => dt,
            None => self.courant() * self.h() / self.wave_speed,
        }
    }

    /// Resolved duration: `duration_secs`, else T + 2/c (T the last arrival time).
    pub fn duration_secs(&self) -> f64 {
        self.duration_secs.unwrap_or(self.t_final_secs() + 2.0 / self.wave_speed)
    }

    /// The last arrival time: the last leg's, else `t_arrive_secs`.
    pub fn t_final_secs(&self) -> f64 {
        self.legs.last().map_or(self.t_arrive_secs, |l| l.t_arrive_secs)
    }

    /// Number of steps: ceil(duration/dt - 1e-9), at least 1 (saturating).
    pub fn steps(&self) -> u64 {
        let n = (self.duration_secs() / self.dt_secs() - 1e-9).ceil();
        // `as` saturates (NaN -> 0), so this never panics.
        (n as u64).max(1)
    }

    /// Resolved record stride: `record_stride`, else max(1, steps/400).
    pub fn record_stride(&self) -> u64 {
        self.record_stride.unwrap_or_else(|| (self.steps() / 400).max(1))
    }
}

/// Which leaders steer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Left leader follows its natural motion to rest, right leader steers (T > 2/c).
    #[default]
    OneSided,
    /// Both leaders steer (T > 1/c).
    TwoSided,
}

impl Method {
    /// The TOML name, e.g. `one-sided`.
    pub fn name(self) -> &'static str {
        match self {
            Method::OneSided => "one-sided",
            Method::TwoSided => "two-sided",
        }
    }
}

/// The smooth step phi used in the plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SmoothStep {
    /// phi(s) = s^4 (35 - 84 s + 70 s^2 - 20 s^3), C^3.
    #[default]
    Poly7,
    /// Gevrey-class step of order `gevrey_sigma`, C^infinity.
    Gevrey,
}

/// Time integrator for the chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Velocity Verlet (kick-drift-kick).
    #[default]
    Verlet,
    /// Classical Runge-Kutta 4.
    Rk4,
}

/// How a closed target curve is sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClosedCurve {
    /// Both leaders on p(0) = p(1), as the paper does.
    #[default]
    Coincide,
    /// Sample on x_j*(N-1)/N so the leaders end one spacing apart.
    Spaced,
}

/// Which chain the leaders' plans are made for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Refine {
    /// The paper's plan on the wave-equation limit (an O(h^2) residual at arrival).
    None,
    /// The continuum plan plus a smooth correction of each steering leader's path that
    /// zeroes the discrete chain's state at arrival under the Verlet steps (`leader::refine`).
    #[default]
    Discrete,
}

impl Refine {
    /// The TOML name, e.g. `discrete`.
    pub fn name(self) -> &'static str {
        match self {
            Refine::None => "none",
            Refine::Discrete => "discrete",
        }
    }
}

/// Knobs of the multi-process runtime.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RuntimeSpec {
    /// A robot that makes no progress for this long is declared hung (> 0).
    pub step_deadline_secs: f64,
    /// Time allowed for all processes to start (> 0).
    pub startup_deadline_secs: f64,
    /// 0 = as fast as possible (lockstep); > 0 = paced against the wall clock.
    pub real_time_factor: f64,
    /// Time between TERM and KILL at shutdown (>= 0).
    pub shutdown_grace_secs: f64,
    /// Pin the robots to the CPUs in contiguous slices of the chain (neighbours share a
    /// core, only the cuts cross cores). On 2 cores it uses less CPU per step, and its
    /// throughput is at or above the unpinned chain's in most invocations of `wavechain
    /// bench` (`docs/performance.md`): the default is on.
    pub pin: bool,
    /// Fork the robots from one template process (a robot binary started once per
    /// launch) instead of starting each with its own `exec`: the same robots, started in
    /// markedly less time (`docs/performance.md`, "Start-up"). Robots
    /// of another build (`wavechain conform`'s mixed chains) are always started with exec.
    pub template: bool,
}

impl Default for RuntimeSpec {
    fn default() -> Self {
        RuntimeSpec {
            step_deadline_secs: 5.0,
            startup_deadline_secs: 60.0,
            real_time_factor: 0.0,
            shutdown_grace_secs: 2.0,
            pin: true,
            template: true,
        }
    }
}
