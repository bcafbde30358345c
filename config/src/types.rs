//! The scenario schema: types, defaults, serde mapping and resolved quantities.

use std::path::PathBuf;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};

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
    /// Used by `run` and `experiment`; the `--hosts`, `--slices`, `--slice-weights` and
    /// `--zenoh-config` flags override it.
    pub hosts: HostsSpec,
}

/// `[hosts]`: the hosts of a chain across hosts, in chain order (`docs/hosts.md`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HostsSpec {
    /// Each host daemon's endpoint (`tcp/ADDR:PORT`); empty: the chain runs on this host.
    pub endpoints: Vec<String>,
    /// Slice sizes, one per host, adding up to `agents` [default: equal slices].
    pub slices: Option<Vec<usize>>,
    /// Slice weights, one per host (sizes proportional to them); not with `slices`.
    pub slice_weights: Option<Vec<f64>>,
    /// A zenoh configuration file (JSON5) for the orchestrator's session, passed as is
    /// (relative to the working directory).
    pub zenoh_config: Option<PathBuf>,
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

    /// The semantic checks (origin `scenario`, no line information).
    pub fn validate(&self) -> Vec<crate::Problem> {
        crate::validate::validate(self)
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

/// Plane of a circle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Plane {
    /// The x-y plane.
    #[default]
    Xy,
    /// The x-z plane.
    Xz,
    /// The y-z plane.
    Yz,
}

/// A curve `p : [0,1] -> R^n`. In TOML, tagged by `kind` (default `circle`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum TargetSpec {
    /// Straight segment from `from` to `to`.
    Line {
        /// p(0).
        from: [f64; 3],
        /// p(1).
        to: [f64; 3],
    },
    /// Circle, p(s) = center + radius (cos(a + 2 pi s), sin(a + 2 pi s)) in `plane`.
    Circle {
        /// Centre.
        center: [f64; 3],
        /// Radius (> 0).
        radius: f64,
        /// Plane of the circle.
        plane: Plane,
        /// Angle a of p(0).
        start_angle_rad: f64,
    },
    /// Lissajous knot p_i(s) = center_i + amplitude_i cos(2 pi frequencies_i s + phases_i).
    Knot {
        /// Frequencies (integers make a closed curve).
        frequencies: [f64; 3],
        /// Phases in radians.
        phases: [f64; 3],
        /// Amplitudes.
        amplitude: [f64; 3],
        /// Centre.
        center: [f64; 3],
    },
    /// `p_i(x) = from_i + (to_i - from_i) x + sum_n coefficients[i][n-1] sin(n pi x)`.
    SineSeries {
        /// One row per dimension (1 to 3 rows, each at most 1000 terms).
        coefficients: Vec<Vec<f64>>,
        /// p(0).
        from: [f64; 3],
        /// p(1).
        to: [f64; 3],
    },
    /// Sampled curve from a CSV file of 1-3 numeric columns.
    Points {
        /// The CSV file (relative paths: against the scenario file's directory).
        file: PathBuf,
        /// Whether the first and last point are meant to coincide.
        closed: bool,
        /// The points, filled in by `load()` / `from_toml_str()` (missing columns = 0).
        #[serde(skip)]
        points: Vec<[f64; 3]>,
    },
}

/// Names of the target kinds, as written in TOML.
pub const TARGET_KINDS: &[&str] = &["line", "circle", "knot", "sine-series", "points"];

impl Default for TargetSpec {
    fn default() -> Self {
        TargetSpec::Circle { center: [0.0; 3], radius: 1.0, plane: Plane::Xy, start_angle_rad: 0.0 }
    }
}

impl TargetSpec {
    /// The TOML name of the kind, e.g. `sine-series`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            TargetSpec::Line { .. } => "line",
            TargetSpec::Circle { .. } => "circle",
            TargetSpec::Knot { .. } => "knot",
            TargetSpec::SineSeries { .. } => "sine-series",
            TargetSpec::Points { .. } => "points",
        }
    }

    /// The curve's natural number of dimensions (1..=3).
    ///
    /// For `points` this is the highest column holding a nonzero value (at least 1);
    /// before the file is loaded it is 1.
    pub fn natural_dims(&self) -> usize {
        match self {
            TargetSpec::Line { from, to } => {
                if from[2] != 0.0 || to[2] != 0.0 {
                    3
                } else {
                    2
                }
            }
            TargetSpec::Circle { center, plane, .. } => {
                if *plane != Plane::Xy || center[2] != 0.0 {
                    3
                } else {
                    2
                }
            }
            TargetSpec::Knot { .. } => 3,
            TargetSpec::SineSeries { coefficients, .. } => coefficients.len().clamp(1, 3),
            TargetSpec::Points { points, .. } => {
                let mut dims = 1;
                for p in points {
                    for (i, v) in p.iter().enumerate() {
                        if *v != 0.0 {
                            dims = dims.max(i + 1);
                        }
                    }
                }
                dims
            }
        }
    }

    /// Whether p(0) = p(1) by construction: circle, knot with integer frequencies,
    /// points with `closed = true`.
    pub fn is_closed(&self) -> bool {
        match self {
            TargetSpec::Circle { .. } => true,
            TargetSpec::Knot { frequencies, .. } => frequencies.iter().all(|f| f.is_finite() && f.fract() == 0.0),
            TargetSpec::Points { closed, .. } => *closed,
            TargetSpec::Line { .. } | TargetSpec::SineSeries { .. } => false,
        }
    }
}

/// Where the robots start; all at rest. In TOML, tagged by `kind` (default `origin`).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum InitialSpec {
    /// Everyone at the origin (the paper's start).
    #[default]
    Origin,
    /// Everyone at one point.
    Point {
        /// The point.
        at: [f64; 3],
    },
    /// Spread along a curve, agent j at curve(x_j).
    Curve {
        /// The curve.
        curve: TargetSpec,
    },
    /// Where a previous run ended: its `final_state.bin` (positions and velocities of
    /// every robot; the chain must have the same number of robots). Not at rest in
    /// general: the plan takes the velocities into account.
    State {
        file: std::path::PathBuf,
        /// Read from `file` when the scenario is loaded.
        #[serde(skip)]
        state: crate::ChainState,
    },
}

/// Names of the initial kinds, as written in TOML.
pub const INITIAL_KINDS: &[&str] = &["origin", "point", "curve", "state"];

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

// ---------------------------------------------------------------------------
// Deserialization of the tagged enums: `kind` may be omitted (it has a default),
// and vectors may be written with 1 to 3 components (missing ones are 0).

fn vec3<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    if v.is_empty() || v.len() > 3 {
        return Err(D::Error::custom(format!("expected an array of 1 to 3 numbers, got {} elements", v.len())));
    }
    let mut out = [0.0; 3];
    out[..v.len()].copy_from_slice(&v);
    Ok(out)
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct LineDe {
    #[serde(deserialize_with = "vec3")]
    from: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    to: [f64; 3],
}

impl Default for LineDe {
    fn default() -> Self {
        LineDe { from: [0.0, 0.0, 0.0], to: [1.0, 1.0, 0.0] }
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct CircleDe {
    #[serde(deserialize_with = "vec3")]
    center: [f64; 3],
    radius: f64,
    plane: Plane,
    start_angle_rad: f64,
}

impl Default for CircleDe {
    fn default() -> Self {
        CircleDe { center: [0.0; 3], radius: 1.0, plane: Plane::Xy, start_angle_rad: 0.0 }
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct KnotDe {
    #[serde(deserialize_with = "vec3")]
    frequencies: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    phases: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    amplitude: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    center: [f64; 3],
}

impl Default for KnotDe {
    fn default() -> Self {
        KnotDe {
            frequencies: [3.0, 2.0, 7.0],
            phases: [0.7, 0.2, 0.0],
            amplitude: [1.0, 1.0, 1.0],
            center: [0.0, 0.0, 0.0],
        }
    }
}

#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct SineSeriesDe {
    coefficients: Vec<Vec<f64>>,
    #[serde(deserialize_with = "vec3")]
    from: [f64; 3],
    #[serde(deserialize_with = "vec3")]
    to: [f64; 3],
}

impl Default for SineSeriesDe {
    fn default() -> Self {
        SineSeriesDe { coefficients: vec![vec![0.0, 1.0, 0.0, 0.0, 0.0, 1.0]], from: [0.0; 3], to: [0.0; 3] }
    }
}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct PointsDe {
    file: PathBuf,
    closed: bool,
}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct OriginDe {}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct PointDe {
    #[serde(deserialize_with = "vec3")]
    at: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StateDe {
    file: std::path::PathBuf,
}

#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct CurveDe {
    curve: TargetSpec,
}

/// Split a tagged table into its kind (or `default`) and the remaining fields.
fn split_kind<E: serde::de::Error>(
    mut table: toml::Table,
    default: &str,
    kinds: &[&str],
) -> Result<(String, toml::Value), E> {
    let kind = match table.remove("kind") {
        None => default.to_string(),
        Some(toml::Value::String(s)) => s,
        Some(other) => {
            return Err(E::custom(format!(
                "`kind` must be a string, one of {}; got a value of type {}",
                kinds.join(", "),
                other.type_str()
            )))
        }
    };
    Ok((kind, toml::Value::Table(table)))
}

fn sub<'a, T: Deserialize<'a>, E: serde::de::Error>(v: toml::Value) -> Result<T, E> {
    T::deserialize(v).map_err(|e| E::custom(e.message().trim()))
}

impl<'de> Deserialize<'de> for TargetSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let table = toml::Table::deserialize(d)?;
        let (kind, rest) = split_kind::<D::Error>(table, "circle", TARGET_KINDS)?;
        Ok(match kind.as_str() {
            "line" => {
                let l: LineDe = sub(rest)?;
                TargetSpec::Line { from: l.from, to: l.to }
            }
            "circle" => {
                let c: CircleDe = sub(rest)?;
                TargetSpec::Circle {
                    center: c.center,
                    radius: c.radius,
                    plane: c.plane,
                    start_angle_rad: c.start_angle_rad,
                }
            }
            "knot" => {
                let k: KnotDe = sub(rest)?;
                TargetSpec::Knot {
                    frequencies: k.frequencies,
                    phases: k.phases,
                    amplitude: k.amplitude,
                    center: k.center,
                }
            }
            "sine-series" => {
                let s: SineSeriesDe = sub(rest)?;
                TargetSpec::SineSeries { coefficients: s.coefficients, from: s.from, to: s.to }
            }
            "points" => {
                let p: PointsDe = sub(rest)?;
                TargetSpec::Points { file: p.file, closed: p.closed, points: Vec::new() }
            }
            other => {
                return Err(D::Error::custom(format!(
                    "unknown kind `{other}`, expected one of {}",
                    TARGET_KINDS.join(", ")
                )))
            }
        })
    }
}

impl<'de> Deserialize<'de> for InitialSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let table = toml::Table::deserialize(d)?;
        let (kind, rest) = split_kind::<D::Error>(table, "origin", INITIAL_KINDS)?;
        Ok(match kind.as_str() {
            "origin" => {
                let _: OriginDe = sub(rest)?;
                InitialSpec::Origin
            }
            "point" => {
                let p: PointDe = sub(rest)?;
                InitialSpec::Point { at: p.at }
            }
            "curve" => {
                let c: CurveDe = sub(rest)?;
                InitialSpec::Curve { curve: c.curve }
            }
            "state" => {
                let st: StateDe = sub(rest)?;
                InitialSpec::State { file: st.file, state: crate::ChainState::default() }
            }
            other => {
                return Err(D::Error::custom(format!(
                    "unknown kind `{other}`, expected one of {}",
                    INITIAL_KINDS.join(", ")
                )))
            }
        })
    }
}
