//! The follower's local acceleration law, the one function every follower process and
//! the in-process simulator call, so both compute the same numbers bit for bit.

/// `K = (c/h)^2` with `h = 1/(N-1)`: leaders sit exactly at `x = 0` and `x = 1`.
pub fn gain(wave_speed: f64, n_agents: usize) -> f64 {
    let h = 1.0 / (n_agents as f64 - 1.0);
    (wave_speed / h) * (wave_speed / h)
}

/// `a_j = K ((z_{j+1} - z_j) - (z_j - z_{j-1})) + f_j`, per dimension.
///
/// Written in relative positions, the only thing a robot without global positioning
/// can measure; `f` is the agent's constant, known to it alone.
#[inline]
pub fn follower_accel(k: f64, left: [f64; 3], me: [f64; 3], right: [f64; 3], f: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| k * ((right[i] - me[i]) - (me[i] - left[i])) + f[i])
}

/// The law on a link of uneven spacing (a bridge over a lost robot): the three-point
/// second difference with left / right spacings `nl h`, `nr h`,
/// `K 2/(nl+nr) ((z_r - z)/nr - (z - z_l)/nl) + f`, so the continuum model still holds.
#[inline]
pub fn follower_accel_spaced(
    k: f64,
    nl: f64,
    nr: f64,
    left: [f64; 3],
    me: [f64; 3],
    right: [f64; 3],
    f: [f64; 3],
) -> [f64; 3] {
    let w = 2.0 / (nl + nr);
    std::array::from_fn(|i| k * w * ((right[i] - me[i]) / nr - (me[i] - left[i]) / nl) + f[i])
}

/// Forcing that makes the targets an exact equilibrium of [`follower_accel_spaced`].
#[inline]
pub fn forcing_spaced(k: f64, nl: f64, nr: f64, left: [f64; 3], me: [f64; 3], right: [f64; 3]) -> [f64; 3] {
    let w = 2.0 / (nl + nr);
    std::array::from_fn(|i| -(k * w * ((right[i] - me[i]) / nr - (me[i] - left[i]) / nl)))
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
    std::array::from_fn(|i| -(k * ((right[i] - me[i]) - (me[i] - left[i]))))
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
        for j in 2..n - 2 {
            let a = follower_accel_spaced(k, 2.0, 1.0, p[j - 2], p[j], p[j + 1], fb[j][0]);
            let b = follower_accel_spaced(k, 1.0, 2.0, p[j - 1], p[j], p[j + 2], fb[j][1]);
            let c = follower_accel_spaced(k, 2.0, 2.0, p[j - 2], p[j], p[j + 2], fb[j][2]);
            for v in a.iter().chain(&b).chain(&c) {
                assert!(v.abs() < 1e-9, "robot {j}: {a:?} {b:?} {c:?}");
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
            let a = follower_accel(k, p[j - 1], p[j], p[j + 1], f[j]);
            assert!(a.iter().all(|v| v.abs() < 1e-9), "agent {j}: {a:?}");
        }
    }
}
