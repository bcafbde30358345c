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
use super::protocol::{Phase, Reply, Request, SliceRecording};
use super::{keys, HostError};
use crate::record::Recording;
use crate::setup::Setup;
use crate::summary::HostSummary;

/// How often the orchestrator asks the hosts how far they are.
const POLL: Duration = Duration::from_millis(50);

/// How a chain across hosts ended early.
#[derive(Debug, thiserror::Error)]
pub enum RunAcrossError {
    /// A host's slice failed (a robot died or hung, a link broke): the run is aborted.
    #[error("host {host} ({slice}) failed: {reason}")]
    HostFailed { host: String, slice: String, reason: String },
    /// A host vanished (its liveliness token is gone: the daemon died or lost its network)
    /// or stopped answering mid-run (its token can outlive it for a while when zenoh
    /// learnt it over more than one peer).
    #[error("host {host} ({slice}) was lost at step {step}: {why}")]
    HostLost { host: String, slice: String, step: u64, why: &'static str },
    /// No host made progress for the step deadline.
    #[error("the chain is hung: host {host} ({slice}) made no progress past step {step} for {secs:.1} s")]
    Hung { host: String, slice: String, step: u64, secs: f64 },
    #[error("interrupted by signal {signal} at step {step}")]
    Interrupted { signal: i32, step: u64 },
    #[error(transparent)]
    Control(#[from] HostError),
    /// A re-formation's plan could not be made from the chain's state.
    #[error(transparent)]
    Replan(#[from] crate::runtime::RuntimeError),
}

impl RunAcrossError {
    /// Whether the run was aborted by what happened on a host (exit code 3).
    pub fn is_host_failure(&self) -> bool {
        matches!(
            self,
            RunAcrossError::HostFailed { .. } | RunAcrossError::HostLost { .. } | RunAcrossError::Hung { .. }
        )
    }
}

/// A finished chain across hosts, put together.
pub struct Collected {
    pub recording: Recording,
    pub metrics: Vec<AgentMetrics>,
    pub final_state: Vec<Kinematics>,
    pub hosts: Vec<HostSummary>,
    /// From the first release to the last host's end.
    pub wall_secs: f64,
    /// Summed over every slice's robots (`summary.json`'s `stale_samples`,
    /// `rejected_samples`, as a one-host run counts them).
    pub stale_samples: u64,
    pub rejected_samples: u64,
}

/// Releases every host, supervises the run to its end and collects every slice.
pub fn run_to_end(
    setup: &Setup,
    assigned: &Assigned,
    progress: &mut dyn FnMut(u64),
) -> Result<Collected, RunAcrossError> {
    let run = &assigned.run;
    let mut watch = Watch::new(&assigned.session, &format!("{}/host/*/alive", keys::ROOT))?;
    for h in &assigned.hosts {
        if !watch.wait_for(&keys::host_alive(&h.hello.name), true, CONTROL_TIMEOUT) {
            return Err(lost(h, 0));
        }
    }
    // The orchestrator owns the budget: the whole scenario (or up to the first
    // re-formation's hand-over), released on every host.
    let mut handovers = Handovers::new(setup);
    for h in &assigned.hosts {
        h.client.call(&Request::Budget { run: run.clone(), to_step: handovers.budget() }, CONTROL_TIMEOUT)?;
    }
    let t0 = Instant::now();
    for h in &assigned.hosts {
        h.client.call(&Request::Release { run: run.clone() }, CONTROL_TIMEOUT)?;
    }
    let mut deadline = Duration::from_secs_f64(setup.scenario.runtime.step_deadline_secs);
    let rtf = setup.scenario.runtime.real_time_factor;
    if rtf > 0.0 {
        // Paced: a step may take its wall-clock period before anything moves.
        deadline += Duration::from_secs_f64((setup.dt_secs / rtf).min(3600.0));
    }
    let mut steps = vec![0u64; assigned.hosts.len()];
    let mut last_change = (0u64, Instant::now());
    loop {
        for change in watch.poll() {
            if let super::alive::Change::Vanished(key) = change {
                if let Some((i, h)) =
                    assigned.hosts.iter().enumerate().find(|(_, h)| keys::host_alive(&h.hello.name) == key)
                {
                    return Err(lost(h, steps[i]));
                }
            }
        }
        if let Some(signal) = crate::signals::interrupted() {
            return Err(RunAcrossError::Interrupted { signal, step: steps.iter().copied().min().unwrap_or(0) });
        }
        let mut done = 0;
        for (i, h) in assigned.hosts.iter().enumerate() {
            let status = match h.client.call(&Request::Status { run: run.clone() }, CONTROL_TIMEOUT) {
                Ok(Reply::Status(s)) => s,
                // A host that vanished meanwhile is lost, not mute.
                Err(_) if !watch.wait_for(&keys::host_alive(&h.hello.name), true, Duration::ZERO) => {
                    return Err(lost(h, steps[i]))
                }
                // Mid-run, a daemon that does not answer within the control timeout is as
                // lost as one whose token vanished: the run cannot go on without it.
                Err(HostError::NoReply { .. }) => {
                    return Err(RunAcrossError::HostLost {
                        host: h.hello.name.clone(),
                        slice: h.slice.to_string(),
                        step: steps[i],
                        why: "its daemon does not answer",
                    })
                }
                Err(e) => return Err(e.into()),
                Ok(other) => {
                    return Err(HostError::Malformed {
                        host: h.hello.name.clone(),
                        reason: format!("answer to status: {other:?}"),
                    }
                    .into())
                }
            };
            steps[i] = status.step_min;
            match status.phase {
                Phase::Done => done += 1,
                Phase::Failed | Phase::Stopped => {
                    return Err(RunAcrossError::HostFailed {
                        host: h.hello.name.clone(),
                        slice: h.slice.to_string(),
                        reason: status.error.unwrap_or_else(|| format!("{:?}", status.phase).to_lowercase()),
                    })
                }
                _ => {}
            }
        }
        if done == assigned.hosts.len() {
            break;
        }
        let slowest = steps.iter().copied().min().unwrap_or(0);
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
            let (i, h) = assigned
                .hosts
                .iter()
                .enumerate()
                .min_by_key(|(i, _)| steps[*i])
                .ok_or_else(|| RunAcrossError::Control(HostError::Discovery("no hosts".into())))?;
            return Err(RunAcrossError::Hung {
                host: h.hello.name.clone(),
                slice: h.slice.to_string(),
                step: steps[i],
                secs: last_change.1.elapsed().as_secs_f64(),
            });
        }
        std::thread::sleep(POLL);
    }
    let wall_secs = t0.elapsed().as_secs_f64();
    let mut slices = Vec::new();
    for h in &assigned.hosts {
        match h.client.call(&Request::Collect { run: run.clone() }, CONTROL_TIMEOUT * 6)? {
            Reply::Recording(r) => slices.push(*r),
            other => {
                return Err(HostError::Malformed {
                    host: h.hello.name.clone(),
                    reason: format!("answer to collect: {other:?}"),
                }
                .into())
            }
        }
    }
    assemble(setup, &assigned.hosts, &slices, &handovers.replay, wall_secs)
}

fn lost(h: &AssignedHost, step: u64) -> RunAcrossError {
    RunAcrossError::HostLost { host: h.hello.name.clone(), slice: h.slice.to_string(), step, why: "its daemon is gone" }
}

/// The whole chain's recording from the slices' (in chain order), with the leaders' plan
/// at each recorded step, as a one-host run records it.
fn assemble(
    setup: &Setup,
    hosts: &[AssignedHost],
    slices: &[SliceRecording],
    replay: &[Vec<Kinematics>; 2],
    wall_secs: f64,
) -> Result<Collected, RunAcrossError> {
    let bad = |h: &AssignedHost, reason: String| {
        RunAcrossError::Control(HostError::Malformed { host: h.hello.name.clone(), reason })
    };
    let steps = setup.recorded_steps();
    for (h, s) in hosts.iter().zip(slices) {
        if s.slice != h.slice
            || s.steps != steps
            || s.positions.len() != steps.len() * s.slice.len()
            || s.metrics.len() != s.slice.len()
            || s.final_position.len() != s.slice.len()
            || s.final_velocity.len() != s.slice.len()
        {
            return Err(bad(
                h,
                format!(
                    "its recording of {} does not fit the run ({} frames sent, {} expected)",
                    s.slice,
                    s.steps.len(),
                    steps.len()
                ),
            ));
        }
    }
    let mut recording = Recording::new(setup);
    for (f, &step) in steps.iter().enumerate() {
        recording.push_leaders(replay[0][step as usize], replay[1][step as usize]);
        recording.push(
            step,
            slices.iter().flat_map(|s| s.positions[f * s.slice.len()..(f + 1) * s.slice.len()].iter().copied()),
        );
    }
    let metrics = slices.iter().flat_map(|s| s.metrics.iter().map(AgentMetrics::from)).collect();
    let final_state = slices
        .iter()
        .flat_map(|s| {
            s.final_position.iter().zip(&s.final_velocity).map(|(p, v)| Kinematics {
                position: *p,
                velocity: *v,
                acceleration: [0.0; 3],
            })
        })
        .collect();
    let host_summaries = hosts
        .iter()
        .zip(slices)
        .map(|(h, s)| HostSummary {
            host: h.hello.name.clone(),
            endpoint: h.endpoint.clone(),
            first: h.slice.first,
            last: h.slice.last,
            robots: h.slice.len(),
            steps_per_sec: setup.steps as f64 / s.wall_secs.max(1e-12),
            wall_secs: s.wall_secs,
            startup_secs: s.startup_secs,
            links: s.links.clone(),
        })
        .collect();
    Ok(Collected {
        recording,
        metrics,
        final_state,
        hosts: host_summaries,
        wall_secs,
        stale_samples: slices.iter().map(|s| s.stale_samples).sum(),
        rejected_samples: slices.iter().map(|s| s.rejected_samples).sum(),
    })
}
