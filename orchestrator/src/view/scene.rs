//! One frame of the chain as Foxglove messages, shared by the MCAP file and the live view.

use std::sync::Arc;

use foxglove::messages::{
    line_primitive, Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive,
    Timestamp, Vector3,
};
use foxglove::{Channel, Context, RawChannel, Schema};
use serde_json::json;
use wavechain_agent::integrate::Kinematics;

use crate::report::data::sample_indices;
use crate::setup::Setup;

/// At most this many robots are drawn per frame (both leaders always among them).
pub const MAX_SHOWN: usize = 400;
/// Points of the drawn target curve.
const CURVE_POINTS: usize = 300;
/// Topic names.
pub const CHAIN_TOPIC: &str = "/chain";
pub const PLAN_TOPIC: &str = "/plan";
pub const ERROR_TOPIC: &str = "/error";
pub const FAULTS_TOPIC: &str = "/faults";

/// The colours (RGBA in [0, 1]) of both views: leaders, followers, the chain's line, the
/// target curve.
pub const LEADER_RGBA: [f64; 4] = [1.0, 0.5, 0.0, 1.0];
pub const FOLLOWER_RGBA: [f64; 4] = [0.12, 0.47, 0.71, 1.0];
pub const CHAIN_RGBA: [f64; 4] = [0.12, 0.47, 0.71, 0.6];
pub const TARGET_RGBA: [f64; 4] = [0.0, 0.0, 0.0, 1.0];
/// A leader's sphere is this many times a follower's.
pub const LEADER_SCALE: f64 = 2.0;

/// One frame's tracking error: `|z_j - p_j|` of each measured robot (against the target
/// of the leg in charge), their max and RMS.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameError {
    pub per_robot: Vec<f64>,
    pub max: f64,
    pub rms: f64,
}

/// What every frame shares: which robots are drawn, how big, each leg's target curve.
#[derive(Debug, Clone)]
pub struct SceneSpec {
    pub n: usize,
    /// The robots drawn (all of them up to [`MAX_SHOWN`]).
    pub shown: Vec<usize>,
    pub sphere_m: f64,
    /// The target curve of each leg (leg 0 first).
    pub curves: Vec<Vec<[f64; 3]>>,
    /// The robots whose error `/error` carries (all of them, or the drawn ones live).
    pub measured: Vec<usize>,
}

impl SceneSpec {
    pub fn new(setup: &Setup) -> SceneSpec {
        let n = setup.n_agents;
        let s = &setup.scenario;
        let specs = std::iter::once(&s.target).chain(s.legs.iter().map(|l| &l.target));
        let curves = specs
            .map(|t| {
                let c = wavechain_leader::scenario::shaped(t, s);
                (0..=CURVE_POINTS).map(|i| c.point(i as f64 / CURVE_POINTS as f64)).collect()
            })
            .collect();
        // About a third of the spacing of the target, never invisible.
        let span = setup.targets.windows(2).map(|w| norm3(w[0], w[1])).sum::<f64>().max(1.0);
        SceneSpec {
            n,
            shown: sample_indices(n, MAX_SHOWN),
            sphere_m: (span / n as f64 * 0.6).clamp(0.005, 0.05),
            curves,
            measured: (0..n).collect(),
        }
    }

    /// For the live view: the error of the drawn robots only (all of them up to
    /// [`MAX_SHOWN`]), as only those are read from the board.
    pub fn live(setup: &Setup) -> SceneSpec {
        let mut spec = SceneSpec::new(setup);
        spec.measured = spec.shown.clone();
        spec
    }

    /// Whether robot `j` is a leader (drawn bigger, in another colour).
    pub fn is_leader(&self, j: usize) -> bool {
        j == 0 || j + 1 == self.n
    }

    /// The target curve of leg `leg` (leg 0's if there is no such leg).
    pub fn curve(&self, leg: usize) -> &[[f64; 3]] {
        self.curves.get(leg).or(self.curves.first()).map_or(&[], Vec::as_slice)
    }

    /// The tracking error of the measured robots at `step` (`positions` in agent order).
    pub fn error(&self, setup: &Setup, step: u64, positions: &[[f64; 3]]) -> FrameError {
        let targets = &setup.legs[setup.leg_at(step)].targets;
        let per_robot: Vec<f64> = self
            .measured
            .iter()
            .map(|&j| wavechain_agent::metrics::norm(std::array::from_fn(|d| positions[j][d] - targets[j][d])))
            .collect();
        let max = per_robot.iter().copied().fold(0.0f64, f64::max);
        let rms = (per_robot.iter().map(|e| e * e).sum::<f64>() / per_robot.len().max(1) as f64).sqrt();
        FrameError { per_robot, max, rms }
    }

    /// The scene at simulated time `t_ns`: `positions` in agent order, `leg` in charge.
    pub fn scene(&self, t_ns: u64, positions: &[[f64; 3]], leg: usize) -> SceneUpdate {
        let ts = Some(timestamp(t_ns));
        let point = |p: [f64; 3]| Point3 { x: p[0], y: p[1], z: p[2] };
        let spheres = self
            .shown
            .iter()
            .map(|&j| {
                let p = positions[j];
                let leader = self.is_leader(j);
                let size = self.sphere_m * if leader { LEADER_SCALE } else { 1.0 };
                SpherePrimitive {
                    pose: Some(Pose {
                        position: Some(Vector3 { x: p[0], y: p[1], z: p[2] }),
                        orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
                    }),
                    size: Some(Vector3 { x: size, y: size, z: size }),
                    color: Some(rgba(if leader { LEADER_RGBA } else { FOLLOWER_RGBA })),
                }
            })
            .collect();
        let line = |points: Vec<Point3>, color: Color, thickness: f64| LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(identity()),
            thickness,
            scale_invariant: true,
            points,
            color: Some(color),
            colors: Vec::new(),
            indices: Vec::new(),
        };
        let chain = line(self.shown.iter().map(|&j| point(positions[j])).collect(), rgba(CHAIN_RGBA), 2.0);
        let target = line(self.curve(leg).iter().copied().map(point).collect(), rgba(TARGET_RGBA), 3.0);
        let entity = |id: &str, spheres: Vec<SpherePrimitive>, lines: Vec<LinePrimitive>| SceneEntity {
            timestamp: ts,
            frame_id: "world".into(),
            id: id.into(),
            spheres,
            lines,
            ..SceneEntity::default()
        };
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![entity("robots", spheres, vec![chain]), entity("target", Vec::new(), vec![target])],
        }
    }
}

fn norm3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn rgba([r, g, b, a]: [f64; 4]) -> Color {
    Color { r, g, b, a }
}

fn identity() -> Pose {
    Pose {
        position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
        orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
    }
}

pub fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32)
}

/// Simulated time of step k in nanoseconds.
pub fn step_ns(setup: &Setup, step: u64) -> u64 {
    (setup.t_of(step) * 1e9).round() as u64
}

/// The channels of one sink set (one MCAP file, or the live server), in their own context.
pub struct Channels {
    pub chain: Channel<SceneUpdate>,
    pub plan: Arc<RawChannel>,
    pub error: Arc<RawChannel>,
    pub faults: Channel<foxglove::messages::Log>,
}

impl Channels {
    pub fn new(ctx: &Arc<Context>) -> Result<Channels, foxglove::FoxgloveError> {
        let json_schema = |name: &str, schema: serde_json::Value| {
            Schema::new(name, "jsonschema", serde_json::to_vec(&schema).unwrap_or_default())
        };
        let vec3 = json!({"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3});
        let leader =
            json!({"type": "object", "properties": {"position": vec3, "velocity": vec3, "acceleration": vec3}});
        let plan = ctx
            .channel_builder(PLAN_TOPIC)
            .message_encoding("json")
            .schema(json_schema(
                "wavechain.LeaderPlan",
                json!({"type": "object", "properties": {
                    "t_secs": {"type": "number"}, "step": {"type": "integer"}, "leg": {"type": "integer"},
                    "left": leader, "right": leader}}),
            ))
            .build_raw()?;
        let error = ctx
            .channel_builder(ERROR_TOPIC)
            .message_encoding("json")
            .schema(json_schema(
                "wavechain.TrackingError",
                json!({"type": "object", "properties": {
                    "t_secs": {"type": "number"}, "step": {"type": "integer"}, "leg": {"type": "integer"},
                    "max": {"type": "number"}, "rms": {"type": "number"},
                    "per_robot": {"type": "array", "items": {"type": "number"}}}}),
            ))
            .build_raw()?;
        Ok(Channels {
            chain: ctx.channel_builder(CHAIN_TOPIC).build(),
            plan,
            error,
            faults: ctx.channel_builder(FAULTS_TOPIC).build(),
        })
    }

    /// Log one frame: the scene, the per-robot error, and the plan when known.
    pub fn log_frame(
        &self,
        spec: &SceneSpec,
        setup: &Setup,
        step: u64,
        positions: &[[f64; 3]],
        leaders: Option<&[Kinematics; 2]>,
    ) {
        let t_ns = step_ns(setup, step);
        let leg = setup.leg_at(step);
        self.chain.log_with_time(&spec.scene(t_ns, positions, leg), t_ns);
        let meta = foxglove::PartialMetadata::with_log_time(t_ns);
        let FrameError { per_robot, max, rms } = spec.error(setup, step, positions);
        let t = setup.t_of(step);
        let mut msg = json!({"t_secs": t, "step": step, "leg": leg, "max": max, "rms": rms, "per_robot": per_robot});
        if spec.measured.len() != spec.n {
            msg["robots"] = json!(spec.measured);
        }
        self.error.log_with_meta(&serde_json::to_vec(&msg).unwrap_or_default(), meta);
        if let Some(l) = leaders {
            let k = |s: &Kinematics| json!({"position": s.position, "velocity": s.velocity, "acceleration": s.acceleration});
            let msg = json!({"t_secs": t, "step": step, "leg": leg, "left": k(&l[0]), "right": k(&l[1])});
            self.plan.log_with_meta(&serde_json::to_vec(&msg).unwrap_or_default(), meta);
        }
    }

    /// A log line on `/faults` at simulated time `t_ns`.
    pub fn log_event(&self, t_ns: u64, level: foxglove::messages::log::Level, message: String) {
        let log = foxglove::messages::Log {
            timestamp: Some(timestamp(t_ns)),
            level: level as i32,
            message,
            name: "wavechain".into(),
            file: String::new(),
            line: 0,
        };
        self.faults.log_with_time(&log, t_ns);
    }
}
