//! `trajectory.ros2.mcap`: the recorded frames as a rosbag2 recording (MCAP profile
//! `ros2`, schemas `ros2msg`, messages `cdr`) on the live node's topics, written by
//! `run` and `simulate` with `--ros2` next to `trajectory.mcap` (`--no-mcap` writes
//! neither). Every recorded frame is in it (the live topics are rate-bounded, the bag
//! is not); the CDR bytes are the DDS writers' own ([`super::cdr`]). `ros2 bag play
//! trajectory.ros2.mcap --clock` replays it; `ros2 bag info` lists it.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use ros2_client::log::LogLevel;
use serde::Serialize;

use super::cdr::{encode, CdrError};
use super::frame::frame;
use super::msg::{self, TypeInfo};
use super::node::{topic_name, Ros2Error};
use crate::faults::FaultReport;
use crate::record::Recording;
use crate::setup::Setup;
use crate::view::scene::SceneSpec;

pub const FILE: &str = "trajectory.ros2.mcap";
/// Where the file is written before it replaces `FILE` (a failed write keeps the old one).
const PARTIAL: &str = "trajectory.ros2.mcap.partial";

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {source}")]
    Mcap { path: String, source: mcap::McapError },
    #[error("{path}: {source}")]
    Cdr { path: String, source: CdrError },
    #[error(transparent)]
    Name(#[from] Ros2Error),
}

/// The rosbag2 level of a fault event (`rcl_interfaces/msg/Log`'s byte).
pub fn level_byte(level: LogLevel) -> u8 {
    level as u8
}

/// The fault events of a run as `/rosout` records: each fault as it takes effect
/// (warning), each detected loss (error), in simulated time (`view::mcap`'s events).
pub fn rosout_events(setup: &Setup, report: Option<&FaultReport>) -> Vec<(u64, LogLevel, String)> {
    use foxglove::messages::log::Level;
    let Some(report) = report else { return Vec::new() };
    crate::view::mcap::fault_events(setup, report)
        .into_iter()
        .map(|(t, level, text)| (t, if level == Level::Error { LogLevel::Error } else { LogLevel::Warn }, text))
        .collect()
}

/// Write `dir/trajectory.ros2.mcap` (see the module).
pub fn write(dir: &Path, setup: &Setup, rec: &Recording, faults: Option<&FaultReport>) -> Result<(), BagError> {
    let (path, partial) = (dir.join(FILE), dir.join(PARTIAL));
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |source| BagError::Io { path, source }
    };
    let file = std::fs::File::create(&partial).map_err(io(&partial))?;
    write_to(BufWriter::new(file), &partial, setup, rec, faults)?;
    std::fs::rename(&partial, &path).map_err(io(&path))
}

struct Bag<W: std::io::Write + std::io::Seek> {
    writer: mcap::Writer<W>,
    path: String,
    sequence: u32,
}

impl<W: std::io::Write + std::io::Seek> Bag<W> {
    fn channel(&mut self, topic: &str, ty: &TypeInfo) -> Result<u16, BagError> {
        let path = self.path.clone();
        let err = move |source| BagError::Mcap { path, source };
        let schema =
            self.writer.add_schema(&ty.full_name(), "ros2msg", ty.definition.as_bytes()).map_err(err.clone())?;
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), String::new());
        self.writer.add_channel(schema, topic, "cdr", &meta).map_err(err)
    }

    fn message<M: Serialize>(&mut self, channel: u16, t_ns: u64, m: &M) -> Result<(), BagError> {
        let data = encode(m).map_err(|source| BagError::Cdr { path: self.path.clone(), source })?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|source| BagError::Mcap { path: self.path.clone(), source })
    }
}

fn write_to<W: std::io::Write + std::io::Seek>(
    w: W,
    path: &Path,
    setup: &Setup,
    rec: &Recording,
    faults: Option<&FaultReport>,
) -> Result<(), BagError> {
    let path_text = path.display().to_string();
    let writer = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Lz4))
        .create(w)
        .map_err(|source| BagError::Mcap { path: path_text.clone(), source })?;
    let mut bag = Bag { writer, path: path_text.clone(), sequence: 0 };
    let ns = setup.scenario.ros2.namespace.as_str();
    let chain = bag.channel(&topic_name(ns, "chain")?.to_string(), &msg::POSE_ARRAY)?;
    let markers = bag.channel(&topic_name(ns, "markers")?.to_string(), &msg::MARKER_ARRAY)?;
    let error = bag.channel(&topic_name(ns, "error")?.to_string(), &msg::FLOAT64_MULTI_ARRAY)?;
    let clock = bag.channel("/clock", &msg::CLOCK)?;
    let rosout = bag.channel("/rosout", &msg::LOG)?;
    let spec = SceneSpec::new(setup);
    let n = rec.n_agents;
    let events = rosout_events(setup, faults);
    let mut next_event = 0;
    for (f, &step) in rec.steps.iter().enumerate() {
        let fr = frame(&spec, setup, step, &rec.positions[f * n..(f + 1) * n]);
        while let Some((t_ns, level, text)) = events.get(next_event).filter(|e| e.0 <= fr.t_ns) {
            bag.message(rosout, *t_ns, &log_record(*t_ns, *level, text))?;
            next_event += 1;
        }
        bag.message(clock, fr.t_ns, &fr.clock)?;
        bag.message(chain, fr.t_ns, &fr.chain)?;
        bag.message(markers, fr.t_ns, &fr.markers)?;
        bag.message(error, fr.t_ns, &fr.error)?;
    }
    for (t_ns, level, text) in events.iter().skip(next_event) {
        bag.message(rosout, *t_ns, &log_record(*t_ns, *level, text))?;
    }
    bag.writer.finish().map_err(|source| BagError::Mcap { path: path_text, source })?;
    Ok(())
}

/// A `/rosout` record as the node writes it (name `wavechain`).
pub fn log_record(t_ns: u64, level: LogLevel, text: &str) -> msg::Log {
    let t = msg::Time::from_ns(t_ns);
    msg::Log {
        stamp: ros2_client::builtin_interfaces::Time::new(t.sec, t.nanosec),
        level: level_byte(level),
        name: super::node::NODE_NAME.into(),
        msg: text.into(),
        file: String::new(),
        function: String::new(),
        line: 0,
    }
}
