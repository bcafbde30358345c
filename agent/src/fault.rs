//! Step-exact faults inside a robot: what it publishes, what it measures, what it applies.
//!
//! The orchestrator expands the scenario's `[[fault]]` tables into per-robot
//! [`FaultRecord`]s on the run board. Each record carries its own RNG seed (the scenario
//! seed split per robot and per fault), so a fault's random draws depend on nothing but
//! the step: the same scenario and seed give the same trajectory bit for bit.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub use crate::protocol::layout::{corrupt, fault_kind as kind, FaultRecord};

/// A finite value no robot can be at: the receive boundary rejects anything beyond
/// [`crate::fault::PLAUSIBLE_ABS`].
pub const ABSURD_VALUE: f64 = 1e300;
/// Largest plausible coordinate or velocity component (length units, per second).
pub const PLAUSIBLE_ABS: f64 = 1e9;

/// SplitMix64: derive independent seeds from (scenario seed, robot, fault).
pub fn split_seed(seed: u64, agent: u64, fault: u64) -> u64 {
    let mut z = seed ^ agent.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ fault.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A robot's faults while it runs.
#[derive(Debug)]
pub struct RobotFaults {
    records: Vec<(FaultRecord, ChaCha8Rng)>,
    /// delay: past published positions/velocities, newest last.
    history: std::collections::VecDeque<([f64; 3], [f64; 3])>,
    max_delay: u64,
    /// Whether any record is sensor noise (asked every step).
    sensor_noise: bool,
}

/// How this robot's outgoing message at a step is altered.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outgoing {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    /// Lose the message to the left / right neighbour.
    pub drop_left: bool,
    pub drop_right: bool,
    /// Crash right after publishing.
    pub crash_after: bool,
}

impl RobotFaults {
    pub fn new(records: &[FaultRecord]) -> RobotFaults {
        let max_delay = records.iter().filter(|r| r.kind == kind::DELAY).map(|r| r.delay_steps).max().unwrap_or(0);
        RobotFaults {
            records: records.iter().map(|r| (*r, ChaCha8Rng::seed_from_u64(r.seed))).collect(),
            history: std::collections::VecDeque::with_capacity(max_delay as usize + 1),
            max_delay,
            sensor_noise: records.iter().any(|r| r.kind == kind::SENSOR_NOISE),
        }
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    fn active(r: &FaultRecord, step: u64) -> bool {
        step >= r.start_step && step <= r.end_step
    }

    /// The message this robot publishes at `step`, given its true state.
    pub fn outgoing(&mut self, step: u64, position: [f64; 3], velocity: [f64; 3]) -> Outgoing {
        let mut out = Outgoing { position, velocity, ..Outgoing::default() };
        if self.records.is_empty() {
            return out;
        }
        if self.max_delay > 0 {
            self.history.push_back((position, velocity));
            while self.history.len() as u64 > self.max_delay + 1 {
                self.history.pop_front();
            }
        }
        for (r, rng) in self.records.iter_mut() {
            match r.kind {
                kind::CRASH if step == r.start_step => out.crash_after = true,
                kind::DELAY if Self::active(r, step) => {
                    // The state of step k - d (or the oldest kept, at the start).
                    let back = (r.delay_steps as usize).min(self.history.len() - 1);
                    let (p, v) = self.history[self.history.len() - 1 - back];
                    out.position = p;
                    out.velocity = v;
                }
                kind::DROP if Self::active(r, step) => {
                    // Two draws a step, one per link, whether or not the robot has that
                    // neighbour: the sequence depends on the step only.
                    out.drop_left |= rng.random::<f64>() < r.p;
                    out.drop_right |= rng.random::<f64>() < r.p;
                }
                kind::CORRUPT if step == r.start_step => {
                    let bad = match r.value {
                        corrupt::INF => f64::INFINITY,
                        corrupt::ABSURD => ABSURD_VALUE,
                        _ => f64::NAN,
                    };
                    out.position = [bad; 3];
                    out.velocity = [bad; 3];
                }
                _ => {}
            }
        }
        out
    }

    /// Whether this robot loses the incoming step-`step` message from a neighbour
    /// (`side` 0 = left, 1 = right) by its own drop fault.
    #[inline]
    pub fn drops_incoming(&mut self, step: u64, side: usize) -> bool {
        if self.records.is_empty() {
            return false;
        }
        let mut lost = false;
        for (r, _) in self.records.iter() {
            if r.kind == kind::DROP && Self::active(r, step) {
                // A stream separate from the outgoing draws, derived per (step, side).
                let mut sub = ChaCha8Rng::seed_from_u64(split_seed(r.seed, step, 2 + side as u64));
                lost |= sub.random::<f64>() < r.p;
            }
        }
        lost
    }

    /// Sensor noise on a relative measurement: returns the measured neighbour position.
    pub fn sense(&mut self, step: u64, me: [f64; 3], neighbour: [f64; 3]) -> [f64; 3] {
        let mut rel: [f64; 3] = std::array::from_fn(|i| neighbour[i] - me[i]);
        for (r, rng) in self.records.iter_mut() {
            if r.kind == kind::SENSOR_NOISE && Self::active(r, step) {
                for (i, c) in rel.iter_mut().enumerate() {
                    let n: f64 = rng.sample(StandardNormal);
                    *c += r.sigma * n + r.bias[i];
                }
            }
        }
        std::array::from_fn(|i| me[i] + rel[i])
    }

    /// Actuator noise on the applied acceleration.
    #[inline]
    pub fn actuate(&mut self, step: u64, mut a: [f64; 3]) -> [f64; 3] {
        if self.records.is_empty() {
            return a;
        }
        for (r, rng) in self.records.iter_mut() {
            if r.kind == kind::ACTUATOR_NOISE && Self::active(r, step) {
                for (i, c) in a.iter_mut().enumerate() {
                    let n: f64 = rng.sample(StandardNormal);
                    *c += r.sigma * n + r.bias[i];
                }
            }
        }
        a
    }

    #[inline]
    pub fn has_sensor_noise(&self) -> bool {
        self.sensor_noise
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(kind: u32) -> FaultRecord {
        FaultRecord {
            kind,
            start_step: 2,
            end_step: 5,
            seed: 7,
            p: 0.5,
            delay_steps: 2,
            sigma: 0.1,
            ..Default::default()
        }
    }

    #[test]
    fn delay_publishes_the_state_of_k_minus_d() {
        let mut f = RobotFaults::new(&[rec(kind::DELAY)]);
        let mut seen = Vec::new();
        for k in 0..8u64 {
            let x = [k as f64; 3];
            seen.push(f.outgoing(k, x, x).position[0]);
        }
        // Steps 2..=5 show the state two steps back; outside the window the truth.
        assert_eq!(seen, vec![0.0, 1.0, 0.0, 1.0, 2.0, 3.0, 6.0, 7.0]);
    }

    #[test]
    fn draws_are_reproducible_and_drop_rate_is_p() {
        let run = || {
            let mut f = RobotFaults::new(&[FaultRecord { end_step: 100_000, ..rec(kind::DROP) }]);
            (0..20_000u64).map(|k| f.outgoing(k, [0.0; 3], [0.0; 3]).drop_left).collect::<Vec<_>>()
        };
        let a = run();
        assert_eq!(a, run());
        let rate = a.iter().skip(2).filter(|d| **d).count() as f64 / (a.len() - 2) as f64;
        assert!((rate - 0.5).abs() < 0.02, "{rate}");
    }

    #[test]
    fn corrupt_and_crash_fire_once() {
        let mut f = RobotFaults::new(&[rec(kind::CORRUPT), FaultRecord { start_step: 4, ..rec(kind::CRASH) }]);
        let o: Vec<Outgoing> = (0..6).map(|k| f.outgoing(k, [1.0; 3], [0.0; 3])).collect();
        assert!(o[2].position[0].is_nan() && o[3].position[0] == 1.0);
        assert!(o[4].crash_after && !o[3].crash_after && !o[5].crash_after);
    }
}
