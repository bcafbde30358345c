//! `wavechain-transport-child`: the child processes of the multi-process transport tests
//! (`tests/transport.rs`): a robot of the lockstep test protocol, or an orchestrator
//! stand-in that dies with its services alive. Environment variables tell it what to be.

#[path = "transport.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;
use wavechain_agent::message::AgentState;
use wavechain_agent::transport::{ChainServices, Domain, EventMechanism, Port, Side, TransportError};

// ---------------------------------------------------------------------------------------
// Child side
// ---------------------------------------------------------------------------------------

/// Entry point of the child processes (a helper binary, not a test: run outside a
/// transport test, it says so and fails).
fn main() {
    let Ok(mode) = std::env::var(ENV_MODE) else {
        eprintln!("wavechain-transport-child: started by agent/tests/transport.rs only");
        std::process::exit(2);
    };
    let env = |k: &str| std::env::var(k).unwrap_or_else(|_| panic!("{k} missing"));
    let tag = env(ENV_TAG);
    let deadline = Duration::from_secs(60);
    std::thread::spawn(move || {
        std::thread::sleep(deadline);
        eprintln!("child watchdog: deadline {deadline:?} exceeded");
        std::process::exit(EXIT_WATCHDOG);
    });
    let code = match mode.as_str() {
        "chain" => {
            let agent: usize = env(ENV_AGENT).parse().unwrap();
            let n: usize = env(ENV_N).parse().unwrap();
            let steps: u64 = env(ENV_STEPS).parse().unwrap();
            let wait = Duration::from_millis(env(ENV_WAIT_MS).parse().unwrap());
            let out = PathBuf::from(env(ENV_OUT));
            match run_chain_agent(&tag, agent, n, steps, wait, &out) {
                Ok(()) => 0,
                Err(ChildError::NeighbourTimeout(msg)) => {
                    eprintln!("agent {agent}: {msg}");
                    EXIT_NEIGHBOUR_TIMEOUT
                }
                Err(ChildError::Other(msg)) => {
                    eprintln!("agent {agent}: {msg}");
                    EXIT_ERROR
                }
            }
        }
        "orphan-owner" => run_orphan_owner(&tag, events_from_env()),
        "half-born" => run_half_born(&tag, events_from_env()),
        other => panic!("unknown child mode {other}"),
    };
    std::process::exit(code);
}

enum ChildError {
    NeighbourTimeout(String),
    Other(String),
}

impl From<TransportError> for ChildError {
    fn from(e: TransportError) -> Self {
        ChildError::Other(e.to_string())
    }
}

/// One robot of the lockstep protocol: wait for the release (orchestrator or first
/// neighbour sample), publish step 0, then for every step wait for both neighbours'
/// samples of that step, compute the next state and publish it.
fn run_chain_agent(
    tag: &str,
    agent: usize,
    n: usize,
    steps: u64,
    wait: Duration,
    out: &Path,
) -> Result<(), ChildError> {
    let domain = Domain::with_events(tag, events_from_env())?;
    let mut port = Port::open(&domain, agent, n)?;

    // Released by the orchestrator (ends) or by a neighbour's step-0 sample (interior).
    if !port.wait(Duration::from_secs(30))? {
        return Err(ChildError::NeighbourTimeout("never released".into()));
    }
    let mut state = initial_state(agent);
    port.publish(&state)?;
    let mut rejects = 0u64;
    for k in 0..steps {
        let mut got: [Option<AgentState>; 2] = [None, None];
        let need = |side: Side, got: &[Option<AgentState>; 2], port: &Port| {
            port.has_neighbour(side) && got[side as usize].is_none()
        };
        let deadline = Instant::now() + wait;
        let mut timed_out = false;
        loop {
            for side in [Side::Left, Side::Right] {
                if need(side, &got, &port) {
                    if let Some(s) = port.receive(side)? {
                        let from = match side {
                            Side::Left => agent - 1,
                            Side::Right => agent + 1,
                        };
                        match s.validate(RUN_ID, from as u32, k..=k) {
                            Ok(()) => got[side as usize] = Some(s),
                            Err(_) => rejects += 1,
                        }
                    }
                }
            }
            if !need(Side::Left, &got, &port) && !need(Side::Right, &got, &port) {
                break;
            }
            if timed_out {
                return Err(ChildError::NeighbourTimeout(format!(
                    "timed out after {wait:?} waiting for the neighbours' step {k} \
                     (have left: {}, right: {})",
                    got[0].is_some(),
                    got[1].is_some()
                )));
            }
            let now = Instant::now();
            // After the deadline, one last look: a sample may have arrived with the timeout.
            timed_out = now >= deadline || !port.wait(deadline - now)?;
        }
        state = law(&state, got[0].as_ref(), got[1].as_ref());
        port.publish(&state)?;
    }
    if rejects != 0 {
        return Err(ChildError::Other(format!("{rejects} samples rejected")));
    }
    let stats = port.stats();
    let bits: Vec<String> =
        state.position.iter().chain(&state.velocity).map(|v| format!("{:016x}", v.to_bits())).collect();
    let line =
        format!("{} {} {} wakes={} timeouts={}\n", agent, state.step, bits.join(" "), stats.wakes, stats.timeouts);
    std::fs::write(out, line).map_err(|e| ChildError::Other(e.to_string()))?;
    Ok(())
}

/// An orchestrator stand-in that dies with its services alive (the parent SIGKILLs it).
/// A process killed while creating its node: leaves the node's monitor without details
/// and exits without unwinding.
fn run_half_born(tag: &str, events: EventMechanism) -> i32 {
    let domain = Domain::with_events(tag, events).unwrap();
    wavechain_agent::transport::testing::leave_half_created_node(&domain).unwrap();
    println!("READY");
    0
}

fn run_orphan_owner(tag: &str, events: EventMechanism) -> i32 {
    let domain = Domain::with_events(tag, events).unwrap();
    let mut services = ChainServices::create(&domain, 2).unwrap();
    let port = Port::open(&domain, 0, 2).unwrap();
    services.wait_ready(Duration::from_secs(1)).unwrap_err();
    println!("READY");
    std::thread::sleep(Duration::from_secs(60));
    drop((port, services));
    0
}
