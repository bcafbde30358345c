//! One frame of the chain as ROS 2 messages, made from the same frame data as the
//! Foxglove scene (`view::scene`: the robots drawn, their size, the colours, the target
//! curve of the leg in charge, the tracking error), stamped with simulated time.

use super::msg::{
    Clock, ColorRGBA, Float64MultiArray, Header, Marker, MarkerArray, MultiArrayDimension, MultiArrayLayout, Point,
    Pose, PoseArray, Quaternion, Time,
};
use crate::setup::Setup;
use crate::view::scene::{
    step_ns, FrameError, SceneSpec, CHAIN_RGBA, FOLLOWER_RGBA, LEADER_RGBA, LEADER_SCALE, TARGET_RGBA,
};

/// Every pose's and marker's frame.
pub const FRAME_ID: &str = "world";
/// The markers' namespace (`ns`) and their ids.
pub const MARKER_NS: &str = "wavechain";
pub const FOLLOWERS_ID: i32 = 0;
pub const LEADERS_ID: i32 = 1;
pub const CHAIN_ID: i32 = 2;
pub const TARGET_ID: i32 = 3;
/// The label of `<ns>/error`'s one dimension: `data = [max, rms, e_0, ..., e_{N-1}]`.
pub const ERROR_LABEL: &str = "max,rms,robot_0..robot_N-1";

/// One frame's messages.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Simulated time of the frame's step, in ns.
    pub t_ns: u64,
    pub clock: Clock,
    pub chain: PoseArray,
    pub markers: MarkerArray,
    pub error: Float64MultiArray,
}

/// The messages of step `step`, `positions` every robot's in agent order.
pub fn frame(spec: &SceneSpec, setup: &Setup, step: u64, positions: &[[f64; 3]]) -> Frame {
    let t_ns = step_ns(setup, step);
    let stamp = Time::from_ns(t_ns);
    Frame {
        t_ns,
        clock: Clock { clock: stamp },
        chain: pose_array(stamp, positions),
        markers: markers(spec, stamp, positions, setup.leg_at(step)),
        error: error_array(&spec.error(setup, step, positions)),
    }
}

fn header(stamp: Time) -> Header {
    Header { stamp, frame_id: FRAME_ID.into() }
}

/// `<ns>/chain`: every robot's position, identity orientation, in agent order.
pub fn pose_array(stamp: Time, positions: &[[f64; 3]]) -> PoseArray {
    let poses = positions.iter().map(|&p| Pose { position: p.into(), orientation: Quaternion::IDENTITY }).collect();
    PoseArray { header: header(stamp), poses }
}

fn color([r, g, b, a]: [f64; 4]) -> ColorRGBA {
    ColorRGBA { r: r as f32, g: g as f32, b: b as f32, a: a as f32 }
}

fn marker(stamp: Time, id: i32, kind: i32, scale_m: f64, rgba: [f64; 4], points: Vec<Point>) -> Marker {
    Marker {
        header: header(stamp),
        ns: MARKER_NS.into(),
        id,
        r#type: kind,
        action: Marker::ADD,
        pose: Pose { position: Point::default(), orientation: Quaternion::IDENTITY },
        scale: Point { x: scale_m, y: scale_m, z: scale_m },
        color: color(rgba),
        lifetime: Default::default(),
        frame_locked: false,
        points,
        colors: Vec::new(),
        texture_resource: String::new(),
        texture: Default::default(),
        uv_coordinates: Vec::new(),
        text: String::new(),
        mesh_resource: String::new(),
        mesh_file: Default::default(),
        mesh_use_embedded_materials: false,
    }
}

/// `<ns>/markers`: the drawn followers and the leaders as sphere lists (the scene's
/// sizes and colours), the chain as a line strip through the drawn robots, the target
/// curve of leg `leg` as a second line strip.
pub fn markers(spec: &SceneSpec, stamp: Time, positions: &[[f64; 3]], leg: usize) -> MarkerArray {
    let (leaders, followers): (Vec<usize>, Vec<usize>) = spec.shown.iter().partition(|&&j| spec.is_leader(j));
    let points = |js: &[usize]| js.iter().map(|&j| Point::from(positions[j])).collect::<Vec<_>>();
    let curve = spec.curve(leg).iter().map(|&p| Point::from(p)).collect();
    MarkerArray {
        markers: vec![
            marker(stamp, FOLLOWERS_ID, Marker::SPHERE_LIST, spec.sphere_m, FOLLOWER_RGBA, points(&followers)),
            marker(stamp, LEADERS_ID, Marker::SPHERE_LIST, spec.sphere_m * LEADER_SCALE, LEADER_RGBA, points(&leaders)),
            marker(stamp, CHAIN_ID, Marker::LINE_STRIP, spec.sphere_m * 0.25, CHAIN_RGBA, points(&spec.shown)),
            marker(stamp, TARGET_ID, Marker::LINE_STRIP, spec.sphere_m * 0.4, TARGET_RGBA, curve),
        ],
    }
}

/// `<ns>/error`: one dimension labelled [`ERROR_LABEL`], `data = [max, rms, e_0, ...]`.
pub fn error_array(e: &FrameError) -> Float64MultiArray {
    let len = u32::try_from(e.per_robot.len() + 2).unwrap_or(u32::MAX);
    let mut data = Vec::with_capacity(e.per_robot.len() + 2);
    data.extend([e.max, e.rms]);
    data.extend_from_slice(&e.per_robot);
    Float64MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension { label: ERROR_LABEL.into(), size: len, stride: len }],
            data_offset: 0,
        },
        data,
    }
}
