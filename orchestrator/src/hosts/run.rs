//! The orchestrator's side of a chain across hosts once every host is assigned: it owns
//! the step budget and releases step 0 on every host, watches the hosts (their liveliness
//! tokens, their status, the step deadline), collects each slice's recording at the end
//! and makes of them the one recording, metrics and final state a one-host run has.

use std::time::{Duration, Instant};

use wavechain_agent::integrate::Kinematics;
use wavechain_agent::metrics::AgentMetrics;

use super::alive::Watch;
use super::assign::{Assigned, AssignedHost, CONTROL_TIMEOUT};
use super::legs::Handovers;
use super::protocol::{HostStatus, Phase, Reply, Request, SliceRecording};
use super::{keys, HostError, RunAcrossError};
use crate::faults::FaultInfo;
use crate::record::Recording;
use crate::setup::Setup;
use crate::summary::HostSummary;

/// How often the orchestrator asks the hosts how far they are.
const POLL: Duration = Duration::from_millis(50);

/// A chain across hosts put together: finished, or what was recorded up to a failure.
pub struct Collected {
    pub recording: Recording,
    pub metrics: Vec<AgentMetrics>,
    /// Every robot's state at the last step (`None` unless the run finished).
    pub final_state: Option<Vec<Kinematics>>,
    pub hosts: Vec<HostSummary>,
    /// Every slice's fault information, as one chain's (a lost host's robots among the
    /// lost).
    pub faults: FaultInfo,
    /// From the first release to the last host's end.
    pub wall_secs: f64,
    /// The last step every robot completed.
    pub steps_done: u64,
}

/// How a run across hosts ended, and what of it could be put together (nothing only when
/// it failed before any host's recording came back).
pub struct Ended {
    pub collected: Option<Collected>,
    pub result: Result<(), RunAcrossError>,
}

impl Ended {
    /// The finished run, or why it did not finish.
    pub fn finished(self) -> Result<Collected, RunAcrossError> {
        self.result?;
        self.collected.ok_or(RunAcrossError::Control(HostError::Discovery("no recording came back".into())))
    }
}

/// How often the orchestrator collects the frames the hosts recorded since the last time.
const COLLECT_EVERY: Duration = Duration::from_secs(1);

/// What the orchestrator holds of one host's slice.
struct Held {
    /// Recorded frames so far, frame-major, then robot.
    positions: Vec<[f64; 3]>,
    frames: usize,
    /// The latest reply (metrics, final state, faults, timings), its frames taken out.
    last: Option<SliceRecording>,
    /// Lost at this step (its daemon died), and why.
    lost: Option<(u64, &'static str)>,
}

/// Releases every host, supervises the run to its end and collects every slice, also
/// while it runs (so what was recorded survives a host that dies). Under `hold` or
/// `bridge` a lost host's slice is held as a block: the robots next to it hold their
/// remote neighbours from the last state that reached them, and the rest of the chain
/// runs on; under `abort` a lost host ends the run.
pub fn run_to_end(setup: &Setup, assigned: &Assigned, progress: &mut dyn FnMut(u64)) -> Ended {
    let mut held: Vec<Held> =
        assigned.hosts.iter().map(|_| Held { positions: Vec::new(), frames: 0, last: None, lost: None }).collect();
    let mut t0 = None;
    let mut handovers = Handovers::new(setup);
    let result = supervise(setup, assigned, &mut held, &mut handovers, &mut t0, progress);
    let wall_secs = t0.map_or(0.0, |t: Instant| t.elapsed().as_secs_f64());
    // The last frames of every host that still answers (after a failure as well: what was
    // recorded is kept).
    let mut result = result;
    for (h, k) in assigned.hosts.iter().zip(held.iter_mut()).filter(|(_, k)| k.lost.is_none()) {
        if let Err(e) = collect(setup, assigned, h, k, CONTROL_TIMEOUT * 6) {
            if result.is_ok() {
                result = Err(e);
            }
        }
    }
    let collected = assemble(setup, &assigned.hosts, &held, &handovers.replay, wall_secs, result.is_ok());
    match collected {
        Ok(c) => Ended { collected: c, result },
        Err(e) => Ended { collected: None, result: result.and(Err(e)) },
    }
}

/// Frames of host `h` the orchestrator does not hold yet, a page
/// ([`super::protocol::recording_page_frames`]) per call until a page comes back short.
fn collect(
    setup: &Setup,
    assigned: &Assigned,
    h: &AssignedHost,
    k: &mut Held,
    timeout: Duration,
) -> Result<(), RunAcrossError> {
    let n = h.slice.len();
    // `setup.recorded_steps().len()` without listing them: every stride, and the last step.
    let (steps, stride) = (setup.steps, setup.record_stride.max(1));
    let frames = usize::try_from(steps / stride + 1 + u64::from(!steps.is_multiple_of(stride))).unwrap_or(usize::MAX);
    let page = super::protocol::recording_page_frames(n);
    loop {
        let request = Request::Collect { run: assigned.run.clone(), from_frame: k.frames as u64 };
        match h.client.call(&request, timeout)? {
            Reply::Recording(mut r) => {
                if r.slice != h.slice
                    || r.positions.len() != r.steps.len() * n
                    || r.steps.len() > page
                    || k.frames + r.steps.len() > frames
                {
                    return Err(HostError::Malformed {
                        host: h.hello.name.clone(),
                        reason: format!(
                            "its recording of {} ({} frames from frame {}) does not fit its slice {} \
                             (pages of {page} frames, {frames} in all)",
                            r.slice,
                            r.steps.len(),
                            k.frames,
                            h.slice
                        ),
                    }
                    .into());
                }
                let full = r.steps.len() == page;
                k.frames += r.steps.len();
                k.positions.append(&mut r.positions);
                k.last = Some(*r);
                if !full {
                    return Ok(());
                }
            }
            other => {
                return Err(HostError::Malformed {
                    host: h.hello.name.clone(),
                    reason: format!("answer to collect: {other:?}"),
                }
                .into())
            }
        }
    }
}

/// The run from the release of step 0 to its end or its first failure.
/// Kept whole: one polling loop whose checks (signals, liveliness, status, collection,
/// the step deadline, hand-overs) share its state and run in this order every tick.
fn supervise(
    setup: &Setup,
    assigned: &Assigned,
    held: &mut [Held],
    handovers: &mut Handovers,
    t0: &mut Option<Instant>,
    progress: &mut dyn FnMut(u64),
) -> Result<(), RunAcrossError> {
    let run = &assigned.run;
    let hold = setup.scenario.on_neighbor_loss != wavechain_config::NeighborLoss::Abort;
    let mut watch = Watch::new(&assigned.session, &format!("{}/host/*/alive", keys::ROOT))?;
    for h in &assigned.hosts {
        if !watch.wait_for(&keys::host_alive(&h.hello.name), true, CONTROL_TIMEOUT) {
            return Err(lost(h, 0, "its daemon is gone"));
        }
    }
    // The orchestrator owns the budget: the whole scenario (or up to the first
    // re-formation's hand-over), released on every host.
    for h in &assigned.hosts {
        h.client.call(&Request::Budget { run: run.clone(), to_step: handovers.budget() }, CONTROL_TIMEOUT)?;
    }
    *t0 = Some(Instant::now());
    // A host answers a release once its slice's links are connected (bounded by its own
    // timeout, which it then reports as such): wait for that answer.
    for h in &assigned.hosts {
        h.client.call(&Request::Release { run: run.clone() }, CONTROL_TIMEOUT + super::slice::CONNECT_TIMEOUT)?;
    }
    let mut deadline = Duration::from_secs_f64(setup.scenario.runtime.step_deadline_secs);
    let rtf = setup.scenario.runtime.real_time_factor;
    if rtf > 0.0 {
        // Paced: a step may take its wall-clock period before anything moves.
        deadline += Duration::from_secs_f64((setup.dt_secs / rtf).min(3600.0));
    }
    let mut steps = vec![0u64; assigned.hosts.len()];
    let mut last_change = (0u64, Instant::now());
    // Collected right away once: every host's accounting exists from the start.
    let mut last_collect = Instant::now() - COLLECT_EVERY;
    loop {
        let mut vanished = Vec::new();
        for change in watch.poll() {
            if let super::alive::Change::Vanished(key) = change {
                vanished.extend(assigned.hosts.iter().position(|h| keys::host_alive(&h.hello.name) == key));
            }
        }
        if let Some(signal) = crate::signals::interrupted() {
            return Err(RunAcrossError::Interrupted { signal, step: steps.iter().copied().min().unwrap_or(0) });
        }
        let mut done = 0;
        for (i, h) in assigned.hosts.iter().enumerate() {
            if held[i].lost.is_some() {
                continue;
            }
            let why = if vanished.contains(&i) {
                Some("its daemon is gone")
            } else {
                match status(assigned, h, &mut watch, deadline.min(CONTROL_TIMEOUT))? {
                    Ok(status) => {
                        steps[i] = status.step_min;
                        match status.phase {
                            Phase::Done => done += 1,
                            Phase::Failed | Phase::Stopped => {
                                return Err(RunAcrossError::HostFailed {
                                    host: h.hello.name.clone(),
                                    slice: h.slice.to_string(),
                                    reason: status
                                        .error
                                        .unwrap_or_else(|| format!("{:?}", status.phase).to_lowercase()),
                                })
                            }
                            _ => {}
                        }
                        None
                    }
                    Err(why) => Some(why),
                }
            };
            let Some(why) = why else { continue };
            if !hold {
                return Err(lost(h, steps[i], why));
            }
            // Held as a block: its neighbours hold it from what reached them.
            eprintln!("host {} ({}) lost at step {}: {why}; held as a block", h.hello.name, h.slice, steps[i]);
            held[i].lost = Some((steps[i], why));
            for other in assigned.hosts.iter().zip(held.iter()).filter(|(_, k)| k.lost.is_none()).map(|(o, _)| o) {
                let notice = Request::Lost { run: run.clone(), first: h.slice.first, last: h.slice.last };
                other.client.call(&notice, CONTROL_TIMEOUT)?;
            }
        }
        let alive: Vec<usize> = (0..held.len()).filter(|&i| held[i].lost.is_none()).collect();
        if alive.is_empty() {
            return Err(lost(&assigned.hosts[0], steps[0], "every host was lost"));
        }
        if done == alive.len() {
            return Ok(());
        }
        if last_collect.elapsed() >= COLLECT_EVERY {
            for &i in &alive {
                collect(setup, assigned, &assigned.hosts[i], &mut held[i], CONTROL_TIMEOUT)?;
            }
            last_collect = Instant::now();
        }
        let slowest = alive.iter().map(|&i| steps[i]).min().unwrap_or(0);
        if handovers.due(&steps) {
            handovers.hand_over(setup, &assigned.hosts, run)?;
            last_change = (slowest, Instant::now());
        }
        progress(slowest);
        if slowest != last_change.0 {
            last_change = (slowest, Instant::now());
        } else if last_change.1.elapsed() > deadline + CONTROL_TIMEOUT {
            // Each host applies the step deadline to its own robots; this one catches what
            // no host can see (e.g. a link that stopped carrying samples).
            let i = alive.iter().copied().min_by_key(|&i| steps[i]).unwrap_or(0);
            let h = &assigned.hosts[i];
            return Err(RunAcrossError::Hung {
                host: h.hello.name.clone(),
                slice: h.slice.to_string(),
                step: steps[i],
                secs: last_change.1.elapsed().as_secs_f64(),
            });
        }
        std::thread::sleep(POLL);
    }
}

/// A host's status, or why it counts as lost (`Ok(Err(why))`).
/// `timeout`: the step deadline (at most the control timeout), so a mute host is lost
/// within the step deadline, as a hung robot is.
fn status(
    assigned: &Assigned,
    h: &AssignedHost,
    watch: &mut Watch,
    timeout: Duration,
) -> Result<Result<HostStatus, &'static str>, RunAcrossError> {
    match h.client.call(&Request::Status { run: assigned.run.clone() }, timeout) {
        Ok(Reply::Status(s)) => Ok(Ok(s)),
        // A host that vanished meanwhile is lost, not mute.
        Err(_) if !watch.wait_for(&keys::host_alive(&h.hello.name), true, Duration::ZERO) => {
            Ok(Err("its daemon is gone"))
        }
        // Mid-run, a daemon that does not answer within the step deadline is as lost as one
        // whose token vanished: the run cannot go on with it.
        Err(HostError::NoReply { .. }) => Ok(Err("its daemon does not answer")),
        Err(e) => Err(e.into()),
        Ok(other) => {
            Err(HostError::Malformed { host: h.hello.name.clone(), reason: format!("answer to status: {other:?}") }
                .into())
        }
    }
}

fn lost(h: &AssignedHost, step: u64, why: &'static str) -> RunAcrossError {
    RunAcrossError::HostLost { host: h.hello.name.clone(), slice: h.slice.to_string(), step, why }
}

/// The whole chain's recording from the slices' (in chain order), with the leaders' plan
/// at each recorded step, as a one-host run records it: every frame that every slice
/// still running completed; a lost host's robots at their last collected position from
/// then on (where their neighbours hold them). `Ok(None)` when no host's recording came
/// back at all.
/// Kept whole: one pass over the slices' frames, the held positions of lost slices
/// shared by the recording, the metrics and the final state it makes.
fn assemble(
    setup: &Setup,
    hosts: &[AssignedHost],
    held: &[Held],
    replay: &[Vec<Kinematics>; 2],
    wall_secs: f64,
    finished: bool,
) -> Result<Option<Collected>, RunAcrossError> {
    if held.iter().all(|k| k.last.is_none()) {
        return Ok(None);
    }
    let steps = setup.recorded_steps();
    let frames = if finished {
        steps.len()
    } else {
        held.iter().filter(|k| k.lost.is_none()).map(|k| k.frames).min().unwrap_or(0)
    };
    for (h, k) in hosts.iter().zip(held) {
        if k.lost.is_none() && k.frames < frames {
            return Err(RunAcrossError::Control(HostError::Malformed {
                host: h.hello.name.clone(),
                reason: format!("its recording of {} has {} frames, {frames} expected", h.slice, k.frames),
            }));
        }
    }
    let n = setup.n_agents;
    // Each slice's robots at frame f (a lost slice held at its last frame, or at the start).
    let at = |h: &AssignedHost, k: &Held, f: usize| -> Vec<[f64; 3]> {
        let m = h.slice.len();
        if k.frames == 0 {
            return setup.start_position[h.slice.first..=h.slice.last].to_vec();
        }
        let g = f.min(k.frames - 1);
        k.positions[g * m..(g + 1) * m].to_vec()
    };
    let mut recording = Recording::new(setup);
    for (f, &step) in steps.iter().enumerate().take(frames) {
        recording.push_leaders(replay[0][step as usize], replay[1][step as usize]);
        recording.push(step, hosts.iter().zip(held).flat_map(|(h, k)| at(h, k, f)));
    }
    let mut metrics = Vec::with_capacity(n);
    let mut final_state = Vec::with_capacity(n);
    let mut parts = Vec::new();
    let mut summaries = Vec::new();
    // A robot of a lost host's slice is lost as part of that block (below), not by what a
    // relay of another host saw of it (a silent link next to it).
    let blocks: Vec<_> = hosts.iter().zip(held).filter(|(_, k)| k.lost.is_some()).map(|(h, _)| h.slice).collect();
    let in_block = |j: usize| blocks.iter().any(|s| s.contains(j));
    for (h, k) in hosts.iter().zip(held) {
        let m = h.slice.len();
        let last = k.last.as_ref();
        match last {
            Some(r) if r.metrics.len() == m && r.final_position.len() == m && r.final_velocity.len() == m => {
                metrics.extend(r.metrics.iter().map(AgentMetrics::from));
                final_state.extend(r.final_position.iter().zip(&r.final_velocity).map(|(p, v)| Kinematics {
                    position: *p,
                    velocity: *v,
                    acceleration: [0.0; 3],
                }));
                let mut f = r.faults.clone();
                if k.lost.is_none() {
                    f.lost.retain(|&j| !in_block(j));
                    f.detections.retain(|d| !in_block(d.agent));
                }
                parts.push(f);
            }
            Some(r) => {
                return Err(RunAcrossError::Control(HostError::Malformed {
                    host: h.hello.name.clone(),
                    reason: format!("its accounting of {} has {} robots, {m} expected", r.slice, r.metrics.len()),
                }))
            }
            // Nothing came back from this host (lost before the first collection).
            None => {
                metrics.extend(std::iter::repeat_n(AgentMetrics::default(), m));
                final_state.extend(
                    setup.start_position[h.slice.first..=h.slice.last]
                        .iter()
                        .zip(&setup.start_velocity[h.slice.first..=h.slice.last])
                        .map(|(p, v)| Kinematics { position: *p, velocity: *v, acceleration: [0.0; 3] }),
                );
            }
        }
        if let Some((step, why)) = k.lost {
            // The whole slice is lost: one detection per robot, as the orchestrator saw it.
            let how = format!("its host {} was lost ({why})", h.hello.name);
            parts.push(FaultInfo {
                lost: (h.slice.first..=h.slice.last).collect(),
                detections: (h.slice.first..=h.slice.last)
                    .map(|j| crate::faults::Detection {
                        agent: j,
                        pid: 0,
                        how: how.clone(),
                        last_published_step: step.checked_sub(1),
                        detected_at_secs: last.map_or(0.0, |r| r.wall_secs),
                        latency_secs: 0.0,
                    })
                    .collect(),
                ..FaultInfo::default()
            });
        }
        summaries.push(HostSummary {
            host: h.hello.name.clone(),
            endpoint: h.endpoint.clone(),
            first: h.slice.first,
            last: h.slice.last,
            robots: m,
            steps_per_sec: last.map_or(0.0, |r| {
                // A slice that did not finish: up to its last frame that came back.
                let done = match (finished, k.lost, k.frames) {
                    (true, None, _) => setup.steps,
                    (_, _, 0) => 0,
                    (_, _, f) => steps[f - 1],
                };
                done as f64 / r.wall_secs.max(1e-12)
            }),
            wall_secs: last.map_or(0.0, |r| r.wall_secs),
            startup_secs: last.map_or(0.0, |r| r.startup_secs),
            links: last.map(|r| r.links.clone()).unwrap_or_default(),
            lost: k.lost.map(|(step, why)| format!("at step {step}: {why}")),
        });
    }
    let steps_done = if finished { setup.steps } else { frames.checked_sub(1).map_or(0, |f| steps[f]) };
    // Each robot once: a lost host's robot it had lost itself before is listed (and
    // detected) as it said, not again with its block.
    let mut faults = FaultInfo::merge(parts);
    faults.lost.sort_unstable();
    faults.lost.dedup();
    let mut seen = std::collections::BTreeSet::new();
    faults.detections.retain(|d| seen.insert(d.agent));
    Ok(Some(Collected {
        recording,
        metrics,
        final_state: finished.then_some(final_state),
        hosts: summaries,
        faults,
        wall_secs,
        steps_done,
    }))
}
