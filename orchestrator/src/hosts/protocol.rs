//! The orchestrator <-> host-daemon protocol: every message, serialized with serde_json
//! (`float_roundtrip` is on, so an f64 comes back with the same bits), plus the
//! fingerprints both sides compare before any robot starts.
//!
//! A run, seen from one host:
//! `Hello` (build and protocol must match) -> `Assign` (the scenario and the slice; the
//! host computes the plan itself and refuses a plan fingerprint other than the
//! orchestrator's) -> `Ready` -> `Release` -> `Budget` / `Pacing` / `Status` ... ->
//! `Collect` (the slice's recording) -> `Stop`. With `[[legs]]`, at each hand-over step
//! k: `Budget` to k -> (every slice completed k) `States` -> `Handover` to the hosts of
//! the leaders -> `Budget` on.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use wavechain_agent::metrics::{AgentMetrics, ErrorAcc};

use super::HostError;
use crate::setup::Setup;

/// Bumped whenever a message changes shape or meaning. 3: an assignment's orchestrator
/// holds `wc/run/<run>/alive` for the whole run (a host refuses an assignment without it
/// and stops its slice when it vanishes). 4: [`LinkLatency`] carries `max_us` and
/// `mean_us`, and a slice's recording carries its cuts' measured waits. 5: `States` and
/// `Handover` (re-formations across hosts). 6: loss and bridge notices on a cut's link,
/// `Lost`, `Collect` from a frame (collected during the run), a slice's recording
/// carries its fault information. 7: [`WireAcc`] carries the squared errors' max
/// (`max_sq`, as `ErrorAcc` does). 8: the `Alive` notice on a cut's link. 9: an
/// assignment's scenario names no path, its files' values travel in [`Assignment::files`];
/// requests and replies have a size limit, a recording comes in pages.
pub const PROTOCOL_VERSION: u32 = 9;

/// This build as a host sees it: the crate version, the robots' wire/board layout
/// (`wavechain_agent::protocol::LAYOUT_VERSION`) and the host protocol version. Hosts that
/// differ in any of them are refused.
pub fn build_fingerprint() -> String {
    format!(
        "wavechain {} layout {:016x} protocol {}",
        env!("CARGO_PKG_VERSION"),
        wavechain_agent::protocol::LAYOUT_VERSION,
        PROTOCOL_VERSION
    )
}

/// FNV-1a over bits, so two processes agree only when they computed the same numbers.
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn vec3s(&mut self, vs: &[[f64; 3]]) {
        self.u64(vs.len() as u64);
        for v in vs {
            v.iter().for_each(|x| self.f64(*x));
        }
    }
}

/// A fingerprint of everything a slice's robots are given: the step, the gain, every
/// robot's forcing, target and start state (every leg), the post-arrival constants, and
/// both leaders' planned position, velocity and acceleration at every step of leg 0.
/// Two hosts that computed the plan from the same scenario agree bit for bit.
pub fn plan_fingerprint(setup: &Setup) -> String {
    let mut h = Fnv::new();
    h.u64(setup.n_agents as u64);
    h.u64(setup.dims as u64);
    h.u64(setup.steps);
    h.u64(setup.record_stride);
    h.f64(setup.dt_secs);
    h.f64(setup.gain);
    h.vec3s(&setup.start_position);
    h.vec3s(&setup.start_velocity);
    for leg in &setup.legs {
        h.u64(leg.handover_step);
        h.f64(leg.t_arrive_secs);
        h.vec3s(&leg.targets);
        h.vec3s(&leg.forcing);
    }
    let p = &setup.post;
    h.u64(p.from_step);
    h.f64(p.damping_weight);
    h.u64(u64::from(p.damping_substeps));
    h.u64(u64::from(p.absorbing));
    h.f64(p.c_over_h);
    p.absorb_offset.iter().for_each(|x| h.f64(*x));
    for k in 0..=setup.steps {
        for end in [wavechain_leader::End::Left, wavechain_leader::End::Right] {
            let s = setup.plan.leader(end, setup.t_of(k));
            h.vec3s(&[s.position, s.velocity, s.acceleration]);
        }
    }
    format!("{:016x}", h.0)
}

/// A fingerprint of both leaders' replay entries of a hand-over (left, right; every bit of
/// position, velocity and acceleration): what a host computed from the states it was
/// sent, compared with what the orchestrator computed, before the host writes its board.
pub fn replay_fingerprint(replay: &[Vec<wavechain_agent::integrate::Kinematics>; 2]) -> String {
    let mut h = Fnv::new();
    for side in replay {
        h.u64(side.len() as u64);
        for e in side {
            h.vec3s(&[e.position, e.velocity, e.acceleration]);
        }
    }
    format!("{:016x}", h.0)
}

/// A contiguous block of robots `first..=last`, the part of the chain one host runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Slice {
    pub first: usize,
    pub last: usize,
}

impl Slice {
    pub fn len(&self) -> usize {
        self.last + 1 - self.first
    }
    pub fn is_empty(&self) -> bool {
        self.last < self.first
    }
    pub fn contains(&self, j: usize) -> bool {
        (self.first..=self.last).contains(&j)
    }
}

impl std::fmt::Display for Slice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "robots {}..={}", self.first, self.last)
    }
}

/// Checks that `slices`, in chain order, cover `0..n` exactly once, each non-empty.
pub fn check_slices(slices: &[Slice], n: usize) -> Result<(), String> {
    if slices.is_empty() {
        return Err("no slices".into());
    }
    let mut next = 0;
    for (i, s) in slices.iter().enumerate() {
        if s.is_empty() {
            return Err(format!("slice {i} ({}..={}) is empty", s.first, s.last));
        }
        if s.first < next {
            return Err(format!("slice {i} ({s}) overlaps the slice before it (which ends at robot {})", next - 1));
        }
        if s.first > next {
            return Err(format!("slice {i} ({s}) leaves robots {next}..={} on no host", s.first - 1));
        }
        next = s.last + 1;
    }
    if next != n {
        return Err(if next > n {
            format!("the slices reach robot {} but the chain has {n} robots (0..={})", next - 1, n - 1)
        } else {
            format!("the slices end at robot {} and leave robots {next}..={} on no host", next - 1, n - 1)
        });
    }
    Ok(())
}

/// Contiguous slices of `0..n` with sizes proportional to `weights` (largest remainders
/// get the spare robots, earlier hosts first on ties); every host gets at least one robot.
pub fn split_by_weight(n: usize, weights: &[f64]) -> Result<Vec<Slice>, String> {
    if weights.is_empty() {
        return Err("no hosts".into());
    }
    if let Some((i, w)) = weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w > 0.0)) {
        return Err(format!("weight {w} of host {i} is not a positive number"));
    }
    if n < weights.len() {
        return Err(format!("{} hosts for a chain of {n} robots: every host needs at least one", weights.len()));
    }
    let total: f64 = weights.iter().sum();
    let exact: Vec<f64> = weights.iter().map(|w| n as f64 * w / total).collect();
    let mut sizes: Vec<usize> = exact.iter().map(|x| (x.floor() as usize).max(1)).collect();
    while sizes.iter().sum::<usize>() > n {
        // Only the max(1) above can overshoot: take back from the largest.
        let i = (0..sizes.len()).max_by_key(|&i| (sizes[i], std::cmp::Reverse(i))).unwrap_or(0);
        sizes[i] -= 1;
    }
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by(|&a, &b| (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor())).then(a.cmp(&b)));
    let mut spare = n - sizes.iter().sum::<usize>();
    for &i in order.iter().cycle() {
        if spare == 0 {
            break;
        }
        sizes[i] += 1;
        spare -= 1;
    }
    Ok(slices_of_sizes(&sizes))
}

/// Contiguous slices of the given sizes, in order.
pub fn slices_of_sizes(sizes: &[usize]) -> Vec<Slice> {
    let mut first = 0;
    sizes
        .iter()
        .map(|&len| {
            let s = Slice { first, last: (first + len).wrapping_sub(1) };
            first += len;
            s
        })
        .collect()
}

/// What the orchestrator asks of a host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "request", rename_all = "snake_case")]
pub enum Request {
    /// Who are you, and are you of my build?
    Hello { build: String, protocol: u32 },
    /// Run this slice of this scenario (spawn, connect, then report ready).
    Assign(Box<Assignment>),
    /// Step 0 may start.
    Release { run: String },
    /// Robots may step up to `to_step` (a pause is a budget at the current step).
    Budget { run: String, to_step: u64 },
    /// Pace the slice at this real-time factor (0 = as fast as the chain goes). Refused by
    /// this build's hosts: the pace is the scenario's `runtime.real_time_factor`, fixed at
    /// assignment (each host paces its slice from its own release), as on one host.
    Pacing { run: String, real_time_factor: f64 },
    /// The slice's robots' states at `step` (answered only when every robot of the slice
    /// completed `step` and no more: paused there by the budget).
    States { run: String, step: u64 },
    /// A re-formation hand-over: re-plan from the whole chain's states and rewrite the
    /// leaders' replay on this host's board (see [`Handover`]).
    Handover(Box<Handover>),
    /// Progress and state.
    Status { run: String },
    /// The slice's recording from frame `from_frame` on (the frames the orchestrator
    /// does not hold yet): polled during the run, so that what was recorded survives a
    /// host that dies, and asked once more at the end.
    Collect {
        run: String,
        #[serde(default)]
        from_frame: u64,
    },
    /// Robots `first..=last` (a lost host's slice) are lost: a cut robot of this host
    /// next to them holds its remote neighbour from the last state its relay republished.
    Lost { run: String, first: usize, last: usize },
    /// Stop the slice's robots, clean up, forget the run.
    Stop { run: String },
}

impl Request {
    /// A short name for errors.
    pub fn name(&self) -> &'static str {
        match self {
            Request::Hello { .. } => "hello",
            Request::Assign(_) => "assign",
            Request::Release { .. } => "release",
            Request::Budget { .. } => "budget",
            Request::Pacing { .. } => "pacing",
            Request::States { .. } => "states",
            Request::Handover(_) => "handover",
            Request::Status { .. } => "status",
            Request::Collect { .. } => "collect",
            Request::Lost { .. } => "lost",
            Request::Stop { .. } => "stop",
        }
    }
}

/// A slice assignment: everything a host needs to run its part of the chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    /// The run's name (a key chunk): its keys, its iceoryx2 domain on the host.
    pub run: String,
    /// The orchestrator's [`build_fingerprint`].
    pub build: String,
    /// The resolved scenario (as `scenario.json`, every path blanked); the host plans
    /// from it and [`Assignment::files`].
    pub scenario: serde_json::Value,
    /// The values of every file the scenario names, read by the orchestrator: a host
    /// never opens a path it was sent.
    pub files: super::files::Files,
    /// The orchestrator's [`plan_fingerprint`]: the host refuses to run a different plan.
    pub plan_fingerprint: String,
    /// This host's slice.
    pub slice: Slice,
    /// The hosts of the slices to the left and right (for the cut links), by name.
    pub left_host: Option<String>,
    pub right_host: Option<String>,
}

/// A hand-over across hosts. The whole chain's states cross, not the replay entries: a
/// host of the leader computes the leg's plan itself (the one copy of the rule,
/// `runtime::handover_replay`), as it computed the first plan at assignment, and writes
/// its board only if its entries have the orchestrator's fingerprint. That is N robots'
/// position and velocity per hand-over instead of 2 x 9 f64 for every remaining step, and
/// a host that would replay other numbers than the orchestrator records refuses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Handover {
    pub run: String,
    /// The leg that starts (`>= 1`) and its hand-over step (the chain is paused there).
    pub leg: usize,
    pub step: u64,
    /// Every robot's position and velocity at `step`, in chain order.
    pub positions: Vec<[f64; 3]>,
    pub velocities: Vec<[f64; 3]>,
    /// The orchestrator's [`replay_fingerprint`] of the entries from `step + 1` on.
    pub replay_fingerprint: String,
}

/// A slice's robots' states at a step (the answer to `States`), in slice order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SliceStates {
    pub run: String,
    pub slice: Slice,
    pub step: u64,
    pub positions: Vec<[f64; 3]>,
    pub velocities: Vec<[f64; 3]>,
}

/// Why a host refused or failed a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// Another build or protocol version.
    OtherBuild,
    /// The host's plan differs from the orchestrator's.
    PlanMismatch,
    /// The slice does not fit the scenario.
    BadSlice,
    /// The scenario is not valid here.
    BadScenario,
    /// The host runs another run.
    Busy,
    /// The request names a run this host does not have.
    UnknownRun,
    /// Something failed while running (spawning, a robot, the link).
    Failed,
    /// The request could not be read.
    BadRequest,
}

/// What a host answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reply", rename_all = "snake_case")]
pub enum Reply {
    Hello(HostHello),
    /// The slice's robots are up and connected: step 0 may be released.
    Ready {
        run: String,
        plan_fingerprint: String,
        startup_secs: f64,
    },
    Ok,
    Status(HostStatus),
    Recording(Box<SliceRecording>),
    States(Box<SliceStates>),
    Error {
        kind: ErrorKind,
        message: String,
    },
}

/// A host's introduction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostHello {
    pub name: String,
    pub build: String,
    pub protocol: u32,
    /// Its zenoh id, and the ids of the peers its session is connected to: a cut link
    /// needs the two hosts of the cut to be connected to each other.
    pub zid: String,
    pub peers: Vec<String>,
    /// The endpoints it was told to listen on.
    pub listen: Vec<String>,
    /// The run it is busy with, if any.
    pub busy_with: Option<String>,
}

/// Where a slice is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Assigned,
    Ready,
    Running,
    Done,
    Stopped,
    Failed,
}

pub use crate::summary::LinkLatency;

/// A host's progress and state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostStatus {
    pub run: String,
    pub host: String,
    pub phase: Phase,
    /// The slowest and fastest robot's last completed step.
    pub step_min: u64,
    pub step_max: u64,
    /// Robots of the slice that were lost (crashed, killed, hung).
    pub lost: Vec<usize>,
    pub error: Option<String>,
    /// Each cut's per-step waits so far (as the recording's `links`).
    pub links: Vec<LinkLatency>,
}

/// A slice's recording, returned at the end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SliceRecording {
    pub run: String,
    pub slice: Slice,
    /// The recorded steps (from the frame asked for on), and per step the slice's
    /// positions (frame-major, then robot).
    pub steps: Vec<u64>,
    pub positions: Vec<[f64; 3]>,
    /// Each robot's position and velocity at its last step.
    pub final_position: Vec<[f64; 3]>,
    pub final_velocity: Vec<[f64; 3]>,
    /// Each robot's accounting (error windows, effort), as its robot wrote it.
    pub metrics: Vec<WireMetrics>,
    /// Seconds from the host's release of step 0 to its slice's last step.
    pub wall_secs: f64,
    pub startup_secs: f64,
    /// One per cut of the slice (none for a slice without a cut), in the slice's order of
    /// relays: the left cut first.
    pub links: Vec<LinkLatency>,
    /// What the slice's supervisor saw of faults: its lost robots, detections, the
    /// signals it sent, its robots' counters.
    pub faults: crate::faults::FaultInfo,
}

/// One window's accumulator of `wavechain_agent::metrics::ErrorAcc`, on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WireAcc {
    pub max_sq: f64,
    pub sum_sq: f64,
    pub count: u64,
}

/// `wavechain_agent::metrics::AgentMetrics` on the wire (the robot crate has no serde).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WireMetrics {
    pub at_arrival: f64,
    pub windows: [WireAcc; 3],
    pub accel_max: f64,
    pub last_step: u64,
}

impl From<&AgentMetrics> for WireMetrics {
    fn from(m: &AgentMetrics) -> WireMetrics {
        WireMetrics {
            at_arrival: m.at_arrival,
            windows: m.windows.map(|w| WireAcc { max_sq: w.max_sq, sum_sq: w.sum_sq, count: w.count }),
            accel_max: m.accel_max,
            last_step: m.last_step,
        }
    }
}

impl From<&WireMetrics> for AgentMetrics {
    fn from(m: &WireMetrics) -> AgentMetrics {
        AgentMetrics {
            at_arrival: m.at_arrival,
            windows: m.windows.map(|w| ErrorAcc { max_sq: w.max_sq, sum_sq: w.sum_sq, count: w.count }),
            accel_max: m.accel_max,
            last_step: m.last_step,
        }
    }
}

/// The longest f64 serde_json writes (`-2.2250738585072014e-308`): the worst case the
/// limits below are sized from.
pub const MAX_F64_CHARS: usize = 24;

/// The most bytes a request may have. The largest legitimate one is an assignment of the
/// largest chain ([`wavechain_config::AGENTS_RANGE`]: 100 000 robots) that starts from a
/// state file (each robot's position and velocity, at most 2 x 77 bytes in JSON: 15.4 MB)
/// or a hand-over of it (the same), plus the points of its curves; the test
/// `the_largest_legitimate_messages_fit_their_limits` measures one (15.4 MB). Points beyond what
/// fits are refused by the orchestrator before anything is sent, naming this limit.
pub const MAX_REQUEST_BYTES: usize = 64 << 20;

/// The most bytes a reply may have. The largest legitimate one is a recording page of a
/// slice of the largest chain: per robot its final state and accounting and fault
/// counters and detection (under 1 kB in JSON), plus at most [`RECORDING_PAGE_SAMPLES`]
/// recorded positions (77 bytes each); measured by the same test: 124.1 MB, every number
/// at its longest.
pub const MAX_REPLY_BYTES: usize = 128 << 20;

/// Recorded positions (frames x robots) one `Collect` reply carries at most: a host
/// answers with at most [`recording_page_frames`] frames, the orchestrator asks again
/// from the next frame until a page comes back short.
pub const RECORDING_PAGE_SAMPLES: usize = 400_000;

/// Frames of a slice of `robots` robots in one recording page (at least one).
pub fn recording_page_frames(robots: usize) -> usize {
    (RECORDING_PAGE_SAMPLES / robots.max(1)).max(1)
}

/// A message kind with its own size limit.
pub trait Bounded {
    /// The kind, as the limit's error names it.
    const KIND: &'static str;
    /// [`MAX_REQUEST_BYTES`] or [`MAX_REPLY_BYTES`].
    const MAX_BYTES: usize;
}

impl Bounded for Request {
    const KIND: &'static str = "request";
    const MAX_BYTES: usize = MAX_REQUEST_BYTES;
}

impl Bounded for Reply {
    const KIND: &'static str = "reply";
    const MAX_BYTES: usize = MAX_REPLY_BYTES;
}

/// A message as bytes on the wire.
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    // Serializing these plain types to a Vec cannot fail (no maps with non-string keys).
    serde_json::to_vec(message).unwrap_or_else(|e| format!("{{\"unserializable\":\"{e}\"}}").into_bytes())
}

/// A message's bytes, refused (naming the limit) if they are more than its kind may be:
/// the sending side's check, so that a message a peer would refuse is never sent.
pub fn encode_bounded<T: Serialize + Bounded>(message: &T, to: &str) -> Result<Vec<u8>, HostError> {
    let bytes = encode(message);
    check_size::<T>(bytes.len(), to)?;
    Ok(bytes)
}

/// Whether `len` bytes may be a message of kind `T`; `peer` names the other side.
pub fn check_size<T: Bounded>(len: usize, peer: &str) -> Result<(), HostError> {
    if len > T::MAX_BYTES {
        return Err(HostError::TooLarge { host: peer.to_string(), kind: T::KIND, bytes: len, limit: T::MAX_BYTES });
    }
    Ok(())
}

/// A message from the wire; `from` names the sender for the error. Its length is
/// checked before a byte is parsed.
pub fn decode<T: DeserializeOwned + Bounded>(bytes: &[u8], from: &str) -> Result<T, HostError> {
    check_size::<T>(bytes.len(), from)?;
    serde_json::from_slice(bytes).map_err(|e| HostError::Malformed { host: from.to_string(), reason: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(overrides: &[(&str, &str)]) -> Setup {
        let src = wavechain_config::Source {
            preset: Some("knot".into()),
            file: None,
            overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
        };
        Setup::new(wavechain_config::load(&src).expect("scenario")).expect("plan")
    }

    #[test]
    fn slices_must_tile_the_chain() {
        let ok = slices_of_sizes(&[3, 4, 3]);
        assert_eq!(ok, vec![Slice { first: 0, last: 2 }, Slice { first: 3, last: 6 }, Slice { first: 7, last: 9 }]);
        check_slices(&ok, 10).expect("tiles");
        let e = check_slices(&ok, 11).expect_err("short");
        assert!(e.contains("10..=10"), "{e}");
        let e = check_slices(&ok, 9).expect_err("long");
        assert!(e.contains("reach robot 9"), "{e}");
        let overlap = [Slice { first: 0, last: 5 }, Slice { first: 5, last: 9 }];
        assert!(check_slices(&overlap, 10).expect_err("overlap").contains("overlaps"));
        let gap = [Slice { first: 0, last: 3 }, Slice { first: 5, last: 9 }];
        assert!(check_slices(&gap, 10).expect_err("gap").contains("4..=4"));
        let empty = slices_of_sizes(&[5, 0, 5]);
        assert!(check_slices(&empty, 10).expect_err("empty").contains("empty"));
    }

    #[test]
    fn weights_split_proportionally() {
        let s = split_by_weight(100, &[1.0, 1.0]).expect("split");
        assert_eq!(s.iter().map(Slice::len).collect::<Vec<_>>(), vec![50, 50]);
        let s = split_by_weight(10, &[1.0, 1.0, 1.0]).expect("split");
        assert_eq!(s.iter().map(Slice::len).collect::<Vec<_>>(), vec![4, 3, 3]);
        check_slices(&s, 10).expect("tiles");
        let s = split_by_weight(3, &[100.0, 1.0, 1.0]).expect("split");
        assert_eq!(s.iter().map(Slice::len).collect::<Vec<_>>(), vec![1, 1, 1]);
        for n in 3..60 {
            for w in [[1.0, 2.0, 3.0], [0.1, 5.0, 0.1], [7.0, 7.0, 1.0]] {
                check_slices(&split_by_weight(n, &w).expect("split"), n).expect("tiles");
            }
        }
        assert!(split_by_weight(2, &[1.0, 1.0, 1.0]).is_err());
        assert!(split_by_weight(10, &[1.0, -1.0]).is_err());
        assert!(split_by_weight(10, &[]).is_err());
    }

    #[test]
    fn messages_round_trip_with_exact_floats() {
        let rec = SliceRecording {
            run: "r".into(),
            slice: Slice { first: 3, last: 4 },
            steps: vec![0, 7],
            positions: vec![[0.1 + 0.2, 1.0 / 3.0, -2.5e-308], [f64::MAX, f64::MIN_POSITIVE, std::f64::consts::PI]],
            final_position: vec![[1e-300, 2.0, 3.0]],
            final_velocity: vec![[0.0, -0.0, 5.551115123125783e-17]],
            metrics: vec![],
            wall_secs: 1.5,
            startup_secs: 0.25,
            links: vec![],
            faults: Default::default(),
        };
        let back: Reply = decode(&encode(&Reply::Recording(Box::new(rec.clone()))), "test").expect("decode");
        let Reply::Recording(b) = back else { panic!("wrong variant") };
        for (x, y) in rec.positions.iter().flatten().zip(b.positions.iter().flatten()) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert_eq!(b.final_velocity[0][1].to_bits(), (-0.0f64).to_bits());
        let e = decode::<Request>(b"{\"request\":\"fly\"}", "h1").expect_err("unknown request").to_string();
        assert!(e.contains("h1"), "{e}");
    }

    /// The longest f64 in JSON, as [`MAX_F64_CHARS`] says.
    const WORST: f64 = -2.2250738585072014e-308;

    /// The largest legitimate recording page: a slice of the largest chain, every robot
    /// lost and detected, every counter at its widest, a full page of frames.
    fn largest_recording() -> SliceRecording {
        use crate::faults::{Detection, FaultInfo, RobotCounters};
        let n = wavechain_config::AGENTS_RANGE.1;
        let frames = recording_page_frames(n);
        let acc = WireAcc { max_sq: WORST, sum_sq: WORST, count: u64::MAX };
        SliceRecording {
            run: "r".repeat(128),
            slice: Slice { first: 0, last: n - 1 },
            steps: vec![u64::MAX; frames],
            positions: vec![[WORST; 3]; frames * n],
            final_position: vec![[WORST; 3]; n],
            final_velocity: vec![[WORST; 3]; n],
            metrics: vec![
                WireMetrics { at_arrival: WORST, windows: [acc; 3], accel_max: WORST, last_step: u64::MAX };
                n
            ],
            wall_secs: WORST,
            startup_secs: WORST,
            links: vec![
                LinkLatency {
                    from: usize::MAX,
                    to: usize::MAX,
                    samples: u64::MAX,
                    median_us: WORST,
                    p99_us: WORST,
                    max_us: WORST,
                    mean_us: WORST
                };
                2
            ],
            faults: FaultInfo {
                lost: (0..n).map(|j| j + usize::MAX / 2).collect(),
                chaos: vec![],
                detections: (0..n)
                    .map(|j| Detection {
                        agent: j + usize::MAX / 2,
                        pid: u32::MAX,
                        how: "hung (no progress for 10000000.0 s)".into(),
                        last_published_step: Some(u64::MAX),
                        detected_at_secs: WORST,
                        latency_secs: WORST,
                    })
                    .collect(),
                counters: Default::default(),
                per_robot: (0..n)
                    .map(|j| RobotCounters {
                        agent: j + usize::MAX / 2,
                        dropped: u64::MAX,
                        rejected: u64::MAX,
                        stale: u64::MAX,
                    })
                    .collect(),
            },
        }
    }

    #[test]
    fn the_largest_legitimate_messages_fit_their_limits() {
        let n = wavechain_config::AGENTS_RANGE.1;
        assert_eq!(format!("{WORST:?}").len(), MAX_F64_CHARS);
        assert_eq!(String::from_utf8(encode(&WORST)).map(|s| s.len()), Ok(MAX_F64_CHARS));
        let reply = encode(&Reply::Recording(Box::new(largest_recording())));
        eprintln!("largest recording page: {} bytes, limit {MAX_REPLY_BYTES}", reply.len());
        assert!(reply.len() <= MAX_REPLY_BYTES, "{} bytes", reply.len());
        check_size::<Reply>(reply.len(), "h").expect("fits");
        let handover = Request::Handover(Box::new(Handover {
            run: "r".repeat(128),
            leg: usize::MAX,
            step: u64::MAX,
            positions: vec![[WORST; 3]; n],
            velocities: vec![[WORST; 3]; n],
            replay_fingerprint: "f".repeat(16),
        }));
        let bytes = encode_bounded(&handover, "h").expect("a hand-over of the largest chain fits");
        eprintln!("largest hand-over: {} bytes, limit {MAX_REQUEST_BYTES}", bytes.len());
        // One byte over is refused, naming the kind and the limit.
        let e = check_size::<Request>(MAX_REQUEST_BYTES + 1, "h1").expect_err("over").to_string();
        assert!(e.contains("h1") && e.contains("request") && e.contains(&MAX_REQUEST_BYTES.to_string()), "{e}");
        let e = decode::<Reply>(&vec![b' '; MAX_REPLY_BYTES + 1], "h2").expect_err("over").to_string();
        assert!(e.contains(&MAX_REPLY_BYTES.to_string()), "{e}");
    }

    #[test]
    fn a_handover_crosses_with_exact_floats_and_its_replay_fingerprint_sees_every_bit() {
        let h = Handover {
            run: "r".into(),
            leg: 1,
            step: 70,
            positions: vec![[0.1 + 0.2, -0.0, 1e-310], [f64::MAX, 1.0 / 3.0, -2.5]],
            velocities: vec![[5.551115123125783e-17, 0.0, -1e300], [1.0, 2.0, 3.0]],
            replay_fingerprint: "0123456789abcdef".into(),
        };
        let back: Request = decode(&encode(&Request::Handover(Box::new(h.clone()))), "test").expect("decode");
        let Request::Handover(b) = back else { panic!("wrong variant") };
        let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&b.positions), bits(&h.positions));
        assert_eq!(bits(&b.velocities), bits(&h.velocities));
        assert_eq!(*b, h);

        let here = setup(&[("agents", "12")]);
        let replay = [wavechain_leader::End::Left, wavechain_leader::End::Right]
            .map(|end| here.replay(&here.plan, 0, end, 3..=here.steps));
        let fp = replay_fingerprint(&replay);
        assert_eq!(fp, replay_fingerprint(&replay), "the same entries, the same fingerprint");
        let mut other = replay.clone();
        other[1][5].velocity[2] = f64::from_bits(other[1][5].velocity[2].to_bits() ^ 1);
        assert_ne!(fp, replay_fingerprint(&other), "one bit of one entry");
        let mut shorter = replay.clone();
        shorter[0].pop();
        assert_ne!(fp, replay_fingerprint(&shorter));
    }

    #[test]
    fn a_host_planning_from_the_json_scenario_gets_the_same_fingerprint() {
        let here = setup(&[("agents", "40"), ("method", "two-sided")]);
        let json = serde_json::to_value(&here.scenario).expect("to json");
        let wire = encode(&json);
        let scenario: wavechain_config::Scenario = serde_json::from_slice(&wire).expect("from json");
        let there = Setup::new(scenario).expect("plan");
        assert_eq!(plan_fingerprint(&here), plan_fingerprint(&there));
        // Any change of the plan's inputs changes it.
        assert_ne!(plan_fingerprint(&here), plan_fingerprint(&setup(&[("agents", "40")])));
        assert_ne!(plan_fingerprint(&here), plan_fingerprint(&setup(&[("agents", "41"), ("method", "two-sided")])));
        assert_ne!(
            plan_fingerprint(&here),
            plan_fingerprint(&setup(&[
                ("agents", "40"),
                ("method", "two-sided"),
                ("target.phases", "[0.7, 0.2, 0.01]")
            ]))
        );
        assert!(build_fingerprint().contains(&format!("{:016x}", wavechain_agent::protocol::LAYOUT_VERSION)));
    }
}
