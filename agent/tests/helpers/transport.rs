//! What the transport tests (`tests/transport.rs`) and their child processes
//! (`wavechain-transport-child`, `helpers/transport_child.rs`) share: the environment that
//! tells a child what to be, exit codes, and the test law with its in-process reference.

#![allow(dead_code)]

use wavechain_agent::message::AgentState;
use wavechain_agent::transport::EventMechanism;

pub const ENV_MODE: &str = "WC_TRANSPORT_TEST_MODE";
pub const ENV_TAG: &str = "WC_TRANSPORT_TEST_TAG";
pub const ENV_AGENT: &str = "WC_TRANSPORT_TEST_AGENT";
pub const ENV_N: &str = "WC_TRANSPORT_TEST_N";
pub const ENV_STEPS: &str = "WC_TRANSPORT_TEST_STEPS";
pub const ENV_OUT: &str = "WC_TRANSPORT_TEST_OUT";
pub const ENV_WAIT_MS: &str = "WC_TRANSPORT_TEST_WAIT_MS";
pub const ENV_EVENTS: &str = "WC_TRANSPORT_TEST_EVENTS";

/// The event mechanism a child is told in `ENV_EVENTS` (its name, `EventMechanism::name`);
/// unix datagrams if unset or unknown.
pub fn events_from_env() -> EventMechanism {
    std::env::var(ENV_EVENTS).ok().and_then(|v| EventMechanism::parse(&v)).unwrap_or(EventMechanism::UnixDatagram)
}

pub const RUN_ID: u64 = 0x5eed;
/// Exit code of a child whose bounded wait for a neighbour expired.
pub const EXIT_NEIGHBOUR_TIMEOUT: i32 = 3;
/// Exit code of a child that hit its watchdog deadline.
pub const EXIT_WATCHDOG: i32 = 4;
/// Exit code of a child that failed otherwise.
pub const EXIT_ERROR: i32 = 5;

// ---------------------------------------------------------------------------------------
// The law and its in-process reference
// ---------------------------------------------------------------------------------------

pub fn initial_state(agent: usize) -> AgentState {
    let x = agent as f64 * 0.5;
    AgentState::new(RUN_ID, agent as u32, 0, [x, -x, 1.0], [0.0; 3])
}

/// Trivial law: position = mean of the neighbours' positions + (1, 2, 3) * 1/8.
pub fn law(own: &AgentState, left: Option<&AgentState>, right: Option<&AgentState>) -> AgentState {
    let mut sum = [0.0f64; 3];
    let mut n = 0.0;
    for s in [left, right].into_iter().flatten() {
        for (acc, v) in sum.iter_mut().zip(s.position) {
            *acc += v;
        }
        n += 1.0;
    }
    let mut next = *own;
    next.step += 1;
    for (d, total) in sum.iter().enumerate() {
        let p = total / n + (d as f64 + 1.0) * 0.125;
        next.velocity[d] = p - own.position[d];
        next.position[d] = p;
    }
    next
}

pub fn reference(n: usize, steps: u64) -> Vec<AgentState> {
    let mut states: Vec<AgentState> = (0..n).map(initial_state).collect();
    for _ in 0..steps {
        states = (0..n)
            .map(|j| {
                let left = j.checked_sub(1).map(|l| &states[l]);
                let right = states.get(j + 1);
                law(&states[j], left, right)
            })
            .collect();
    }
    states
}
