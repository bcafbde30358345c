//! The robot process loop, shared by followers (`wavechain-agent`) and leaders
//! (`wavechain-leader`): dataflow lockstep over the transport.
//!
//! Robot j publishes its state at step k, waits until it holds both neighbours' step-k
//! states, and only then computes step k+1. No global barrier: neighbours are at most
//! one step apart, and the result is the in-process simulator's, bit for bit, whatever
//! the OS schedules. Every wait is bounded (a slice, after which the robot re-checks the
//! stop word and its parent, then waits again); the orchestrator alone decides when a
//! stall is a hang. Every received sample is validated; rejects are counted, never used.

use std::path::PathBuf;
use std::sync::atomic::{fence, Ordering};
use std::time::Duration;

use crate::board::{status, wait, Board, BoardError};
use crate::fault::{RobotFaults, PLAUSIBLE_ABS};
use crate::feedback::{absorbing_step, damp_half_step};
use crate::integrate::{drift, kick, Kinematics};
use crate::law::{follower_accel, follower_accel_spaced};
use crate::message::flags;
use crate::message::AgentState;
use crate::metrics::AgentMetrics;
use crate::transport::{Domain, Port, Side, TransportError};

/// What a robot process is started with (everything else is on the board).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotArgs {
    pub board: PathBuf,
    pub index: usize,
    pub domain: String,
}

impl RobotArgs {
    /// Parse `--board PATH --index J --domain TAG` (the orchestrator's spawn line).
    pub fn parse(args: &[String]) -> Result<RobotArgs, String> {
        let mut board = None;
        let mut index = None;
        let mut domain = None;
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = || it.next().cloned().ok_or_else(|| format!("{a} needs a value"));
            match a.as_str() {
                "--board" => board = Some(PathBuf::from(value()?)),
                "--index" => index = Some(value()?.parse::<usize>().map_err(|e| format!("--index: {e}"))?),
                "--domain" => domain = Some(value()?),
                other => return Err(format!("unexpected argument `{other}`")),
            }
        }
        Ok(RobotArgs {
            board: board.ok_or("missing --board")?,
            index: index.ok_or("missing --index")?,
            domain: domain.ok_or("missing --domain")?,
        })
    }

    pub fn to_args(&self) -> Vec<String> {
        vec![
            "--board".into(),
            self.board.display().to_string(),
            "--index".into(),
            self.index.to_string(),
            "--domain".into(),
            self.domain.clone(),
        ]
    }
}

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
}

/// How a robot's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotEnd {
    Done,
    Stopped,
}

/// A leader replays its plan; a follower applies the law.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Leader { side: usize },
    Follower,
}

/// Up to two pending step carriers per neighbour (it can be one step ahead of us). A
/// carrier whose content was lost (dropped, corrupt, implausible) still marks the step
/// as arrived, so lockstep goes on; the robot then uses the last valid content.
#[derive(Debug, Default)]
struct Inbox {
    slots: [Option<(u64, Option<AgentState>)>; 2],
}

impl Inbox {
    fn put(&mut self, step: u64, content: Option<AgentState>) {
        self.slots[(step % 2) as usize] = Some((step, content));
    }
    fn get(&self, step: u64) -> Option<&Option<AgentState>> {
        self.slots[(step % 2) as usize].as_ref().filter(|s| s.0 == step).map(|s| &s.1)
    }
    fn take(&mut self, step: u64) {
        let i = (step % 2) as usize;
        if self.slots[i].is_some_and(|s| s.0 == step) {
            self.slots[i] = None;
        }
    }
}

/// Whether a sample's content may reach the law: finite, plausible, not flagged.
fn usable(s: &AgentState) -> bool {
    s.flags & crate::message::flags::CORRUPT == 0
        && s.position.iter().chain(&s.velocity).all(|v| v.is_finite() && v.abs() <= PLAUSIBLE_ABS)
}

/// Run robot `args.index` to the end of the run. Returns how it ended.
pub fn run(args: &RobotArgs) -> Result<RobotEnd, RobotError> {
    // Stop with the orchestrator, whatever kills it, and clean up after it (see `orphan`).
    // Set here rather than between fork and exec so the orchestrator can spawn with
    // posix_spawn; the parent check below closes the window in which the orchestrator
    // could have died before this line.
    crate::orphan::arm();
    let board = Board::open(&args.board)?;
    let parent = board.header().orchestrator_pid;
    let result = crate::orphan::watched(&board, parent, || run_on_board(&board, args));
    crate::orphan::leave_if_orphaned(parent, &args.domain, &args.board);
    result
}

fn run_on_board(board: &Board, args: &RobotArgs) -> Result<RobotEnd, RobotError> {
    let parent = board.header().orchestrator_pid;
    if crate::orphan::orphaned(parent) {
        return Err(RobotError::Orphaned(parent));
    }
    let n = board.n_agents();
    let j = args.index;
    if j >= n {
        return Err(RobotError::BadIndex { index: j, n });
    }
    // Safety: the orchestrator spawns exactly one process per index.
    let me_w = unsafe { board.writer(j) };
    let slot = me_w.slot();
    slot.pid.store(u64::from(std::process::id()), Ordering::Relaxed);
    let result = run_inner(board, &me_w, args);
    match &result {
        Ok(RobotEnd::Done) => me_w.set_status(status::DONE),
        Ok(RobotEnd::Stopped) => me_w.set_status(status::STOPPED),
        Err(_) => me_w.set_status(status::FAILED),
    }
    slot.peak_rss_kib.store(peak_rss_kib(), Ordering::Relaxed);
    result
}

fn run_inner(board: &Board, me_w: &crate::board::SlotWriter<'_>, args: &RobotArgs) -> Result<RobotEnd, RobotError> {
    let h = board.header();
    let n = board.n_agents();
    let j = args.index;
    let (steps, dt, gain, run_id) = (h.steps, h.dt_secs, h.gain, h.run_id);
    let windows = h.windows;
    let slice = Duration::from_millis(h.wait_slice_ms.max(1));
    let parent = h.orchestrator_pid;
    let role = if j == 0 {
        Role::Leader { side: 0 }
    } else if j + 1 == n {
        Role::Leader { side: 1 }
    } else {
        Role::Follower
    };
    let slot = me_w.slot();
    let stride = h.record_stride.max(1);
    let frames = board.frames() as u64;

    let domain = Domain::new(&args.domain)?;
    let mut port = Port::open(&domain, j, n)?;
    me_w.set_status(status::READY);

    let mut me: Kinematics = match role {
        Role::Leader { side } => board.replay(side, 0),
        Role::Follower => slot.start,
    };
    let mut v_half = me.velocity;
    let mut metrics = AgentMetrics::new();
    let mut inbox = [Inbox::default(), Inbox::default()];
    let sides = [Side::Left, Side::Right];
    let mut neighbour = [j.checked_sub(1), (j + 1 < n).then_some(j + 1)];
    let mut rejected = 0u64;
    let mut timeouts = 0u64;

    let check_alive = |timeouts: &mut u64| -> Result<Option<RobotEnd>, RobotError> {
        *timeouts += 1;
        slot.wait_timeouts.store(*timeouts, Ordering::Relaxed);
        if board.stop_requested() {
            return Ok(Some(RobotEnd::Stopped));
        }
        if crate::orphan::orphaned(parent) {
            return Err(RobotError::Orphaned(parent));
        }
        Ok(None)
    };

    let mut faults = RobotFaults::new(&board.faults_of(j));
    let policy = h.on_neighbor_loss;
    // Link spacings in units of h (2 on a side bridged over a lost robot).
    let mut spacing = [1.0f64, 1.0];
    // The last valid neighbour positions (the hold value when content is lost).
    let mut last_valid: [Option<[f64; 3]>; 2] = [None, None];
    // A neighbour lost under the hold policy: a fixed point from then on.
    let mut lost = [false, false];
    let (mut stale, mut dropped) = (0u64, 0u64);
    // Which sender flag marks a message as dropped on the link to us.
    let drop_flag = [flags::DROP_RIGHT, flags::DROP_LEFT];

    let paced = h.paced_ns_per_step;
    let (feedback_from, damping, absorbing) = (h.feedback_from_step, h.damping_weight, h.absorbing != 0);
    let n_legs = (h.n_legs as usize).clamp(1, crate::board::MAX_LEGS);
    let handovers = h.handover_steps;
    let leg_at = |k: u64| (0..n_legs).rev().find(|&i| handovers[i] <= k).unwrap_or(0);
    // Paced mode: the most recent valid sample of each neighbour, whatever its step.
    let mut latest: [Option<AgentState>; 2] = [None, None];

    let mut k: u64 = 0;
    loop {
        // The orchestrator owns time: publish step k only within the budget.
        while board.budget() <= k {
            if board.stop_requested() {
                return Ok(RobotEnd::Stopped);
            }
            // Any neighbour's publish (the release wave) or the orchestrator wakes us.
            slot.wait_mask.store(wait::ANY, Ordering::SeqCst);
            fence(Ordering::SeqCst);
            if board.budget() > k {
                break;
            }
            if !port.wait(slice)? {
                if let Some(end) = check_alive(&mut timeouts)? {
                    return Ok(end);
                }
            }
        }
        slot.wait_mask.store(0, Ordering::SeqCst);
        if k == 0 {
            me_w.set_status(status::RUNNING);
        }
        // A replaying leader reads its plan only now, within the budget: at a re-formation
        // hand-over the orchestrator rewrites the plan while the leaders wait here.
        if let Role::Leader { side } = role {
            if k > 0 && !(absorbing && side == 1 && k > feedback_from) {
                me = board.replay(side, k);
            }
        }
        let velocity = match role {
            Role::Leader { .. } => me.velocity,
            Role::Follower => v_half,
        };
        let out = faults.outgoing(k, me.position, velocity);
        let mut msg = AgentState::new(run_id, j as u32, k, out.position, out.velocity);
        if out.drop_left {
            msg.flags |= flags::DROP_LEFT;
        }
        if out.drop_right {
            msg.flags |= flags::DROP_RIGHT;
        }
        port.publish_quiet(&msg)?;
        slot.published.store(k + 1, Ordering::Release);
        // Wake a neighbour only if this sample completes what it waits for: it clears our
        // bit of its mask; if that was the last data bit (or it waits for anything), wake.
        // The fence pairs with the one a waiter puts between setting its mask and its last
        // look at the subscribers: one of the two always sees the other.
        fence(Ordering::SeqCst);
        for (s, side) in sides.iter().enumerate() {
            let Some(nb) = neighbour[s] else { continue };
            // We are the right neighbour of our left neighbour, and vice versa.
            let bit = if s == 0 { wait::FROM_RIGHT } else { wait::FROM_LEFT };
            let prev = board.slot(nb).wait_mask.fetch_and(!bit, Ordering::SeqCst);
            let completes = prev & bit != 0 && prev & (wait::FROM_LEFT | wait::FROM_RIGHT) & !bit == 0;
            if completes || prev & wait::ANY != 0 {
                port.wake(*side)?;
            }
        }
        if out.crash_after {
            // A real crash at an exact step: no cleanup, no unwinding.
            // Safety: raise has no preconditions.
            unsafe { libc::raise(libc::SIGKILL) };
        }

        // Gather both neighbours' step-k states.
        loop {
            let mut complete = true;
            for (s, side) in sides.iter().enumerate() {
                let Some(nb) = neighbour[s] else { continue };
                if lost[s] {
                    continue;
                }
                while let Some(sample) = port.receive(*side)? {
                    if paced > 0 {
                        // Real-time semantics: keep the newest valid state.
                        match sample.validate(run_id, nb as u32, 0..=u64::MAX) {
                            Ok(()) if usable(&sample) => {
                                if latest[s].is_none_or(|l| sample.step >= l.step) {
                                    latest[s] = Some(sample);
                                }
                            }
                            _ => {
                                rejected += 1;
                                slot.rejected.store(rejected, Ordering::Relaxed);
                            }
                        }
                        continue;
                    }
                    match sample.validate(run_id, nb as u32, k..=k + 1) {
                        Ok(()) | Err(crate::message::Reject::NonFinite) => {
                            let mut content = (usable(&sample) && sample.flags & drop_flag[s] == 0).then_some(sample);
                            if sample.flags & drop_flag[s] != 0 || faults.drops_incoming(sample.step, s) {
                                content = None;
                                dropped += 1;
                                slot.dropped.store(dropped, Ordering::Relaxed);
                            } else if content.is_none() {
                                rejected += 1;
                                slot.rejected.store(rejected, Ordering::Relaxed);
                            }
                            inbox[s].put(sample.step, content);
                        }
                        // A re-sent step we already have is no fault of the sender.
                        Err(_) if sample.flags & flags::REPUBLISHED != 0 => {}
                        Err(_) => {
                            rejected += 1;
                            slot.rejected.store(rejected, Ordering::Relaxed);
                        }
                    }
                }
                if paced > 0 {
                    if latest[s].is_none_or(|l| l.step < k) {
                        complete = false;
                    }
                    continue;
                }
                if inbox[s].get(k).is_none() {
                    // Lost neighbour: it published its last step before k.
                    // `lost_after` is (steps it published) + 1; from its first unpublished
                    // step on the policy applies.
                    let after = board.slot(nb).lost_after.load(Ordering::Acquire);
                    if policy != crate::board::loss::ABORT && after != 0 && k + 1 >= after {
                        let to = slot.bridge_to[s].load(Ordering::Acquire);
                        if policy == crate::board::loss::BRIDGE && to != 0 {
                            // Link to the robot beyond the gap: new ports, a handshake
                            // (each side must be subscribed before the other re-sends),
                            // then this step's state again.
                            let other = (to - 1) as usize;
                            port.rebind(*side, other)?;
                            neighbour[s] = Some(other);
                            spacing[s] = other.abs_diff(j) as f64;
                            inbox[s] = Inbox::default();
                            slot.bridged_at[s].store(k + 1, Ordering::SeqCst);
                            port.wake(*side)?;
                            while board.slot(other).bridged_at[1 - s].load(Ordering::SeqCst) != k + 1 {
                                if board.stop_requested() {
                                    return Ok(RobotEnd::Stopped);
                                }
                                if !port.wait(slice)? {
                                    if let Some(end) = check_alive(&mut timeouts)? {
                                        return Ok(end);
                                    }
                                }
                            }
                            let mut again = msg;
                            again.flags |= flags::REPUBLISHED;
                            port.publish_quiet(&again)?;
                            port.wake(*side)?;
                            complete = false;
                            continue;
                        }
                        lost[s] = true;
                        continue;
                    }
                    complete = false;
                }
            }
            if complete {
                break;
            }
            if board.stop_requested() {
                return Ok(RobotEnd::Stopped);
            }
            // Tell the neighbours what we still lack, then look once more before sleeping
            // (a sample that arrived meanwhile was published before its sender read our mask).
            let mut missing = 0;
            for s in 0..2 {
                let lacks = neighbour[s].is_some()
                    && !lost[s]
                    && if paced > 0 { latest[s].is_none_or(|l| l.step < k) } else { inbox[s].get(k).is_none() };
                if lacks {
                    missing |= if s == 0 { wait::FROM_LEFT } else { wait::FROM_RIGHT };
                }
            }
            slot.wait_mask.store(missing, Ordering::SeqCst);
            fence(Ordering::SeqCst);
            if port.has_pending(Side::Left) || port.has_pending(Side::Right) {
                continue;
            }
            let mut wait_for = slice;
            if paced > 0 {
                // Wait for fresh states only until this step's wall-clock deadline.
                let deadline = h.release_mono_ns.load(Ordering::Acquire) + (k + 1) * paced;
                let now = Board::mono_ns();
                if now >= deadline {
                    break;
                }
                wait_for = wait_for.min(Duration::from_nanos(deadline - now));
            }
            if !port.wait(wait_for)? {
                if paced > 0 {
                    continue;
                }
                if let Some(end) = check_alive(&mut timeouts)? {
                    return Ok(end);
                }
            }
        }
        slot.wait_mask.store(0, Ordering::SeqCst);
        if paced > 0 {
            for s in 0..2 {
                let fresh = latest[s].is_some_and(|l| l.step == k);
                if neighbour[s].is_some() && !fresh {
                    stale += 1;
                    slot.stale.store(stale, Ordering::Relaxed);
                }
                if let Some(l) = latest[s] {
                    inbox[s].put(k, Some(l));
                }
            }
        }
        // What the robot measures of each neighbour this step.
        let mut seen = [me.position; 2];
        for s in 0..2 {
            if neighbour[s].is_none() {
                continue;
            }
            match inbox[s].get(k) {
                Some(Some(sample)) if !lost[s] => {
                    last_valid[s] = Some(sample.position);
                    seen[s] = sample.position;
                }
                _ => {
                    // Content lost, or the neighbour is a fixed point now: hold the last
                    // valid position (before any valid one: zero relative offset).
                    stale += 1;
                    slot.stale.store(stale, Ordering::Relaxed);
                    seen[s] = last_valid[s].unwrap_or(me.position);
                }
            }
        }

        if role == Role::Follower {
            let (left, right) = if faults.has_sensor_noise() {
                (faults.sense(k, me.position, seen[0]), faults.sense(k, me.position, seen[1]))
            } else {
                (seen[0], seen[1])
            };
            // The kick into v_k uses the forcing of the leg in charge at k-1; at a hand-over
            // the acceleration kept for the next drift uses the new leg's.
            let (leg_prev, leg_now) = (leg_at(k.saturating_sub(1)), leg_at(k));
            let forcing = slot.legs[leg_prev].forcing;
            let a = if spacing == [1.0, 1.0] {
                faults.actuate(k, follower_accel(gain, left, me.position, right, forcing))
            } else {
                // Bridged over a lost neighbour (the bridge policy refuses legs).
                let f = match (spacing[0] > 1.0, spacing[1] > 1.0) {
                    (true, false) => slot.bridge_forcing[0],
                    (false, true) => slot.bridge_forcing[1],
                    _ => slot.bridge_forcing[2],
                };
                faults.actuate(k, follower_accel_spaced(gain, spacing[0], spacing[1], left, me.position, right, f))
            };
            if k > 0 {
                // Post-arrival damping of the half-step velocity (the step from k-1 to k
                // is damped when k-1 >= the switch step), from the neighbours' published
                // velocities; see `feedback` for the order of operations.
                let vh = if damping > 0.0 && k > feedback_from {
                    let vel = |s: usize| match inbox[s].get(k) {
                        Some(Some(m)) if !lost[s] => m.velocity,
                        _ => v_half,
                    };
                    damp_half_step(damping, vel(0), v_half, vel(1))
                } else {
                    v_half
                };
                me.velocity = kick(vh, a, dt);
            }
            me.acceleration = if leg_now == leg_prev {
                a
            } else {
                follower_accel(gain, left, me.position, right, slot.legs[leg_now].forcing)
            };
        }
        let target = slot.legs[leg_at(k)].target;
        metrics.observe(&windows, k, me.position, target, me.acceleration);
        let frame = (k.is_multiple_of(stride) || k == steps).then(|| if k == steps { frames - 1 } else { k / stride });
        me_w.complete(k, &me, &metrics, frame.map(|f| f as usize));
        inbox[0].take(k);
        inbox[1].take(k);
        if k == steps {
            break;
        }
        match role {
            Role::Follower => {
                let (x, vh) = drift(&me, dt);
                me.position = x;
                v_half = vh;
            }
            // The absorbing right leader steps from its own and its neighbour's step-k
            // positions, its own relative measurement only.
            Role::Leader { side: 1 } if absorbing && k >= feedback_from => {
                me = absorbing_step(h.c_over_h, dt, &me, seen[0], h.absorb_offset);
            }
            Role::Leader { .. } => {}
        }
        k += 1;
    }
    me_w.write_metrics(&metrics);
    me_w.set_status(status::DONE);

    // Stay until both neighbours hold our last state (their own last step needs it):
    // leaving earlier could take the sample away with our publisher.
    let finished = |i: Option<usize>| {
        i.is_none_or(|i| {
            let s = board.slot(i);
            s.status.load(Ordering::Acquire) >= status::DONE || s.lost_after.load(Ordering::Acquire) != 0
        })
    };
    let linger = Duration::from_millis(20);
    while !(finished(neighbour[0]) && finished(neighbour[1])) {
        if board.stop_requested() {
            break;
        }
        if !port.wait(linger)? && check_alive(&mut timeouts)?.is_some() {
            break;
        }
    }
    Ok(RobotEnd::Done)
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

/// The `main` of a robot process: parse, run, map the outcome to an exit code
/// (0: done or stopped on request; 1: error, reported on stderr; 2: bad arguments).
pub fn main_with_args(kind: &str, args: &[String]) -> i32 {
    if args.first().map(String::as_str) == Some("--build-id") {
        println!("{}", crate::board::BUILD_ID);
        return 0;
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
    match run(&parsed) {
        Ok(_) => 0,
        Err(e) => {
            eprintln!("{kind} {}: {e}", parsed.index);
            1
        }
    }
}
