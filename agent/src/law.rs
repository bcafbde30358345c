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
