//! Two follower laws of one's own, registered by name for the wavechain harness:
//!
//! - `saturated` (`[law] kind = "saturated"`, `a_max`): the reference law (the paper's,
//!   the bridge law over a lost robot, post-arrival damping) with the acceleration
//!   clipped to `|a| <= a_max` (real actuators), direction kept.
//! - `damped` (`[law] kind = "damped"`, `beta`): the paper's law with relative-velocity
//!   (Kelvin-Voigt) damping `beta` from t = 0 instead of only after arrival, applied as
//!   the kernel's split half-step relaxation (`wavechain_agent::feedback`), one exchange
//!   a step.
//!
//! Both are pure functions of what the robot knows ([`Sensed`]): the simulator and every
//! robot process compute the same numbers bit for bit.

use wavechain_agent::feedback::{damping_weight, Damping};
use wavechain_agent::law::{
    BoxedLaw, Damped, FollowerLaw, LawContext, LawSpec, ReferenceLaw, Registry, Sensed, SpacedLaw,
};
use wavechain_agent::Vec3;

/// The reference law with `|a| <= a_max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saturated {
    pub a_max: f64,
    pub inner: ReferenceLaw,
}

/// `a`, scaled down to norm `a_max` if longer.
pub fn saturate(a: Vec3, a_max: f64) -> Vec3 {
    let n = a.norm();
    if n > a_max {
        a * (a_max / n)
    } else {
        a
    }
}

impl FollowerLaw for Saturated {
    fn acceleration(&self, s: &Sensed) -> Vec3 {
        saturate(self.inner.acceleration(s), self.a_max)
    }
    fn half_step_velocity(&self, s: &Sensed) -> Vec3 {
        self.inner.half_step_velocity(s)
    }
}

fn build_saturated(spec: &LawSpec, cx: &LawContext) -> Result<BoxedLaw, String> {
    let a_max = spec.require("a_max")?;
    if a_max <= 0.0 {
        return Err(format!("law.a_max must be > 0, got {a_max}"));
    }
    if let Some((k, _)) = spec.params.iter().find(|p| p.0 != "a_max") {
        return Err(format!("law `saturated` takes `a_max` only, got `law.{k}`"));
    }
    Ok(Box::new(Saturated { a_max, inner: ReferenceLaw::reference(cx.damping) }))
}

/// The spaced (bridge) law with relative-velocity damping from the first step.
pub type DampedFromStart = Damped<SpacedLaw>;

fn build_damped(spec: &LawSpec, cx: &LawContext) -> Result<BoxedLaw, String> {
    let beta = spec.require("beta")?;
    if beta < 0.0 {
        return Err(format!("law.beta must be >= 0, got {beta}"));
    }
    if let Some((k, _)) = spec.params.iter().find(|p| p.0 != "beta") {
        return Err(format!("law `damped` takes `beta` only, got `law.{k}`"));
    }
    let lambda = damping_weight(beta, cx.n_agents, cx.dt_secs);
    Ok(Box::new(Damped { inner: SpacedLaw, damping: Damping { lambda, from_step: 0 } }))
}

/// The builtin laws and these two.
pub fn registry() -> Registry {
    Registry::builtin().register("saturated", build_saturated).register("damped", build_damped)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_keeps_direction_and_bounds_the_norm() {
        let a = Vec3::new(3.0, 4.0, 0.0);
        assert_eq!(saturate(a, 10.0), a);
        let s = saturate(a, 1.0);
        assert!((s.norm() - 1.0).abs() < 1e-15 && (s.x / s.y - 0.75).abs() < 1e-15, "{s:?}");
    }

    #[test]
    fn factories_refuse_bad_parameters() {
        let r = registry();
        let cx = LawContext { damping: Damping { lambda: 0.0, from_step: u64::MAX }, n_agents: 10, dt_secs: 0.01 };
        assert!(r.build(&LawSpec::new("saturated", vec![]), &cx).is_err());
        assert!(r.build(&LawSpec::new("saturated", vec![("a_max".into(), -1.0)]), &cx).is_err());
        assert!(r.build(&LawSpec::new("saturated", vec![("a_max".into(), 1.0)]), &cx).is_ok());
        assert!(r.build(&LawSpec::new("damped", vec![("beta".into(), 0.01), ("x".into(), 1.0)]), &cx).is_err());
        let e = r.build(&LawSpec::new("nope", vec![]), &cx).err().unwrap_or_default();
        assert!(e.contains("paper, saturated, damped"), "{e}");
    }
}
