//! `<ns>/target` (`nav_msgs/msg/Path`): a new target curve for a chain kept alive (`run
//! --serve` wires it to its channel of targets). A message is untrusted input: it is
//! turned into points only when valid ([`validate`]: 2 to [`MAX_TARGET_POSES`] poses,
//! every coordinate finite, in frame `world`, the message's and each pose's frame_id
//! `world` or empty); a valid one goes to a [`TargetSink`], an invalid one is answered
//! with an error on `/rosout` naming what is wrong. Orientations and stamps are ignored.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use ros2_client::log::LogLevel;
use ros2_client::qos::{History, WhenFull};
use ros2_client::{MessageTypeName, QosProfile, Subscription};

use super::frame::FRAME_ID;
use super::msg::{self, Path};
use super::node::{dds, topic_name, Ros2Error, Ros2Node};

/// The most poses a target may have (the most robots a chain may have).
pub const MAX_TARGET_POSES: usize = wavechain_config::AGENTS_RANGE.1;

/// Why a `<ns>/target` message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetRejected {
    #[error("a target needs at least 2 poses, got {0}")]
    TooFew(usize),
    #[error("a target has at most {MAX_TARGET_POSES} poses, got {0}")]
    TooMany(usize),
    #[error("pose {index}: position.{axis} is not finite ({value})")]
    NotFinite { index: usize, axis: char, value: f64 },
    #[error("{which} frame_id is `{frame}`: targets are in `{FRAME_ID}` (or an empty frame_id)")]
    Frame { which: String, frame: String },
}

/// The points of a valid target (see the module).
pub fn validate(path: &Path) -> Result<Vec<[f64; 3]>, TargetRejected> {
    let in_world = |f: &str| f.is_empty() || f == FRAME_ID;
    if !in_world(&path.header.frame_id) {
        return Err(TargetRejected::Frame { which: "the path's".into(), frame: path.header.frame_id.clone() });
    }
    let n = path.poses.len();
    if n < 2 {
        return Err(TargetRejected::TooFew(n));
    }
    if n > MAX_TARGET_POSES {
        return Err(TargetRejected::TooMany(n));
    }
    let mut points = Vec::with_capacity(n);
    for (index, p) in path.poses.iter().enumerate() {
        if !in_world(&p.header.frame_id) {
            return Err(TargetRejected::Frame { which: format!("pose {index}'s"), frame: p.header.frame_id.clone() });
        }
        let q = p.pose.position;
        for (axis, value) in [('x', q.x), ('y', q.y), ('z', q.z)] {
            if !value.is_finite() {
                return Err(TargetRejected::NotFinite { index, axis, value });
            }
        }
        points.push([q.x, q.y, q.z]);
    }
    Ok(points)
}

/// Where valid targets go: `false` when nobody takes them any more.
pub trait TargetSink {
    fn accept(&self, points: Vec<[f64; 3]>) -> bool;
}

impl TargetSink for mpsc::Sender<Vec<[f64; 3]>> {
    fn accept(&self, points: Vec<[f64; 3]>) -> bool {
        self.send(points).is_ok()
    }
}

/// The subscription to `<ns>/target`.
pub struct TargetSubscription {
    sub: Subscription<Path>,
}

impl std::fmt::Debug for TargetSubscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TargetSubscription")
    }
}

/// What one [`TargetSubscription::poll`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Polled {
    pub accepted: usize,
    pub rejected: usize,
    /// The sink is gone: nothing more will be taken.
    pub closed: bool,
}

impl Ros2Node {
    /// Subscribe to `<ns>/target` (reliable, the last 10 messages kept).
    pub fn subscribe_target(&mut self) -> Result<TargetSubscription, Ros2Error> {
        let name = topic_name(self.namespace(), "target")?;
        let qos = QosProfile::subscription_default()
            .reliability_reliable(WhenFull::DEFAULT)
            .history(History::KeepLast { depth: 10 });
        let node = self.node_mut();
        let topic = node
            .create_topic(&name, MessageTypeName::new(msg::PATH.package, msg::PATH.name), &qos)
            .map_err(|e| dds(format!("topic {name}"))(e.to_string()))?;
        let sub = node
            .create_subscription(&topic, None)
            .map_err(|e| dds(format!("subscription to {name}"))(e.to_string()))?;
        Ok(TargetSubscription { sub })
    }
}

impl TargetSubscription {
    /// Take every message waiting: valid targets to `sink`, invalid ones answered on
    /// `/rosout` (stamped with `t_ns`, the chain's simulated time).
    pub fn poll(&self, node: &Ros2Node, sink: &dyn TargetSink, t_ns: u64) -> Polled {
        let mut polled = Polled::default();
        loop {
            match self.sub.take() {
                Ok(Some((path, _info))) => match validate(&path) {
                    Ok(points) => {
                        polled.accepted += 1;
                        if !sink.accept(points) {
                            polled.closed = true;
                            return polled;
                        }
                    }
                    Err(why) => {
                        polled.rejected += 1;
                        node.log(t_ns, LogLevel::Error, &format!("target refused: {why}"));
                    }
                },
                Ok(None) => return polled,
                Err(e) => {
                    // A message that does not even decode.
                    polled.rejected += 1;
                    node.log(t_ns, LogLevel::Error, &format!("target refused: not a nav_msgs/msg/Path: {e}"));
                }
            }
        }
    }

    /// Forward targets to `sink` until `stop` is set or the sink is gone, polling every
    /// 20 ms; `t_ns` reads the chain's simulated time for `/rosout`'s stamps.
    pub fn forward(&self, node: &Ros2Node, sink: &dyn TargetSink, stop: &AtomicBool, t_ns: &dyn Fn() -> u64) {
        while !stop.load(Ordering::Acquire) {
            if self.poll(node, sink, t_ns()).closed {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::msg::{Header, Point, Pose, PoseStamped, Quaternion, Time};

    fn path(frame: &str, points: &[[f64; 3]]) -> Path {
        let header = |f: &str| Header { stamp: Time::default(), frame_id: f.into() };
        Path {
            header: header(frame),
            poses: points
                .iter()
                .map(|&p| PoseStamped {
                    header: header(""),
                    pose: Pose { position: Point::from(p), orientation: Quaternion::IDENTITY },
                })
                .collect(),
        }
    }

    #[test]
    fn a_valid_path_gives_its_points_in_order() {
        let pts = [[0.0, 1.0, 2.0], [3.5, -4.0, 0.0], [1e-300, 0.0, -0.0]];
        assert_eq!(validate(&path("world", &pts)), Ok(pts.to_vec()));
        assert_eq!(validate(&path("", &pts[..2])), Ok(pts[..2].to_vec()));
    }

    #[test]
    fn fewer_than_two_poses_are_refused() {
        assert_eq!(validate(&path("world", &[])), Err(TargetRejected::TooFew(0)));
        assert_eq!(validate(&path("world", &[[1.0, 2.0, 3.0]])), Err(TargetRejected::TooFew(1)));
    }

    #[test]
    fn a_non_finite_coordinate_is_refused_by_pose_and_axis() {
        for (bad, axis) in [(f64::NAN, 'x'), (f64::INFINITY, 'y'), (f64::NEG_INFINITY, 'z')] {
            let mut p = [[0.0; 3], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]];
            p[2][(axis as u8 - b'x') as usize] = bad;
            match validate(&path("world", &p)) {
                Err(TargetRejected::NotFinite { index: 2, axis: a, .. }) => assert_eq!(a, axis),
                other => panic!("{axis}: {other:?}"),
            }
        }
    }

    #[test]
    fn another_frame_is_refused() {
        let pts = [[0.0; 3], [1.0, 0.0, 0.0]];
        assert!(matches!(validate(&path("map", &pts)), Err(TargetRejected::Frame { .. })));
        let mut p = path("world", &pts);
        p.poses[1].header.frame_id = "base_link".into();
        let e = validate(&p).expect_err("a pose in another frame");
        assert!(e.to_string().contains("pose 1's frame_id is `base_link`"), "{e}");
    }

    #[test]
    fn too_many_poses_are_refused() {
        let pts = vec![[0.0; 3]; MAX_TARGET_POSES + 1];
        assert_eq!(validate(&path("world", &pts)), Err(TargetRejected::TooMany(MAX_TARGET_POSES + 1)));
    }

    #[test]
    fn a_valid_target_reaches_the_channel_and_a_closed_one_says_so() {
        let (tx, rx) = mpsc::channel();
        assert!(tx.accept(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]));
        assert_eq!(rx.recv().ok(), Some(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]));
        drop(rx);
        assert!(!tx.accept(vec![[0.0; 3]; 2]));
    }
}
