//! The follower's local acceleration law: what a law may know ([`Sensed`]), what it
//! returns (an acceleration, and the half-step velocity the kick starts from), the
//! [`FollowerLaw`] trait, and the laws of the paper as pure functions behind it:
//! [`paper`] / [`PaperLaw`] (uniform chain), [`spaced`] / [`SpacedLaw`] (a bridge over
//! a lost robot) and post-arrival damping ([`Damped`], [`crate::feedback::Damping`]),
//! combined in [`ReferenceLaw`]. Laws are chosen by name ([`LawSpec`], the scenario's
//! `[law]` table) from a [`Registry`] that a user crate can extend with its own. The robot kernel ([`crate::robot`]) calls the law; the simulator and
//! every robot process run that kernel, so both compute the same numbers bit for bit.

pub use crate::sensed::{NeighbourView, Sensed};
use crate::Vec3;

/// `K = (c/h)^2` with `h = 1/(N-1)`: leaders sit exactly at `x = 0` and `x = 1`.
pub fn gain(wave_speed: f64, n_agents: usize) -> f64 {
    let h = 1.0 / (n_agents as f64 - 1.0);
    (wave_speed / h) * (wave_speed / h)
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
    /// This law as the reference law, if it is that law (the same numbers for every
    /// input): the kernel then calls it directly instead of through the trait object.
    /// A custom law keeps the default, `None`.
    fn as_reference(&self) -> Option<ReferenceLaw> {
        None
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

/// The paper's law on a uniform chain ([`paper`]); it ignores link spacing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PaperLaw;

impl FollowerLaw for PaperLaw {
    #[inline]
    fn acceleration(&self, s: &Sensed) -> Vec3 {
        paper(s.gain, s.left.position, s.position, s.right.position, s.forcing)
    }
}

/// The spaced (bridge) law: [`paper`] on a uniform chain, [`spaced`] on a link bridged
/// over a lost robot, so the continuum model still holds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpacedLaw;

impl FollowerLaw for SpacedLaw {
    #[inline]
    fn acceleration(&self, s: &Sensed) -> Vec3 {
        let (l, r) = (&s.left, &s.right);
        if l.spacing == 1.0 && r.spacing == 1.0 {
            PaperLaw.acceleration(s)
        } else {
            spaced(s.gain, l.spacing, r.spacing, l.position, s.position, r.position, s.forcing)
        }
    }

    /// The reference law without damping (`lambda` = 0 returns `v_half` unchanged, as
    /// this law's default half-step velocity does).
    fn as_reference(&self) -> Option<ReferenceLaw> {
        Some(ReferenceLaw::reference(crate::feedback::Damping { lambda: 0.0, from_step: u64::MAX }))
    }
}

/// Post-arrival damping ([`crate::feedback::Damping`]) around any law: the inner law's
/// acceleration, the damped half-step velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damped<L> {
    pub inner: L,
    pub damping: crate::feedback::Damping,
}

impl<L: FollowerLaw> FollowerLaw for Damped<L> {
    #[inline]
    fn acceleration(&self, s: &Sensed) -> Vec3 {
        self.inner.acceleration(s)
    }

    #[inline]
    fn half_step_velocity(&self, s: &Sensed) -> Vec3 {
        self.damping.apply(s)
    }

    /// The reference law if the inner law's acceleration is the reference one (only
    /// the inner law's acceleration is used here; the damping is this wrapper's).
    fn as_reference(&self) -> Option<ReferenceLaw> {
        self.inner.as_reference().map(|_| ReferenceLaw::reference(self.damping))
    }
}

/// The reference law (`[law] kind = "paper"`, the default): the paper's law on a
/// uniform chain, [`spaced`] on a bridged link, and post-arrival damping of the
/// half-step velocity from `from_step` on (`lambda` = 0: off).
pub type ReferenceLaw = Damped<SpacedLaw>;

impl ReferenceLaw {
    pub fn reference(damping: crate::feedback::Damping) -> ReferenceLaw {
        Damped { inner: SpacedLaw, damping }
    }
}

/// A boxed law as the kernel holds it.
pub type BoxedLaw = Box<dyn FollowerLaw + Send + Sync>;

/// Which law a run's followers apply: a registered name and its numeric parameters
/// (the scenario's `[law]` table). Its text form (`saturated a_max=2.5`) goes on every
/// robot's spawn line, and its [`LawSpec::id`] on the run board.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LawSpec {
    pub kind: String,
    /// Sorted by name.
    pub params: Vec<(String, f64)>,
}

impl LawSpec {
    /// The reference law, `paper`, without parameters.
    pub fn reference() -> LawSpec {
        LawSpec { kind: REFERENCE.into(), params: Vec::new() }
    }

    pub fn new(kind: &str, mut params: Vec<(String, f64)>) -> LawSpec {
        params.sort_by(|a, b| a.0.cmp(&b.0));
        LawSpec { kind: kind.into(), params }
    }

    /// A parameter's value.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.params.iter().find(|p| p.0 == name).map(|p| p.1)
    }

    /// A parameter, or a clear complaint naming it.
    pub fn require(&self, name: &str) -> Result<f64, String> {
        self.get(name).ok_or_else(|| format!("law `{}` needs the parameter `law.{name}`", self.kind))
    }

    /// `kind name=value ...` (values in Rust's shortest round-trip form: exact).
    pub fn to_text(&self) -> String {
        let mut s = self.kind.clone();
        for (k, v) in &self.params {
            s.push_str(&format!(" {k}={v:?}"));
        }
        s
    }

    pub fn parse(text: &str) -> Result<LawSpec, String> {
        let mut words = text.split_whitespace();
        let kind = words.next().ok_or("an empty law")?;
        let mut params = Vec::new();
        for w in words {
            let (k, v) = w.split_once('=').ok_or_else(|| format!("law parameter `{w}` is not NAME=VALUE"))?;
            let v: f64 = v.parse().map_err(|e| format!("law parameter `{k}`: {e}"))?;
            params.push((k.to_string(), v));
        }
        Ok(LawSpec::new(kind, params))
    }

    /// FNV-1a of the text form: on the run board, checked by every robot.
    pub fn id(&self) -> u64 {
        self.to_text().bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
    }
}

/// The name of the reference law.
pub const REFERENCE: &str = "paper";

/// What a law is built with besides its own parameters: the run's post-arrival damping
/// (a law may wrap itself in [`Damped`] to keep it, or ignore it), the chain's length
/// and the step (for laws whose weights depend on them, e.g.
/// [`crate::feedback::damping_weight`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawContext {
    pub damping: crate::feedback::Damping,
    pub n_agents: usize,
    pub dt_secs: f64,
}

/// Builds a law from its parameters, or says which parameter is wrong.
pub type LawFactory = fn(&LawSpec, &LawContext) -> Result<BoxedLaw, String>;

/// The laws a binary knows, by name: the reference one (`paper`) always, and whatever
/// a user crate registers before it calls the CLI (`wavechain::cli::main_with`). The
/// orchestrator builds the simulator's laws from it and every robot process its own:
/// the same factory, the same law, bit for bit.
#[derive(Clone)]
pub struct Registry {
    laws: Vec<(&'static str, LawFactory)>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl Default for Registry {
    fn default() -> Self {
        Registry::builtin()
    }
}

fn build_reference(spec: &LawSpec, cx: &LawContext) -> Result<BoxedLaw, String> {
    if let Some((k, _)) = spec.params.first() {
        return Err(format!("law `paper` takes no parameters, got `law.{k}`"));
    }
    Ok(Box::new(ReferenceLaw::reference(cx.damping)))
}

impl Registry {
    /// The reference law only.
    pub fn builtin() -> Registry {
        Registry { laws: vec![(REFERENCE, build_reference as LawFactory)] }
    }

    /// Add (or replace) a law under `name`.
    pub fn register(mut self, name: &'static str, factory: LawFactory) -> Registry {
        self.laws.retain(|l| l.0 != name);
        self.laws.push((name, factory));
        self
    }

    /// The registered names, in order of registration.
    pub fn names(&self) -> Vec<&'static str> {
        self.laws.iter().map(|l| l.0).collect()
    }

    pub fn contains(&self, name: &str) -> bool {
        self.laws.iter().any(|l| l.0 == name)
    }

    /// The law `spec` names, built; an unknown name or a bad parameter is an error that
    /// lists what is known.
    pub fn build(&self, spec: &LawSpec, cx: &LawContext) -> Result<BoxedLaw, String> {
        let f = self
            .laws
            .iter()
            .find(|l| l.0 == spec.kind)
            .map(|l| l.1)
            .ok_or_else(|| format!("unknown law `{}`: this binary knows {}", spec.kind, self.names().join(", ")))?;
        f(spec, cx)
    }
}

static INSTALLED: std::sync::OnceLock<Registry> = std::sync::OnceLock::new();

/// Install this binary's law registry (once, first thing in `main`); later calls are
/// ignored. Without it the builtin registry is in force.
pub fn install(registry: Registry) {
    let _ = INSTALLED.set(registry);
}

/// The installed law registry (the builtin one if none was installed).
pub fn registry() -> &'static Registry {
    INSTALLED.get_or_init(Registry::builtin)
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
