//! The live ROS 2 node `wavechain`: its publishers (`<ns>/chain`, `<ns>/markers`,
//! `<ns>/error`, `/clock`, `/rosout`), and the two ways frames reach it: a running chain's
//! board ([`Ros2Node::watch_board`], as the live view reads it) and a finished recording
//! at the pace of simulated time ([`Ros2Node::stream`]).

use std::path::Path as FsPath;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use ros2_client::log::LogLevel;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::RosoutRaw;
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile};
use serde::Serialize;
use wavechain_config::{Ros2Qos, Ros2Spec};

use super::frame::{frame, Frame};
use super::msg::{self, Clock, Float64MultiArray, MarkerArray, PoseArray, TypeInfo};
use crate::record::Recording;
use crate::setup::Setup;
use crate::view::scene::SceneSpec;

/// The node's name (in the root namespace: `/wavechain`).
pub const NODE_NAME: &str = "wavechain";
/// The largest `ROS_DOMAIN_ID` (DDS's port mapping stops at 232).
pub const MAX_DOMAIN_ID: u16 = 232;
/// How many frames a writer keeps for a slow reliable subscriber.
const HISTORY_DEPTH: usize = 32;
/// How long a finished stream waits after its last frame before the node goes (the
/// reliable writers resend what a subscriber missed meanwhile).
const DRAIN: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    #[error("ROS_DOMAIN_ID={value}: not a domain id (an integer from 0 to {MAX_DOMAIN_ID})")]
    DomainId { value: String },
    #[error("ros2.namespace = {namespace:?}: {reason}")]
    Name { namespace: String, reason: String },
    #[error("ROS 2 node: {what}: {reason}")]
    Dds { what: String, reason: String },
}

pub(super) fn dds(what: impl Into<String>) -> impl FnOnce(String) -> Ros2Error {
    let what = what.into();
    move |reason| Ros2Error::Dds { what, reason }
}

/// The domain id: `ROS_DOMAIN_ID` when set (and not empty), else 0.
pub fn domain_id() -> Result<u16, Ros2Error> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.trim().is_empty() => {
            v.trim().parse::<u16>().ok().filter(|&d| d <= MAX_DOMAIN_ID).ok_or(Ros2Error::DomainId { value: v })
        }
        _ => Ok(0),
    }
}

/// The QoS of every published topic: `ros2.qos`, volatile, the last frames kept.
pub fn qos_of(spec: &Ros2Spec) -> QosProfile {
    let reliability = match spec.qos {
        Ros2Qos::Reliable => Reliability::Reliable { when_full: WhenFull::DEFAULT },
        Ros2Qos::BestEffort => Reliability::BestEffort,
    };
    QosProfile::publisher_default()
        .reliability(reliability)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: HISTORY_DEPTH })
}

/// A topic's name under the namespace: `<ns>/<base>` (`/chain` in the root namespace).
pub fn topic_name(namespace: &str, base: &str) -> Result<Name, Ros2Error> {
    Name::new(namespace, base).map_err(|e| Ros2Error::Name { namespace: namespace.to_string(), reason: e.to_string() })
}

/// A started node and its publishers.
pub struct Ros2Node {
    chain: Publisher<PoseArray>,
    markers: Publisher<MarkerArray>,
    error: Publisher<Float64MultiArray>,
    clock: Publisher<Clock>,
    /// The frame topics' full names (`/wavechain/chain`, ...), for their subscribers.
    frame_topics: Vec<String>,
    node: Node,
    /// The simulated time of the last published frame (the stamp of `/rosout` records
    /// that answer something happening now, such as a refused target).
    last_t_ns: AtomicU64,
    spec: Ros2Spec,
    domain_id: u16,
    // Last: dropped after the node and its writers (fields drop in order).
    _context: Context,
}

impl std::fmt::Debug for Ros2Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Node").field("namespace", &self.spec.namespace).field("domain_id", &self.domain_id).finish()
    }
}

impl Ros2Node {
    /// Join the domain (`ROS_DOMAIN_ID`) as the node `/wavechain` and create the
    /// publishers. Prints where it publishes.
    pub fn start(spec: &Ros2Spec) -> Result<Ros2Node, Ros2Error> {
        let domain_id = domain_id()?;
        let qos = qos_of(spec);
        let ns = spec.namespace.as_str();
        let names = [topic_name(ns, "chain")?, topic_name(ns, "markers")?, topic_name(ns, "error")?];
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|e| dds("joining the domain")(e.to_string()))?;
        let options = NodeOptions::new().enable_rosout(true).start_parameter_services(false);
        let name = NodeName::new("/", NODE_NAME).map_err(|e| dds("the node's name")(e.to_string()))?;
        let mut node = context.new_node(name, options).map_err(|e| dds("creating the node")(e.to_string()))?;
        let frame_topics = names.iter().map(|n| n.to_string()).collect();
        let [chain, markers, error] = names;
        let chain = publisher(&mut node, &chain, &msg::POSE_ARRAY, &qos)?;
        let markers = publisher(&mut node, &markers, &msg::MARKER_ARRAY, &qos)?;
        let error = publisher(&mut node, &error, &msg::FLOAT64_MULTI_ARRAY, &qos)?;
        let clock = publisher(&mut node, &topic_name("/", "clock")?, &msg::CLOCK, &qos)?;
        // No spinner: RustDDS runs discovery on its own threads, the publishers are
        // synchronous, and the node serves no parameters (a spinner would also
        // subscribe to `/clock`, which this node publishes).
        eprintln!(
            "ros2: node /{NODE_NAME} on domain {domain_id}, topics {}/{{chain,markers,error}}, /clock, /rosout",
            if ns == "/" { "" } else { ns }
        );
        Ok(Ros2Node {
            chain,
            markers,
            error,
            clock,
            frame_topics,
            node,
            last_t_ns: AtomicU64::new(0),
            spec: spec.clone(),
            domain_id,
            _context: context,
        })
    }

    pub fn domain_id(&self) -> u16 {
        self.domain_id
    }

    pub fn namespace(&self) -> &str {
        &self.spec.namespace
    }

    pub(super) fn node_mut(&mut self) -> &mut Node {
        &mut self.node
    }

    /// Whether a subscriber of any of the frame topics has been discovered.
    pub fn has_subscribers(&self) -> bool {
        self.frame_topics.iter().any(|t| self.node.subscription_count(t) > 0)
    }

    /// Publish one frame: `/clock` first (a `use_sim_time` node sees the frame's time),
    /// then the chain, the markers and the error.
    pub fn publish(&self, f: &Frame) {
        self.last_t_ns.store(f.t_ns, Ordering::Release);
        warn_on("/clock", self.clock.publish(f.clock));
        warn_on("chain", self.chain.publish(f.chain.clone()));
        warn_on("markers", self.markers.publish(f.markers.clone()));
        warn_on("error", self.error.publish(f.error.clone()));
    }

    /// The simulated time of the last frame published (0 before the first).
    pub fn sim_time_ns(&self) -> u64 {
        self.last_t_ns.load(Ordering::Acquire)
    }

    /// A record on `/rosout` stamped with simulated time `t_ns`.
    pub fn log(&self, t_ns: u64, level: LogLevel, message: &str) {
        let t = msg::Time::from_ns(t_ns);
        self.node.rosout_raw(
            ros2_client::builtin_interfaces::Time::new(t.sec, t.nanosec),
            level,
            NODE_NAME,
            message,
            "",
            "",
            0,
        );
    }

    /// Publish a running chain from its board until `stop` is set (the live view's
    /// rule: the newest frame every robot has completed, at most `ros2.rate_hz` a second
    /// of wall clock). Every robot is read; the robots do not know it.
    pub fn watch_board(&self, setup: &Setup, board_path: &FsPath, stop: &AtomicBool) {
        let spec = SceneSpec::new(setup);
        let all: Vec<usize> = (0..setup.n_agents).collect();
        crate::view::live::read_board(setup, board_path, stop, &all, self.spec.rate_hz, &mut |step, positions| {
            self.publish(&frame(&spec, setup, step, positions))
        });
    }

    /// Stream a finished recording at the pace of simulated time (`view::live::pace` at
    /// `ros2.rate_hz`), after waiting up to `wait` for a subscriber of a frame topic;
    /// `events` (simulated time in ns, level, text; in time order) go to `/rosout` as
    /// the stream passes their time.
    pub fn stream(&self, setup: &Setup, rec: &Recording, events: &[(u64, LogLevel, String)], wait: Duration) {
        if !crate::view::live::wait_for_subscriber(wait, || self.has_subscribers()) {
            return;
        }
        let spec = SceneSpec::new(setup);
        let n = rec.n_agents;
        let mut next_event = 0;
        let done = crate::view::live::pace(setup, rec, self.spec.rate_hz, &mut |f| {
            let fr = frame(&spec, setup, rec.steps[f], &rec.positions[f * n..(f + 1) * n]);
            while let Some((t_ns, level, text)) = events.get(next_event).filter(|e| e.0 <= fr.t_ns) {
                self.log(*t_ns, *level, text);
                next_event += 1;
            }
            self.publish(&fr);
        });
        if done {
            for (t_ns, level, text) in &events[next_event.min(events.len())..] {
                self.log(*t_ns, *level, text);
            }
            std::thread::sleep(DRAIN);
        }
    }

    /// Leave the domain (the writers, the node, then the participant, in that order).
    pub fn stop(self) {
        drop(self);
    }
}

fn publisher<M: Serialize>(
    node: &mut Node,
    name: &Name,
    ty: &TypeInfo,
    qos: &QosProfile,
) -> Result<Publisher<M>, Ros2Error> {
    let topic = node
        .create_topic(name, MessageTypeName::new(ty.package, ty.name), qos)
        .map_err(|e| dds(format!("topic {name}"))(e.to_string()))?;
    node.create_publisher(&topic, None).map_err(|e| dds(format!("publisher of {name}"))(e.to_string()))
}

fn warn_on<E: std::fmt::Display>(topic: &str, r: Result<(), E>) {
    if let Err(e) = r {
        tracing::warn!("ROS 2: publishing on {topic}: {e}");
    }
}
