//! Everything that crosses a process boundary, in one place: the wire message
//! ([`message::AgentState`]) and the run board's layout ([`layout`]).
//!
//! Each of these types is `#[repr(C)]`; their sizes and field offsets are checked at
//! compile time below, and [`LAYOUT_VERSION`] is derived from the same numbers: a change
//! of any size or offset changes the version, so a robot and an orchestrator that lay
//! the board out differently refuse each other instead of misreading it. A change of
//! *meaning* that keeps the layout bumps [`REVISION`] by hand.

pub mod layout;
pub mod message;

use std::mem::{align_of, offset_of, size_of};

use layout::{
    AtomicKinematics, AtomicLegParams, AtomicMetrics, AtomicVec3, FaultRecord, Header, Kinematics, LegParams, Slot,
    MAX_LEGS,
};
use message::AgentState;

use crate::metrics::{AgentMetrics, ErrorAcc, Windows};

/// Bumped by hand when a field's meaning changes but no size or offset does.
/// 8: the state services are blackboards (two entries by step parity), not pub-sub.
/// 9: an `ErrorAcc` holds squared errors (`max_sq`, and `sum_sq` the sum of them).
/// 10: `n_legs`, `handover_steps` and a slot's `legs` are live words (a served run adds
/// legs while the robots run).
pub const REVISION: u64 = 10;

/// `[size, align, offset of each field...]` of a `#[repr(C)]` type.
macro_rules! shape {
    ($t:ty; $($f:ident),* $(,)?) => {
        [size_of::<$t>() as u64, align_of::<$t>() as u64, $(offset_of!($t, $f) as u64),*]
    };
}

const fn mix(mut h: u64, words: &[u64]) -> u64 {
    // FNV-1a over the words.
    let mut i = 0;
    while i < words.len() {
        h ^= words[i];
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    h
}

const AGENT_STATE: [u64; 8] = shape!(AgentState; run_id, agent, flags, step, position, velocity);
const KINEMATICS: [u64; 5] = shape!(Kinematics; position, velocity, acceleration);
const LEG_PARAMS: [u64; 4] = shape!(LegParams; forcing, target);
const FAULT_RECORD: [u64; 13] =
    shape!(FaultRecord; kind, agent, fault, value, start_step, end_step, seed, p, delay_steps, sigma, bias);
const WINDOWS: [u64; 4] = shape!(Windows; arrive_step, bounds);
const ERROR_ACC: [u64; 5] = shape!(ErrorAcc; max_sq, sum_sq, count);
const AGENT_METRICS: [u64; 6] = shape!(AgentMetrics; at_arrival, windows, accel_max, last_step);
const HEADER: [u64; 28] = shape!(Header;
    magic, version, law_id, run_id, n_agents, steps, record_stride, frames, dt_secs, gain, windows,
    wait_slice_ms, orchestrator_pid, on_neighbor_loss, fault_count, paced_ns_per_step, feedback_from_step,
    damping_weight, absorbing, c_over_h, absorb_offset, n_legs, handover_steps, budget, stop, release_mono_ns,
);
const SLOT: [u64; 24] = shape!(Slot;
    start, legs, bridge_forcing, fault_first, fault_count, status, pid, progress, rejected, stale, dropped,
    published, lost_after, wait_mask, bridge_to, bridged_at, wait_timeouts, peak_rss_kib, services_ready,
    reserved, state, metrics,
);
const SHARED: [u64; 4] = [
    size_of::<AtomicVec3>() as u64,
    size_of::<AtomicKinematics>() as u64,
    size_of::<AtomicMetrics>() as u64,
    size_of::<AtomicLegParams>() as u64,
];

/// The layout version: a hash of every boundary type's size, alignment and field
/// offsets (and of [`REVISION`] and [`MAX_LEGS`]).
pub const LAYOUT_VERSION: u64 = {
    let mut h = mix(0xcbf2_9ce4_8422_2325, &[REVISION, MAX_LEGS as u64]);
    h = mix(h, &AGENT_STATE);
    h = mix(h, &KINEMATICS);
    h = mix(h, &LEG_PARAMS);
    h = mix(h, &FAULT_RECORD);
    h = mix(h, &WINDOWS);
    h = mix(h, &ERROR_ACC);
    h = mix(h, &AGENT_METRICS);
    h = mix(h, &HEADER);
    h = mix(h, &SLOT);
    mix(h, &SHARED)
};

// Compile-time layout checks. The wire type is fixed (a robot in another language reads
// it by these offsets); the board types must be padding-free multiples of 8 bytes with
// alignment 8, so that the regions of the mapping stay aligned end to end.
const _: () = {
    assert!(size_of::<AgentState>() == 72 && align_of::<AgentState>() == 8);
    assert!(offset_of!(AgentState, run_id) == 0);
    assert!(offset_of!(AgentState, agent) == 8);
    assert!(offset_of!(AgentState, flags) == 12);
    assert!(offset_of!(AgentState, step) == 16);
    assert!(offset_of!(AgentState, position) == 24);
    assert!(offset_of!(AgentState, velocity) == 48);
    assert!(size_of::<Kinematics>() == 72 && size_of::<AtomicKinematics>() == 72);
    assert!(size_of::<AtomicVec3>() == 24);
    assert!(size_of::<AtomicMetrics>() == size_of::<AgentMetrics>() && size_of::<AgentMetrics>() == 96);
    assert!(size_of::<LegParams>() == 48 && size_of::<AtomicLegParams>() == 48);
    assert!(size_of::<FaultRecord>() == 88);
    assert!(size_of::<Windows>() == 56);
    assert!(size_of::<Header>() == 8 * 23 + 56 + 8 * MAX_LEGS + 24);
    assert!(size_of::<Header>().is_multiple_of(8) && align_of::<Header>() == 8);
    assert!(size_of::<Slot>().is_multiple_of(8) && align_of::<Slot>() == 8);
    assert!(size_of::<Slot>() == 72 + 48 * MAX_LEGS + 72 + 8 * 2 + 8 * 16 + 72 + 96);
    assert!(offset_of!(Slot, services_ready).is_multiple_of(4));
    // The control words come last in the header; the live words after the parameters.
    assert!(offset_of!(Header, budget) == size_of::<Header>() - 24);
    assert!(offset_of!(Slot, status) == 72 + 48 * MAX_LEGS + 72 + 16);
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_version_depends_on_the_layout() {
        // Same words, same version; one offset moved, another one.
        let base = mix(1, &HEADER);
        let mut moved = HEADER;
        moved[5] += 8;
        assert_ne!(base, mix(1, &moved));
        assert_eq!(base, mix(1, &HEADER));
        assert_ne!(LAYOUT_VERSION, 0);
    }
}
