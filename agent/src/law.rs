//! The follower's local acceleration law: what a law may know ([`Sensed`]), what it
//! returns (an acceleration, and the half-step velocity the kick starts from), the
//! [`FollowerLaw`] trait, and the laws of the paper as pure functions behind it:
//! [`paper`] (uniform chain), [`spaced`] (a bridge over a lost robot) and
//! post-arrival damping ([`crate::feedback::damp_half_step`]), combined in
//! [`ReferenceLaw`]. The robot kernel ([`crate::robot`]) calls the law; the simulator and
//! every robot process run that kernel, so both compute the same numbers bit for bit.

use crate::Vec3;

/// `K = (c/h)^2` with `h = 1/(N-1)`: leaders sit exactly at `x = 0` and `x = 1`.
pub fn gain(wave_speed: f64, n_agents: usize) -> f64 {
    let h = 1.0 / (n_agents as f64 - 1.0);
    (wave_speed / h) * (wave_speed / h)
}

/// What a follower knows of one neighbour at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourView {
    /// Its position as measured (the last valid one when this step's was lost).
    pub position: Vec3,
    /// Its published velocity of this step (a follower's undamped half-step velocity, a
    /// leader's full-step velocity); `None` when this step's content was lost.
    pub velocity: Option<Vec3>,
    /// Steps since its last valid sample (0: this step's).
    pub staleness: u64,
    /// Link length in units of h (1, or 2 over a lost robot under the bridge policy).
    pub spacing: f64,
}

/// Everything a follower law may use at step k: no IO, no clock, no global state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed {
    pub index: usize,
    pub step: u64,
    pub t_secs: f64,
    /// `h = 1/(N-1)`.
    pub h: f64,
    /// `K = (c/h)^2`.
    pub gain: f64,
    /// The forcing of the leg in charge (a bridged link's forcing when bridged).
    pub forcing: Vec3,
    /// The target point of the leg in charge.
    pub target: Vec3,
    /// Own position `x_k`.
    pub position: Vec3,
    /// Own undamped half-step velocity `v_{k-1/2}` (the kick's starting point).
    pub v_half: Vec3,
    pub left: NeighbourView,
    pub right: NeighbourView,
}

/// A follower's control law. Pure: the same inputs give the same outputs, bit for bit.
pub trait FollowerLaw {
    /// The acceleration `a_k` from the step-k measurements.
    fn acceleration(&self, s: &Sensed) -> Vec3;
    /// The half-step velocity the kick into `v_k` starts from (velocity feedback acts
    /// here, between drift and kick); by default `s.v_half`, unchanged.
    fn half_step_velocity(&self, s: &Sensed) -> Vec3 {
        s.v_half
    }
}

/// `a_j = K ((z_{j+1} - z_j) - (z_j - z_{j-1})) + f_j`.
///
/// Written in relative positions, the only thing a robot without global positioning
/// can measure; `f` is the agent's constant, known to it alone.
#[inline]
pub fn paper(k: f64, left: Vec3, me: Vec3, right: Vec3, f: Vec3) -> Vec3 {
    k * ((right - me) - (me - left)) + f
}

/// The law on a link of uneven spacing (a bridge over a lost robot): the three-point
/// second difference with left / right spacings `nl h`, `nr h`,
/// `K 2/(nl+nr) ((z_r - z)/nr - (z - z_l)/nl) + f`, so the continuum model still holds.
#[inline]
pub fn spaced(k: f64, nl: f64, nr: f64, left: Vec3, me: Vec3, right: Vec3, f: Vec3) -> Vec3 {
    let w = 2.0 / (nl + nr);
    k * w * ((right - me) / nr - (me - left) / nl) + f
}

/// The paper's law on a uniform chain, [`spaced`] on a bridged link, and post-arrival
/// damping of the half-step velocity from `from_step` on (`lambda` = 0: off).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceLaw {
    pub damping: crate::feedback::Damping,
}

impl FollowerLaw for ReferenceLaw {
    #[inline]
    fn acceleration(&self, s: &Sensed) -> Vec3 {
        let (l, r) = (&s.left, &s.right);
        if l.spacing == 1.0 && r.spacing == 1.0 {
            paper(s.gain, l.position, s.position, r.position, s.forcing)
        } else {
            spaced(s.gain, l.spacing, r.spacing, l.position, s.position, r.position, s.forcing)
        }
    }

    #[inline]
    fn half_step_velocity(&self, s: &Sensed) -> Vec3 {
        self.damping.apply(s)
    }
}

/// Forcing that makes the targets an exact equilibrium of [`spaced`].
#[inline]
pub fn forcing_spaced(k: f64, nl: f64, nr: f64, left: [f64; 3], me: [f64; 3], right: [f64; 3]) -> [f64; 3] {
    let (l, m, r) = (Vec3::from(left), Vec3::from(me), Vec3::from(right));
    let w = 2.0 / (nl + nr);
    (-(k * w * ((r - m) / nr - (m - l) / nl))).into()
}

/// Per robot, the forcing with a spacing-2 link on the left, the right, and both sides
/// (zero where the robot two places away does not exist, or for the leaders).
pub fn bridge_forcings(k: f64, targets: &[[f64; 3]]) -> Vec<[[f64; 3]; 3]> {
    let n = targets.len();
    (0..n)
        .map(|j| {
            if j == 0 || j + 1 == n {
                return [[0.0; 3]; 3];
            }
            let at = |i: Option<usize>| i.filter(|&i| i < n).map(|i| targets[i]);
            let (l1, r1, l2, r2) = (at(Some(j - 1)), at(Some(j + 1)), at(j.checked_sub(2)), at(Some(j + 2)));
            let me = targets[j];
            let f = |l: Option<[f64; 3]>, nl, r: Option<[f64; 3]>, nr| match (l, r) {
                (Some(l), Some(r)) => forcing_spaced(k, nl, nr, l, me, r),
                _ => [0.0; 3],
            };
            [f(l2, 2.0, r1, 1.0), f(l1, 1.0, r2, 2.0), f(l2, 2.0, r2, 2.0)]
        })
        .collect()
}

/// Discrete-exact forcing `f_j = -K ((p_{j+1} - p_j) - (p_j - p_{j-1}))`: with it the
/// sampled target points are an exact equilibrium of the chain (no O(h^2) offset).
#[inline]
pub fn forcing(k: f64, left: [f64; 3], me: [f64; 3], right: [f64; 3]) -> [f64; 3] {
    let (l, m, r) = (Vec3::from(left), Vec3::from(me), Vec3::from(right));
    (-(k * ((r - m) - (m - l)))).into()
}

/// Forcing for a whole chain of target points (leaders get zero).
pub fn chain_forcing(k: f64, targets: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let n = targets.len();
    (0..n)
        .map(|j| if j == 0 || j + 1 == n { [0.0; 3] } else { forcing(k, targets[j - 1], targets[j], targets[j + 1]) })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bridged_targets_are_an_exact_equilibrium() {
        let n = 30;
        let k = gain(2.0, n);
        let p: Vec<[f64; 3]> = (0..n).map(|j| [(j as f64 * 0.3).sin(), (j as f64).sqrt(), 0.0]).collect();
        let fb = bridge_forcings(k, &p);
        let v = |i: usize| Vec3::from(p[i]);
        for (j, f) in fb.iter().enumerate().take(n - 2).skip(2) {
            let a = spaced(k, 2.0, 1.0, v(j - 2), v(j), v(j + 1), f[0].into());
            let b = spaced(k, 1.0, 2.0, v(j - 1), v(j), v(j + 2), f[1].into());
            let c = spaced(k, 2.0, 2.0, v(j - 2), v(j), v(j + 2), f[2].into());
            for x in a.iter().chain(&b).chain(&c) {
                assert!(x.abs() < 1e-9, "robot {j}: {a:?} {b:?} {c:?}");
            }
        }
    }

    #[test]
    fn targets_are_an_exact_equilibrium() {
        let n = 50;
        let k = gain(2.0, n);
        let p: Vec<[f64; 3]> = (0..n)
            .map(|j| {
                let x = j as f64 / (n - 1) as f64;
                [x.sin(), (3.0 * x).cos(), x * x]
            })
            .collect();
        let f = chain_forcing(k, &p);
        for j in 1..n - 1 {
            let a = paper(k, p[j - 1].into(), p[j].into(), p[j + 1].into(), f[j].into());
            assert!(a.iter().all(|v| v.abs() < 1e-9), "agent {j}: {a:?}");
        }
    }
}
