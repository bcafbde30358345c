//! The robot process, followers (`wavechain-agent`) and leaders (`wavechain-leader`): a
//! thin IO layer around the kernel ([`crate::robot::Robot`]), which does every step's
//! arithmetic. Dataflow lockstep over the transport: robot j publishes its state at step
//! k, waits until it holds both neighbours' step-k states, and only then computes step
//! k+1. No global barrier: neighbours are at most one step apart, and the result is the
//! in-process simulator's, bit for bit, whatever the OS schedules.
//!
//! The parts, each in its own module: [`args`] (the spawn line), [`io`] (the board slot,
//! the port, bounded waits with the stop and parent checks), [`budget`] (the step budget
//! the orchestrator grants), [`wake`] (the wait-mask protocol that wakes a neighbour only
//! when its step is complete), [`gather`] (receiving, validating and holding neighbour
//! samples, the loss policy), [`bridge`] (the handshake that links over a lost robot),
//! [`paced`] (wall-clock mode), [`template`] (the binary as the template that forks a
//! launch's robots). Every wait is bounded; every received sample is
//! validated; rejects are counted, never used.

pub mod args;
mod bridge;
mod budget;
mod gather;
mod io;
mod paced;
pub mod template;
mod wake;

use std::sync::atomic::Ordering;
use std::time::Duration;

pub use args::RobotArgs;
pub use wake::wake_after_publish;

use crate::board::{status, Board, BoardError};
use crate::robot::{Robot, RobotParams, Role, LEFT, RIGHT};
use crate::transport::TransportError;
use gather::Links;
use io::Io;

#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error(transparent)]
    Board(#[from] BoardError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("robot index {index} is outside the chain of {n} robots")]
    BadIndex { index: usize, n: usize },
    #[error("the orchestrator (pid {0}) is gone")]
    Orphaned(u64),
    #[error("law `{spec}`: {why}")]
    Law { spec: String, why: String },
}

/// How a robot's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotEnd {
    Done,
    Stopped,
}

/// Run robot `args.index` to the end of the run. Returns how it ended.
pub fn run(args: &RobotArgs) -> Result<RobotEnd, RobotError> {
    // Stop with the orchestrator, whatever kills it, and clean up after it (see
    // `crate::orphan`). Set here rather than between fork and exec so the orchestrator can
    // spawn with posix_spawn; the parent check below closes the window in which the
    // orchestrator could have died before this line.
    crate::orphan::arm();
    let board = Board::open(&args.board)?;
    let parent = board.header().orchestrator_pid;
    let result = crate::orphan::watched(&board, parent, || run_on_board(&board, args));
    crate::orphan::leave_if_orphaned(&board, args.index, parent, &args.domain, &args.board);
    result
}

fn run_on_board(board: &Board, args: &RobotArgs) -> Result<RobotEnd, RobotError> {
    let parent = board.header().orchestrator_pid;
    if !io::parent_is(parent) {
        return Err(RobotError::Orphaned(parent));
    }
    let (n, j) = (board.n_agents(), args.index);
    if j >= n {
        return Err(RobotError::BadIndex { index: j, n });
    }
    // SAFETY: the orchestrator spawns exactly one process per index.
    let me = unsafe { board.writer(j) };
    me.slot().pid.store(u64::from(std::process::id()), Ordering::Relaxed);
    let result = board.check_law(&args.law).map_err(RobotError::from).and_then(|()| {
        let params = params_of(board, j);
        let law = crate::law::registry()
            .build(&args.law, &params.law_context())
            .map_err(|why| RobotError::Law { spec: args.law.to_text(), why })?;
        if let Some(end) = io::wait_for_services(board, &me)? {
            return Ok(end);
        }
        Io::open(board, &me, args).and_then(|mut io| run_loop(&mut io, Robot::with_law(params, law)))
    });
    me.set_status(match &result {
        Ok(RobotEnd::Done) => status::DONE,
        Ok(RobotEnd::Stopped) => status::STOPPED,
        Err(_) => status::FAILED,
    });
    me.slot().peak_rss_kib.store(peak_rss_kib(), Ordering::Relaxed);
    result
}

/// Robot j's kernel parameters, as the orchestrator wrote them on the board.
fn params_of(board: &Board, j: usize) -> RobotParams {
    let (h, slot) = (board.header(), board.slot(j));
    let n = board.n_agents();
    let legs = board.legs_of(j, 0);
    RobotParams {
        run_id: h.run_id,
        index: j,
        n_agents: n,
        dt_secs: h.dt_secs,
        gain: h.gain,
        windows: h.windows,
        start: match Role::of(j, n) {
            Role::Leader { side } => board.replay(side, 0),
            Role::Follower => slot.start,
        },
        legs,
        bridge_forcing: slot.bridge_forcing,
        feedback: crate::feedback::Settings {
            from_step: h.feedback_from_step,
            damping_weight: h.damping_weight,
            absorbing: h.absorbing != 0,
            c_over_h: h.c_over_h,
            absorb_offset: h.absorb_offset,
        },
        faults: board.faults_of(j),
    }
}

/// The step loop: budget, publish, gather, complete, record.
fn run_loop(io: &mut Io, mut robot: Robot) -> Result<RobotEnd, RobotError> {
    let mut links = Links::new(io);
    let (steps, stride, frames) = (io.header().steps, io.header().record_stride.max(1), io.board.frames() as u64);
    io.me.set_status(status::READY);
    for k in 0..=steps {
        if let Some(end) = budget::wait_for(io, k)? {
            return Ok(end);
        }
        if k == 0 {
            io.me.set_status(status::RUNNING);
        }
        // A served run adds legs while the chain runs, each before the budget passes its
        // hand-over step: the budget just read (Acquire) makes a new one visible here.
        let have = robot.n_legs();
        if io.board.n_legs() > have {
            robot.add_legs(io.board.legs_of(io.j, have));
        }
        // A replaying leader reads its plan only now, within the budget: at a re-formation
        // hand-over the orchestrator rewrites the plan while the leaders wait for it.
        let out = robot.outgoing(k, || match robot_side(io) {
            Some(side) => io.board.replay(side, k),
            None => Default::default(),
        });
        io.port.publish_quiet(&out.msg)?;
        io.me.slot().published.store(k + 1, Ordering::Release);
        wake::after_publish(io, &links.neighbour)?;
        if out.crash_after {
            // A real crash at an exact step: no cleanup, no unwinding.
            let _ = rustix::process::kill_process(rustix::process::getpid(), rustix::process::Signal::KILL);
        }
        if let Some(end) = links.gather(io, &mut robot, k, &out.msg)? {
            return Ok(end);
        }
        let state = robot.complete(k, links.content(LEFT, k), links.content(RIGHT, k));
        let frame = (k.is_multiple_of(stride) || k == steps).then(|| if k == steps { frames - 1 } else { k / stride });
        io.me.complete(k, &state, robot.metrics(), frame.map(|f| f as usize));
        io.write_counters(robot.counters());
        links.take(k);
    }
    io.me.write_metrics(robot.metrics());
    io.me.set_status(status::DONE);
    linger(io, &links.neighbour)?;
    Ok(RobotEnd::Done)
}

fn robot_side(io: &Io) -> Option<usize> {
    match Role::of(io.j, io.n) {
        Role::Leader { side } => Some(side),
        Role::Follower => None,
    }
}

/// Stay until both neighbours hold our last state (their own last step needs it):
/// leaving earlier could take the sample away with our publisher.
fn linger(io: &mut Io, neighbour: &[Option<usize>; 2]) -> Result<(), RobotError> {
    let finished = |io: &Io, i: Option<usize>| {
        i.is_none_or(|i| {
            let s = io.board.slot(i);
            s.status.load(Ordering::Acquire) >= status::DONE || s.lost_after.load(Ordering::Acquire) != 0
        })
    };
    while !(finished(io, neighbour[LEFT]) && finished(io, neighbour[RIGHT])) {
        if io.board.stop_requested() || io.wait_uncounted(Duration::from_millis(20))?.is_some() {
            break;
        }
    }
    Ok(())
}

/// Peak resident set of this process image, in KiB: `VmHWM` of /proc/self/status.
/// (Not getrusage: its maxrss carries over the pre-exec memory, which after posix_spawn
/// is the orchestrator's.)
fn peak_rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

/// What a robot binary answers to `--protocol`: the board/wire layout version it reads
/// and the laws it knows, `wavechain-robot layout=<16 hex digits> laws=paper,saturated`.
/// The orchestrator accepts a robot binary of any build whose line shows its own layout
/// version and the run's law ([`protocol_matches`]).
pub fn protocol_line() -> String {
    format!(
        "wavechain-robot layout={:016x} laws={}",
        crate::protocol::LAYOUT_VERSION,
        crate::law::registry().names().join(",")
    )
}

/// Whether a `--protocol` answer speaks this layout version and knows every law in
/// `laws` (the law set of the orchestrator's binary); the error says what differs.
pub fn protocol_matches(answer: &str, need: &[&str]) -> Result<(), String> {
    let mut words = answer.split_whitespace();
    if words.next() != Some("wavechain-robot") {
        return Err(format!("it does not answer `--protocol` as a wavechain robot (said `{}`)", answer.trim()));
    }
    let (mut layout, mut laws) = (None, None);
    for w in words {
        if let Some(v) = w.strip_prefix("layout=") {
            layout = u64::from_str_radix(v, 16).ok();
        } else if let Some(v) = w.strip_prefix("laws=") {
            laws = Some(v.split(',').map(str::to_string).collect::<Vec<_>>());
        }
    }
    let mine = crate::protocol::LAYOUT_VERSION;
    match layout {
        Some(v) if v == mine => {}
        Some(v) => {
            return Err(format!("it reads board/wire layout version {v:016x}, this orchestrator writes {mine:016x}"))
        }
        None => return Err("its `--protocol` answer has no layout version".into()),
    }
    let laws = laws.unwrap_or_default();
    let missing: Vec<&str> = need.iter().copied().filter(|n| !laws.iter().any(|l| l == n)).collect();
    if !missing.is_empty() {
        return Err(format!("its law set differs: it lacks {} (it knows: {})", missing.join(", "), laws.join(", ")));
    }
    Ok(())
}

/// The `main` of a robot process: parse, run, map the outcome to an exit code
/// (0: done or stopped on request; 1: error, reported on stderr; 2: bad arguments).
pub fn main_with_args(kind: &str, args: &[String]) -> i32 {
    match args.first().map(String::as_str) {
        Some("--protocol") => {
            println!("{}", protocol_line());
            return 0;
        }
        // This binary as the robot template (see `template`): it forks the robots, each of
        // which runs the rest of this function.
        Some(template::FLAG) => {
            crate::transport::silence_iceoryx2_logs();
            // The children are followers and leaders alike.
            return template::main(&args[1..], |a| robot_main("robot", a));
        }
        _ => {}
    }
    crate::transport::silence_iceoryx2_logs();
    let parsed = match RobotArgs::parse(args) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{kind}: {e}");
            eprintln!("usage: {kind} --board PATH --index J --domain TAG  (started by `wavechain run`)");
            return 2;
        }
    };
    robot_main(kind, &parsed)
}

/// Run one robot and map how it ended to its exit code.
fn robot_main(kind: &str, args: &RobotArgs) -> i32 {
    match run(args) {
        Ok(_) => 0,
        Err(e) => {
            eprintln!("{kind} {}: {e}", args.index);
            1
        }
    }
}
