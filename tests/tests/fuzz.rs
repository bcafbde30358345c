//! Bounded fuzzing of every decoder of bytes from another process or machine: the host
//! protocol's requests and replies (and the checks of an assignment a host runs before
//! it would start a robot), a cut's link messages and 72-byte states, a robot's wire
//! validation of a neighbour's `AgentState`, the run board's header, the chain state file
//! and scenario TOML. Inputs are random bytes and real encoded messages with bytes
//! flipped, set, inserted (JSON and TOML tokens among them), deleted or cut off, so the
//! fuzzer gets past the first check. The property: no panic, and either a clear error or
//! a value that encodes back to an equal value.
//!
//! Each test runs `WAVECHAIN_FUZZ_CASES` cases (a few hundred by default: all of them
//! together well under a minute in a debug build); `WAVECHAIN_FUZZ_CASES=100000` is the
//! long run (docs/testing.md).

use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

use wavechain::hosts::daemon::admissible;
use wavechain::hosts::files::{detach, Files};
use wavechain::hosts::link::{decode_state, encode_state, LinkMsg, STATE_BYTES};
use wavechain::hosts::protocol::{
    build_fingerprint, decode, encode, ErrorKind, Handover, HostHello, HostStatus, Phase, Reply, Request,
    SliceRecording, SliceStates, WireAcc, WireMetrics,
};
use wavechain::hosts::protocol::{Assignment, Slice};
use wavechain_agent::board::{Board, BoardInit, FeedbackInit, Header, Slot};
use wavechain_agent::integrate::Kinematics;
use wavechain_agent::message::{flags, AgentState, Reject};
use wavechain_agent::metrics::Windows;
use wavechain_config::{ChainState, InitialSpec, TargetSpec};

/// Cases per test: `WAVECHAIN_FUZZ_CASES`, or `default`.
fn config(default: u32) -> ProptestConfig {
    let cases = match std::env::var("WAVECHAIN_FUZZ_CASES") {
        Ok(v) => v.parse().unwrap_or_else(|_| panic!("WAVECHAIN_FUZZ_CASES={v} is not a number of cases")),
        Err(_) => default,
    };
    ProptestConfig { cases, failure_persistence: None, ..ProptestConfig::default() }
}

/// One change to a valid message.
#[derive(Debug, Clone)]
enum Edit {
    Flip(usize, u8),
    Set(usize, u8),
    Insert(usize, Vec<u8>),
    Delete(usize, usize),
    Truncate(usize),
}

/// Tokens of JSON and TOML that take a parser somewhere a random byte rarely does.
const TOKENS: &[&[u8]] = &[
    b"\"",
    b"{",
    b"}",
    b"[",
    b"]",
    b",",
    b":",
    b"-",
    b"0",
    b"9",
    b".5",
    b"e",
    b"1e999",
    b"-1",
    b"null",
    b"true",
    b"\"\"",
    b"18446744073709551616",
    b"\\u0000",
    b"\\ud800",
    b"nan",
    b"inf",
    b"=",
    b"\n",
    b"[[",
    b"]]",
    b"#",
    b"\xff",
    b"\"kind\"",
    b"\"request\"",
    b"\"reply\"",
    b"agents = ",
    b"[target]\n",
    b"1e308",
    b"4294967296",
];

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(p, b)| Edit::Flip(p, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Set(p, b)),
        (any::<usize>(), prop::sample::select(TOKENS)).prop_map(|(p, t)| Edit::Insert(p, t.to_vec())),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..8)).prop_map(|(p, b)| Edit::Insert(p, b)),
        (any::<usize>(), 1usize..16).prop_map(|(p, n)| Edit::Delete(p, n)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

/// `seed` with `edits` applied, each at a position within the first `within` bytes.
fn apply(seed: &[u8], edits: &[Edit], within: usize) -> Vec<u8> {
    let mut b = seed.to_vec();
    for e in edits {
        let at = |p: usize, len: usize| p % (len.min(within) + 1);
        match e {
            Edit::Flip(p, bit) if !b.is_empty() => {
                let i = at(*p, b.len() - 1);
                b[i] ^= 1 << bit;
            }
            Edit::Set(p, v) if !b.is_empty() => {
                let i = at(*p, b.len() - 1);
                b[i] = *v;
            }
            Edit::Insert(p, bytes) => {
                let i = at(*p, b.len());
                b.splice(i..i, bytes.iter().copied());
            }
            Edit::Delete(p, n) if !b.is_empty() => {
                let i = at(*p, b.len() - 1);
                b.drain(i..(i + n).min(b.len()));
            }
            Edit::Truncate(p) => {
                let i = at(*p, b.len());
                b.truncate(i);
            }
            _ => {}
        }
    }
    b
}

/// Random bytes (up to `max_random`), or a seed with 1 to 8 edits in its first `within` bytes.
fn inputs(seeds: Vec<Vec<u8>>, max_random: usize, within: usize) -> impl Strategy<Value = Vec<u8>> {
    assert!(!seeds.is_empty());
    let n = seeds.len();
    prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..max_random),
        1 => (0..n).prop_map({
            let seeds = seeds.clone();
            move |i| seeds[i].clone()
        }),
        6 => (0..n, prop::collection::vec(edit(), 1..8)).prop_map(move |(i, e)| apply(&seeds[i], &e, within)),
    ]
}

fn fail(m: String) -> TestCaseError {
    TestCaseError::fail(m)
}

// ---------------------------------------------------------------------------------------
// The host protocol.

/// A real assignment: a chain of 12 whose target is a points curve and whose start is a
/// chain state, both as the orchestrator sends them (values, no paths).
fn assignment() -> Assignment {
    let mut s = wavechain_tests::preset("line", &[("agents", "12")]);
    let points: Vec<[f64; 3]> = (0..40).map(|i| [i as f64 / 39.0, (i as f64 * 0.3).sin(), 0.0]).collect();
    s.target = TargetSpec::Points { file: "shape.csv".into(), closed: false, points };
    s.initial = InitialSpec::State {
        file: "final_state.bin".into(),
        state: ChainState {
            step: 10,
            t_secs: 0.5,
            positions: (0..12).map(|j| [j as f64 * 0.1, 0.2, 0.0]).collect(),
            velocities: vec![[0.01, -0.02, 0.0]; 12],
        },
    };
    let (wire, files) = detach(&s);
    Assignment {
        run: "fuzz-run".into(),
        build: build_fingerprint(),
        scenario: serde_json::to_value(&wire).unwrap_or_else(|e| panic!("{e}")),
        files,
        plan_fingerprint: "0123456789abcdef".into(),
        slice: Slice { first: 0, last: 5 },
        left_host: None,
        right_host: Some("h2".into()),
    }
}

fn request_seeds() -> Vec<Vec<u8>> {
    let run = || "r1".to_string();
    [
        Request::Hello { build: build_fingerprint(), protocol: 9 },
        Request::Assign(Box::new(assignment())),
        Request::Release { run: run() },
        Request::Budget { run: run(), to_step: 70 },
        Request::Pacing { run: run(), real_time_factor: 0.5 },
        Request::States { run: run(), step: 3 },
        Request::Handover(Box::new(Handover {
            run: run(),
            leg: 1,
            step: 70,
            positions: vec![[0.1, -0.0, 1e-310]; 4],
            velocities: vec![[1.0, 2.0, 3.0]; 4],
            replay_fingerprint: "0123456789abcdef".into(),
        })),
        Request::Status { run: run() },
        Request::Collect { run: run(), from_frame: 5 },
        Request::Lost { run: run(), first: 3, last: 5 },
        Request::Stop { run: run() },
    ]
    .iter()
    .map(encode)
    .collect()
}

fn reply_seeds() -> Vec<Vec<u8>> {
    let acc = WireAcc { max_sq: 0.25, sum_sq: 1.5, count: 7 };
    let metrics = WireMetrics { at_arrival: 0.1, windows: [acc; 3], accel_max: 2.0, last_step: 99 };
    let link = wavechain::hosts::protocol::LinkLatency {
        from: 5,
        to: 6,
        samples: 100,
        median_us: 10.0,
        p99_us: 20.0,
        max_us: 30.0,
        mean_us: 12.0,
    };
    let faults = wavechain::faults::FaultInfo { lost: vec![4], ..Default::default() };
    [
        Reply::Hello(HostHello {
            name: "h1".into(),
            build: build_fingerprint(),
            protocol: 9,
            zid: "abc".into(),
            peers: vec!["def".into()],
            listen: vec!["tcp/127.0.0.1:7447".into()],
            busy_with: None,
        }),
        Reply::Ready { run: "r1".into(), plan_fingerprint: "0123456789abcdef".into(), startup_secs: 0.25 },
        Reply::Ok,
        Reply::Status(HostStatus {
            run: "r1".into(),
            host: "h1".into(),
            phase: Phase::Running,
            step_min: 3,
            step_max: 4,
            lost: vec![2],
            error: Some("x".into()),
            links: vec![link],
        }),
        Reply::Recording(Box::new(SliceRecording {
            run: "r1".into(),
            slice: Slice { first: 3, last: 4 },
            steps: vec![0, 7],
            positions: vec![[0.1 + 0.2, 1.0 / 3.0, -2.5e-308]; 4],
            final_position: vec![[1.0, 2.0, 3.0]; 2],
            final_velocity: vec![[0.0, -0.0, 5e-17]; 2],
            metrics: vec![metrics; 2],
            wall_secs: 1.5,
            startup_secs: 0.25,
            links: vec![link],
            faults,
        })),
        Reply::States(Box::new(SliceStates {
            run: "r1".into(),
            slice: Slice { first: 0, last: 1 },
            step: 3,
            positions: vec![[1.0; 3]; 2],
            velocities: vec![[2.0; 3]; 2],
        })),
        Reply::Error { kind: ErrorKind::BadScenario, message: "no".into() },
    ]
    .iter()
    .map(encode)
    .collect()
}

/// The seed assignment passes every check that needs no plan (so mutations of it reach
/// each of them), and its file values are what a host plans from.
#[test]
fn the_seed_assignment_is_admissible() {
    let a = assignment();
    let s = admissible(&a, &build_fingerprint(), "h1", 64).unwrap_or_else(|r| panic!("{r:?}"));
    assert!(matches!(&s.target, TargetSpec::Points { points, .. } if points.len() == 40));
    // The same assignment naming a path instead is refused, naming the key.
    let mut named = a.clone();
    named.files = Files::default();
    if let Some(t) = named.scenario.get_mut("target") {
        t["file"] = serde_json::Value::String("/etc/hostname".into());
    }
    match admissible(&named, &build_fingerprint(), "h1", 64) {
        Err(Reply::Error { kind: ErrorKind::BadScenario, message }) => {
            assert!(message.contains("target.file = /etc/hostname"), "{message}")
        }
        other => panic!("a path was not refused: {other:?}"),
    }
}

proptest! {
    #![proptest_config(config(1024))]

    /// A request: refused with the sender named, or a request that encodes back to
    /// itself; an assignment gets an answer from the host's checks, never a panic.
    #[test]
    fn host_requests(bytes in inputs(request_seeds(), 512, usize::MAX)) {
        match decode::<Request>(&bytes, "fuzzer") {
            Ok(r) => {
                let again = decode::<Request>(&encode(&r), "fuzzer").map_err(|e| fail(e.to_string()))?;
                prop_assert_eq!(&again, &r);
                if let Request::Assign(a) = &r {
                    match admissible(a, &build_fingerprint(), "h1", 64) {
                        Ok(s) => prop_assert!(s.agents >= 3),
                        Err(Reply::Error { message, .. }) => prop_assert!(!message.is_empty()),
                        Err(other) => return Err(fail(format!("not a refusal: {other:?}"))),
                    }
                }
            }
            Err(e) => prop_assert!(e.to_string().contains("fuzzer"), "{}", e),
        }
    }

    /// A reply: refused with the host named, or a reply that encodes back to itself.
    #[test]
    fn host_replies(bytes in inputs(reply_seeds(), 512, usize::MAX)) {
        match decode::<Reply>(&bytes, "h7") {
            Ok(r) => {
                let again = decode::<Reply>(&encode(&r), "h7").map_err(|e| fail(e.to_string()))?;
                prop_assert_eq!(&again, &r);
            }
            Err(e) => prop_assert!(e.to_string().contains("h7"), "{}", e),
        }
    }

    /// A cut's message: refused, or exactly the bytes it encodes to (a state is any 72
    /// bytes; a notice has no spare bits).
    #[test]
    fn link_messages(bytes in inputs(link_seeds(), 100, usize::MAX)) {
        match LinkMsg::decode(&bytes) {
            Ok(m) => prop_assert_eq!(&m.encode(), &bytes),
            Err(e) => prop_assert!(!e.is_empty()),
        }
        match decode_state(&bytes) {
            Ok(s) => {
                prop_assert_eq!(bytes.len(), STATE_BYTES);
                prop_assert_eq!(&encode_state(&s).to_vec(), &bytes);
            }
            Err(e) => prop_assert!(e.contains("bytes")),
        }
    }

    /// A neighbour's state as a robot checks it (`AgentState::validate` in the gather
    /// step, then the kernel's `usable`): accepted exactly when it is of the run, from the
    /// neighbour, of an expected step, finite, plausible and not flagged corrupt.
    #[test]
    fn robot_wire_validation(bytes in sample_bytes()) {
        let s = decode_state(&bytes).map_err(fail)?;
        let (run, agent, k) = (7u64, 3u32, 10u64);
        let verdict = s.validate(run, agent, k..=k + 1);
        let finite = s.position.iter().chain(&s.velocity).all(|v| v.is_finite());
        let expected = if s.run_id != run {
            Err(Reject::WrongRun)
        } else if s.agent != agent {
            Err(Reject::WrongAgent)
        } else if !(k..=k + 1).contains(&s.step) {
            Err(Reject::WrongStep)
        } else if !finite || s.flags & flags::CORRUPT != 0 {
            Err(Reject::NonFinite)
        } else {
            Ok(())
        };
        prop_assert_eq!(verdict, expected);
        let usable = wavechain_agent::robot::usable(&s);
        if usable {
            prop_assert!(finite && s.flags & flags::CORRUPT == 0);
        }
    }

    /// A run board: refused with a clear error, or one whose every accessor stays inside
    /// the mapping.
    #[test]
    fn run_board_open(bytes in inputs(vec![board_bytes()], 64, board_header_and_slots())) {
        let path = scratch_board();
        std::fs::write(&path, &bytes).map_err(|e| fail(e.to_string()))?;
        let opened = Board::open(&path);
        let _ = std::fs::remove_file(&path);
        match opened {
            Ok(b) => {
                let h = b.header();
                for j in 0..b.n_agents() {
                    let _ = (b.slot(j), b.faults_of(j), b.state(j), b.metrics(j), b.records(j));
                }
                for side in 0..2 {
                    for step in 0..=h.steps {
                        let _ = b.replay(side, step);
                    }
                }
            }
            Err(e) => prop_assert!(e.to_string().contains("run board"), "{}", e),
        }
    }

    /// A chain state file: refused saying what is wrong, or a state that encodes back to
    /// the same bytes.
    #[test]
    fn chain_state_file(bytes in inputs(vec![state_bytes(3), state_bytes(17)], 256, usize::MAX)) {
        match wavechain_config::decode_state(&bytes) {
            Ok(s) => {
                let again = wavechain_config::encode_state(&s).map_err(fail)?;
                prop_assert_eq!(&again, &bytes);
            }
            Err(e) => prop_assert!(!e.is_empty()),
        }
    }

    /// Scenario TOML: a scenario, or problems that each name where they are.
    #[test]
    fn scenario_toml(bytes in inputs(preset_seeds(), 256, usize::MAX)) {
        let text = String::from_utf8_lossy(&bytes);
        match wavechain_config::from_toml_str(&text, "fuzz.toml") {
            Ok(s) => prop_assert!(s.validate().is_empty()),
            Err(e) => {
                prop_assert!(!e.problems.is_empty());
                for p in &e.problems {
                    prop_assert!(!p.message.is_empty() && !p.origin.is_empty(), "{:?}", p);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Seeds of the byte-level decoders.

fn good_state() -> AgentState {
    AgentState::new(7, 3, 10, [1.0, 2.0, 3.0], [0.0, -1.0, 0.5])
}

fn link_seeds() -> Vec<Vec<u8>> {
    [
        LinkMsg::State(good_state()),
        LinkMsg::Lost { agent: 7, after: 151, bridge_to: Some(8) },
        LinkMsg::Lost { agent: 7, after: 151, bridge_to: None },
        LinkMsg::Bridged { agent: 1999, at: 3 },
        LinkMsg::Alive { agent: 12 },
    ]
    .iter()
    .map(LinkMsg::encode)
    .collect()
}

fn state_bytes(n: usize) -> Vec<u8> {
    let s = ChainState {
        step: 40,
        t_secs: 2.0,
        positions: (0..n).map(|j| [j as f64, 0.5, -0.25]).collect(),
        velocities: vec![[0.1, 0.0, 1e-300]; n],
    };
    wavechain_config::encode_state(&s).unwrap_or_else(|e| panic!("{e}"))
}

fn preset_seeds() -> Vec<Vec<u8>> {
    wavechain_config::preset_names()
        .iter()
        .filter_map(|n| wavechain_config::preset_toml(n))
        .map(|t| t.as_bytes().to_vec())
        .collect()
}

/// This process's scratch board file (one per process: the cases run one after another),
/// removed once mapped.
fn scratch_board() -> std::path::PathBuf {
    std::env::temp_dir().join(format!("wc-fuzz-{}.board", std::process::id()))
}

/// 72 bytes: random, or a valid state with bits flipped and bytes set (so that some pass
/// every check and each check is reached).
fn sample_bytes() -> impl Strategy<Value = Vec<u8>> {
    let seed = encode_state(&good_state()).to_vec();
    let flip_or_set = prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(p, b)| Edit::Flip(p, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Set(p, b)),
    ];
    prop_oneof![
        prop::collection::vec(any::<u8>(), STATE_BYTES..=STATE_BYTES),
        prop::collection::vec(flip_or_set, 0..3).prop_map(move |e| apply(&seed, &e, usize::MAX)),
    ]
}

/// The header and the slots of the seed board: where its checks read (the rest is
/// records and replay entries, read only through them).
fn board_header_and_slots() -> usize {
    std::mem::size_of::<Header>() + 3 * std::mem::size_of::<Slot>()
}

/// A real board of 3 robots, 3 steps, 4 frames, as bytes.
fn board_bytes() -> Vec<u8> {
    let path = scratch_board();
    let start = vec![Kinematics::default(); 3];
    let f = vec![[0.0; 3]; 3];
    let replay = vec![Kinematics::default(); 4];
    let init = BoardInit {
        run_id: 1,
        steps: 3,
        record_stride: 1,
        frames: 4,
        dt_secs: 0.1,
        gain: 1.0,
        windows: Windows::new(0.2, 2.0, 0.1),
        wait_slice_ms: 10,
        start: &start,
        forcing: &f,
        targets: &f,
        replay: [&replay, &replay],
        faults: &[],
        on_neighbor_loss: wavechain_agent::board::loss::ABORT,
        paced_ns_per_step: 0,
        feedback: FeedbackInit::default(),
        legs: &[],
        bridge_forcing: &[],
        law_id: wavechain_agent::law::LawSpec::reference().id(),
    };
    let board = Board::create(&path, &init).unwrap_or_else(|e| panic!("{e}"));
    drop(board);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
    let _ = std::fs::remove_file(&path);
    bytes
}
