//! The wire message: the one payload type robots exchange.
//!
//! Every process of a run (orchestrator, leaders, followers, recorders) must use *these*
//! definitions: iceoryx2 compares the payload's type name, size and alignment when a port
//! connects and refuses a mismatch (`IncompatibleTypes`). The type name is set explicitly
//! with `#[type_name(..)]` so that it does not depend on the crate path of the binary.

use core::ops::RangeInclusive;

use iceoryx2::prelude::ZeroCopySend;

/// Bits of [`AgentState::flags`].
pub mod flags {
    /// The sender marks the sample as not trustworthy (e.g. a fault was injected, or its own
    /// inputs were rejected). Receivers reject it like a non-finite sample.
    pub const CORRUPT: u32 = 1;
    /// A drop fault lost this step's message on the link to the sender's left (right)
    /// neighbour: that receiver takes the step as arrived but its content as lost.
    pub const DROP_LEFT: u32 = 2;
    pub const DROP_RIGHT: u32 = 4;
    /// A step sent again after a bridge handshake: its earlier copy went to a robot that
    /// is gone; a receiver that already has the step keeps it.
    pub const REPUBLISHED: u32 = 8;
    /// All bits that have a meaning today; the others are spare and must be zero.
    pub const KNOWN: u32 = CORRUPT | DROP_LEFT | DROP_RIGHT | REPUBLISHED;
}

/// The state a robot publishes once per step: fixed size, `repr(C)`, no pointers.
///
/// Layout (64-bit, no padding): run_id @0, agent @8, flags @12, step @16, position @24,
/// velocity @48; 72 bytes, alignment 8.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("wavechain::AgentState")]
pub struct AgentState {
    /// Identifies the run; a sample of another run is rejected.
    pub run_id: u64,
    /// Index of the robot that published this sample.
    pub agent: u32,
    /// Bit set of [`flags`].
    pub flags: u32,
    /// The step this state belongs to (state at time `step * dt`).
    pub step: u64,
    /// Position (x, y, z).
    pub position: [f64; 3],
    /// Velocity (x, y, z).
    pub velocity: [f64; 3],
}

/// Why a received sample was not accepted. The caller counts rejects; a rejected sample
/// is never fed into the law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// `run_id` differs from the run this process belongs to.
    WrongRun,
    /// `agent` is not the neighbour the sample was expected from.
    WrongAgent,
    /// `step` is outside the range the caller expects.
    WrongStep,
    /// A position or velocity component is NaN or infinite, or the sender flagged the
    /// sample as [`flags::CORRUPT`].
    NonFinite,
}

impl core::fmt::Display for Reject {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Reject::WrongRun => "wrong run id",
            Reject::WrongAgent => "wrong agent index",
            Reject::WrongStep => "unexpected step",
            Reject::NonFinite => "non-finite or corrupt state",
        })
    }
}

impl std::error::Error for Reject {}

impl AgentState {
    /// A state of `agent` at `step` with zero flags.
    pub fn new(run_id: u64, agent: u32, step: u64, position: [f64; 3], velocity: [f64; 3]) -> Self {
        Self { run_id, agent, flags: 0, step, position, velocity }
    }

    /// True when every position and velocity component is finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().chain(&self.velocity).all(|v| v.is_finite())
    }

    /// True when the sender set [`flags::CORRUPT`].
    pub fn is_corrupt(&self) -> bool {
        self.flags & flags::CORRUPT != 0
    }

    /// Checks a received sample before it may be used: same run, from the expected
    /// neighbour, a step in `expected_steps`, finite and not flagged corrupt.
    /// The checks run in that order, so the first failing one is reported.
    pub fn validate(
        &self,
        run_id: u64,
        expected_agent: u32,
        expected_steps: RangeInclusive<u64>,
    ) -> Result<(), Reject> {
        if self.run_id != run_id {
            return Err(Reject::WrongRun);
        }
        if self.agent != expected_agent {
            return Err(Reject::WrongAgent);
        }
        if !expected_steps.contains(&self.step) {
            return Err(Reject::WrongStep);
        }
        if !self.is_finite() || self.is_corrupt() {
            return Err(Reject::NonFinite);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> AgentState {
        AgentState::new(7, 3, 10, [1.0, 2.0, 3.0], [0.0, -1.0, 0.5])
    }

    #[test]
    fn layout_is_fixed() {
        assert_eq!(core::mem::size_of::<AgentState>(), 72);
        assert_eq!(core::mem::align_of::<AgentState>(), 8);
        // SAFETY: `type_name` only returns the derive's `#[type_name]` string; it is unsafe
        // because a wrong name would let iceoryx2 map another type, and this reads it only.
        let name = unsafe { <AgentState as ZeroCopySend>::type_name() };
        assert_eq!(name, "wavechain::AgentState");
    }

    #[test]
    fn validate_accepts_good_sample() {
        assert_eq!(sample().validate(7, 3, 10..=10), Ok(()));
        assert_eq!(sample().validate(7, 3, 9..=11), Ok(()));
    }

    #[test]
    fn validate_rejects_in_order() {
        let s = sample();
        assert_eq!(s.validate(8, 3, 10..=10), Err(Reject::WrongRun));
        assert_eq!(s.validate(7, 4, 10..=10), Err(Reject::WrongAgent));
        assert_eq!(s.validate(7, 3, 11..=12), Err(Reject::WrongStep));
        let mut nan = s;
        nan.velocity[2] = f64::NAN;
        assert!(!nan.is_finite());
        assert_eq!(nan.validate(7, 3, 10..=10), Err(Reject::NonFinite));
        let mut inf = s;
        inf.position[0] = f64::NEG_INFINITY;
        assert_eq!(inf.validate(7, 3, 10..=10), Err(Reject::NonFinite));
        let mut corrupt = s;
        corrupt.flags |= flags::CORRUPT;
        assert!(corrupt.is_finite());
        assert_eq!(corrupt.validate(7, 3, 10..=10), Err(Reject::NonFinite));
        // wrong run wins over everything else
        assert_eq!(nan.validate(1, 0, 0..=0), Err(Reject::WrongRun));
    }
}
