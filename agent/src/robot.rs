//! The robot kernel: one robot's whole step, the one copy of it. The in-process
//! simulator (`wavechain::sim`) steps a `Vec<Robot>`; every robot process
//! ([`crate::process`]) steps one; both feed it the same messages in the same order, so
//! the runtime reproduces the simulator bit for bit by construction.
//!
//! A step k of robot j, in order:
//!
//! ```text
//! outgoing(k):  (k > 0) follower: drift from step k-1      x_k, v_{k-1/2}
//!                       absorbing right leader: its own step from x_{k-1} and its
//!                       neighbour's x_{k-1}, from the switch step on
//!                       replaying leader: its plan at step k
//!               step-exact faults on the message (delay, corrupt, drop flags, crash)
//!               -> AgentState (followers publish v_{k-1/2}, leaders v_k)
//! admit(side, sample):   the receiver's own checks (drop flags and faults, finite,
//!                        plausible); what fails is counted and never reaches the law
//! complete(k, left, right):
//!               measure: this step's neighbour positions, or the last valid ones (stale)
//!               sensor noise on the relative measurements
//!               law: a_k from the leg in charge at k-1 (the bridge law when bridged),
//!                    actuator noise
//!               half-step velocity feedback (post-arrival damping), kick into v_k
//!               leg switch: at a hand-over the acceleration the next drift uses is the
//!                    new leg's
//!               metrics against the target of the leg in charge at k
//! ```
//!
//! The kernel does no IO and reads no clock: the process around it waits, receives,
//! validates the wire fields (run, sender, step), and writes the board.

use crate::fault::{RobotFaults, PLAUSIBLE_ABS};
use crate::feedback::{absorbing_step, Damping, Settings};
use crate::integrate::{drift, kick, Kinematics, State};
use crate::law::{BoxedLaw, FollowerLaw, NeighbourView, ReferenceLaw, Sensed};
use crate::message::{flags, AgentState};
use crate::metrics::{AgentMetrics, Windows};
use crate::protocol::layout::{FaultRecord, LegParams};
use crate::Vec3;

/// Index of the left neighbour's side.
pub const LEFT: usize = 0;
/// Index of the right neighbour's side.
pub const RIGHT: usize = 1;

/// A leader replays its plan (or, the right one, absorbs); a follower applies the law.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Leader { side: usize },
    Follower,
}

impl Role {
    pub fn of(index: usize, n_agents: usize) -> Role {
        if index == 0 {
            Role::Leader { side: LEFT }
        } else if index + 1 == n_agents {
            Role::Leader { side: RIGHT }
        } else {
            Role::Follower
        }
    }
}

/// Everything a robot starts with (from the run board, or from the simulator's setup).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotParams {
    pub run_id: u64,
    pub index: usize,
    pub n_agents: usize,
    pub dt_secs: f64,
    /// `K = (c/h)^2`.
    pub gain: f64,
    pub windows: Windows,
    /// The step-0 state (a leader's: its plan at step 0).
    pub start: Kinematics,
    /// Per leg, in order: the step it takes over at (leg 0 at 0) and this robot's
    /// forcing and target. At least one.
    pub legs: Vec<(u64, LegParams)>,
    /// Forcing for bridged links: spacing 2 on the left, on the right, on both.
    pub bridge_forcing: [[f64; 3]; 3],
    pub feedback: Settings,
    /// This robot's step-exact faults.
    pub faults: Vec<FaultRecord>,
}

impl RobotParams {
    /// What a law is built with besides its parameters (the run's post-arrival damping).
    pub fn law_context(&self) -> crate::law::LawContext {
        crate::law::LawContext {
            damping: Damping { lambda: self.feedback.damping_weight, from_step: self.feedback.from_step },
            n_agents: self.n_agents,
            dt_secs: self.dt_secs,
        }
    }
}

/// What a robot counted of its neighbours' samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Refused: wrong run, sender or step (counted by the process), not finite, not
    /// plausible, flagged corrupt.
    pub rejected: u64,
    /// Steps at which a neighbour's content was unusable and its last valid one was used.
    pub stale: u64,
    /// Lost to a drop fault (the sender's or this robot's).
    pub dropped: u64,
}

/// What a robot publishes at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Published {
    pub msg: AgentState,
    /// A crash fault: the robot dies right after publishing.
    pub crash_after: bool,
}

/// Whether a sample's content may reach the law: finite, plausible, not flagged corrupt.
#[inline]
pub fn usable(s: &AgentState) -> bool {
    (s.flags & flags::CORRUPT == 0) & plausible(&s.position) & plausible(&s.velocity)
}

/// The content part of [`usable`]: every component finite and plausible.
/// `|v| <= PLAUSIBLE_ABS` is false for NaN and the infinities: one test a component,
/// all three without branching.
#[inline(always)]
pub fn plausible(v: &[f64; 3]) -> bool {
    (v[0].abs() <= PLAUSIBLE_ABS) & (v[1].abs() <= PLAUSIBLE_ABS) & (v[2].abs() <= PLAUSIBLE_ABS)
}

/// `acc + |v|`, componentwise: how the sums [`plausible_by_sum`] screens are made.
#[inline(always)]
pub fn add_abs(acc: [f64; 3], v: &[f64; 3]) -> [f64; 3] {
    [acc[0] + v[0].abs(), acc[1] + v[1].abs(), acc[2] + v[2].abs()]
}

/// Whether `sums`, the absolute values of some vectors' components added up from 0 (with
/// [`add_abs`], in any order), show every one of those vectors [`plausible`] without
/// testing each: `true` only if all are. Why it holds: a sum of non-negative terms rounded
/// to nearest never falls below any of its terms (each addition is monotone and `a + b >=
/// a` for `b >= 0`), so every `|component|` is at most the total; and a NaN or an infinity
/// anywhere makes the total NaN or infinite, which fails the test. `false` says nothing:
/// test each vector. Why: a chain stepped in one loop (the simulator's nominal chain)
/// tests every state it publishes; running sums are floating-point reductions the compiler
/// keeps in order, and so leave the loop scalar, where the `&` of the tests was vectorised
/// across agents at the cost of shuffling their `[f64; 3]`s into lanes.
#[inline(always)]
pub fn plausible_by_sum(sums: [f64; 3]) -> bool {
    sums[0] + sums[1] + sums[2] <= PLAUSIBLE_ABS
}

/// A robot's constants as its law sees them; [`LawFrame::sensed`] puts a step's
/// [`Sensed`] together.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawFrame {
    pub index: usize,
    pub dt: f64,
    /// `h = 1/(N-1)`.
    pub h: f64,
    /// `K = (c/h)^2`.
    pub gain: f64,
}

impl LawFrame {
    pub fn new(index: usize, n_agents: usize, dt_secs: f64, gain: f64) -> LawFrame {
        LawFrame { index, dt: dt_secs, h: 1.0 / (n_agents as f64 - 1.0), gain }
    }

    /// What the law knows at step k (the one place a [`Sensed`] is made): `forcing` of
    /// the leg in charge at k-1 (or of the bridged link), `target` of the leg at k (see
    /// [`step_legs`]), own position `x_k` and undamped half-step velocity, the neighbours.
    #[inline(always)]
    pub fn sensed(
        &self,
        k: u64,
        forcing: Vec3,
        target: Vec3,
        me: Vec3,
        v_half: Vec3,
        nb: [NeighbourView; 2],
    ) -> Sensed {
        Sensed {
            index: self.index,
            step: k,
            t_secs: k as f64 * self.dt,
            h: self.h,
            gain: self.gain,
            forcing,
            target,
            position: me,
            v_half,
            left: nb[LEFT],
            right: nb[RIGHT],
        }
    }
}

/// The legs of step k, `(leg in charge at k-1, leg in charge at k)`, from `leg_at`: the
/// kick into `v_k` uses the first's forcing, the accounting the second's target, and when
/// they differ (a hand-over at k) the acceleration kept for the next drift is the
/// second's ([`complete_follower`]).
#[inline(always)]
pub fn step_legs(k: u64, leg_at: impl Fn(u64) -> usize) -> (usize, usize) {
    (leg_at(k.saturating_sub(1)), leg_at(k))
}

/// A follower's completion of step k from what it measured (`s`), the one copy of it:
/// the law's acceleration `a_k`, through `actuate` (actuator faults; the identity
/// without), the kick into `v_k` (k > 0; `v` is kept at step 0) from `damped` if the
/// caller sub-stepped the damping, else from the law's half-step velocity, and at a
/// hand-over (`next_forcing`: the new leg's forcing) the acceleration the next drift
/// uses. Returns `(v_k, a)`.
#[inline(always)]
pub fn complete_follower<L: FollowerLaw + ?Sized>(
    law: &L,
    s: &Sensed,
    v: Vec3,
    dt: f64,
    damped: Option<Vec3>,
    actuate: impl FnOnce(Vec3) -> Vec3,
    next_forcing: Option<Vec3>,
) -> (Vec3, Vec3) {
    let a = actuate(law.acceleration(s));
    let v = if s.step > 0 { kick(damped.unwrap_or_else(|| law.half_step_velocity(s)), a, dt) } else { v };
    let kept = match next_forcing {
        None => a,
        Some(forcing) => law.acceleration(&Sensed { forcing, ..*s }),
    };
    (v, kept)
}

/// The law as the kernel calls it: the reference law directly (its calls inline into the
/// step), any other law through its trait object. Both are the same code as the law's
/// own [`FollowerLaw`] methods, so the numbers do not depend on the dispatch.
enum KernelLaw {
    Reference(ReferenceLaw),
    Custom(BoxedLaw),
}

impl KernelLaw {
    fn new(law: BoxedLaw) -> KernelLaw {
        match law.as_reference() {
            Some(r) => KernelLaw::Reference(r),
            None => KernelLaw::Custom(law),
        }
    }
}

impl FollowerLaw for KernelLaw {
    #[inline(always)]
    fn acceleration(&self, s: &Sensed) -> Vec3 {
        match self {
            KernelLaw::Reference(l) => l.acceleration(s),
            KernelLaw::Custom(l) => l.acceleration(s),
        }
    }

    #[inline(always)]
    fn half_step_velocity(&self, s: &Sensed) -> Vec3 {
        match self {
            KernelLaw::Reference(l) => l.half_step_velocity(s),
            KernelLaw::Custom(l) => l.half_step_velocity(s),
        }
    }
}

/// One robot's state and step. The kernel's code is compiled once, in this crate,
/// whoever steps it; the follower law is chosen at run time (the reference law is
/// called directly, any other through its trait object).
pub struct Robot {
    law: KernelLaw,
    role: Role,
    frame: LawFrame,
    run_id: u64,
    windows: Windows,
    legs: Vec<(u64, LegParams)>,
    /// Whether this robot has any step-exact fault (else the fault hooks are skipped).
    faulty: bool,
    /// What a nominal follower's step does not touch, out of the way of what it does:
    /// a chain of robots stepped in one loop (the simulator) keeps its working set small.
    cold: Box<Cold>,
    state: State,
    /// A follower's undamped half-step velocity `v_{k-1/2}` (what it publishes).
    v_half: Vec3,
    metrics: AgentMetrics,
    counters: Counters,
    /// Whether there is a neighbour on each side.
    has: [bool; 2],
    /// Link lengths in units of h (2 on a side bridged over a lost robot).
    spacing: [f64; 2],
    /// Each neighbour's last valid position and its step (the hold value).
    last_valid: [Option<(u64, Vec3)>; 2],
    /// The left neighbour's position as last measured (the absorbing leader steps from it).
    left_seen: Vec3,
}

/// The rarely used part of a [`Robot`].
struct Cold {
    bridge_forcing: [Vec3; 3],
    feedback: Settings,
    faults: RobotFaults,
    /// What the last [`Robot::sense`] measured (for the damping sub-steps and
    /// [`Robot::finish`]; [`Robot::complete`] measures into a local).
    sensed: Sensed,
}

impl std::fmt::Debug for Robot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Robot")
            .field("index", &self.frame.index)
            .field("role", &self.role)
            .field("state", &self.state)
            .finish()
    }
}

impl Robot {
    /// A robot with the reference law (the paper's, bridged, damped after arrival).
    pub fn new(p: RobotParams) -> Robot {
        let damping = Damping { lambda: p.feedback.damping_weight, from_step: p.feedback.from_step };
        Robot::with_law(p, Box::new(ReferenceLaw::reference(damping)))
    }

    pub fn with_law(p: RobotParams, law: BoxedLaw) -> Robot {
        let state = State::from(p.start);
        let frame = LawFrame::new(p.index, p.n_agents, p.dt_secs, p.gain);
        let h = frame.h;
        let none = NeighbourView { position: state.x, velocity: None, staleness: 0, spacing: 1.0 };
        let mut legs = p.legs;
        if legs.is_empty() {
            legs.push((0, LegParams::default()));
        }
        Robot {
            law: KernelLaw::new(law),
            left_seen: state.x,
            role: Role::of(p.index, p.n_agents),
            frame,
            run_id: p.run_id,
            windows: p.windows,
            faulty: !p.faults.is_empty(),
            cold: Box::new(Cold {
                bridge_forcing: p.bridge_forcing.map(Vec3::from),
                feedback: p.feedback,
                faults: RobotFaults::new(&p.faults),
                sensed: Sensed {
                    index: p.index,
                    step: 0,
                    t_secs: 0.0,
                    h,
                    gain: p.gain,
                    forcing: legs[0].1.forcing.into(),
                    target: legs[0].1.target.into(),
                    position: state.x,
                    v_half: state.v,
                    left: none,
                    right: none,
                },
            }),
            legs,
            v_half: state.v,
            state,
            metrics: AgentMetrics::new(),
            counters: Counters::default(),
            has: [p.index > 0, p.index + 1 < p.n_agents],
            spacing: [1.0, 1.0],
            last_valid: [None, None],
        }
    }

    #[inline]
    pub fn role(&self) -> Role {
        self.role
    }
    pub fn index(&self) -> usize {
        self.frame.index
    }
    /// The state of the last completed step (`x_k`, `v_k`, `a_k`).
    #[inline]
    pub fn state(&self) -> Kinematics {
        self.state.into()
    }
    pub fn metrics(&self) -> &AgentMetrics {
        &self.metrics
    }
    pub fn counters(&self) -> Counters {
        self.counters
    }
    /// A sample refused at the wire (wrong run, sender or step).
    pub fn count_rejected(&mut self) {
        self.counters.rejected += 1;
    }
    /// A step at which a neighbour's state was not fresh (paced mode).
    pub fn count_stale(&mut self) {
        self.counters.stale += 1;
    }

    /// The leg in charge at `step` (the last one whose hand-over is at or before it).
    #[inline]
    pub fn leg_at(&self, step: u64) -> usize {
        if self.legs.len() == 1 {
            return 0;
        }
        self.legs.iter().rposition(|l| l.0 <= step).unwrap_or(0)
    }

    /// Legs this robot knows.
    pub fn n_legs(&self) -> usize {
        self.legs.len()
    }

    /// Legs added while the chain runs (a served run): each one's hand-over step (after
    /// the last known one's) and this robot's forcing and target. Only before the robot
    /// computes the first new hand-over step.
    pub fn add_legs(&mut self, legs: Vec<(u64, LegParams)>) {
        self.legs.extend(legs);
    }

    /// Bridge policy: from now on the neighbour on `side` is robot `other` (over a lost
    /// one): the link is `|other - index|` long, and the law becomes the spaced one.
    pub fn bridge(&mut self, side: usize, other: usize) {
        self.spacing[side] = other.abs_diff(self.frame.index) as f64;
    }

    /// Step k's message. For k > 0 this first moves the robot from step k-1 to step k:
    /// a follower drifts, the absorbing leader steps, a replaying leader takes its plan's
    /// step-k state from `replay` (called only then).
    pub fn outgoing(&mut self, k: u64, replay: impl FnOnce() -> Kinematics) -> Published {
        if k > 0 {
            match self.role {
                Role::Follower => (self.state.x, self.v_half) = drift(&self.state, self.frame.dt),
                // From its own and its neighbour's step-(k-1) positions only, once step
                // k-1 >= the switch step.
                Role::Leader { side: RIGHT } if self.cold.feedback.absorbing && k > self.cold.feedback.from_step => {
                    let fb = &self.cold.feedback;
                    let left = self.left_seen;
                    self.state = absorbing_step(fb.c_over_h, self.frame.dt, &self.state, left, fb.absorb_offset.into());
                }
                Role::Leader { .. } => self.state = replay().into(),
            }
        }
        let velocity = match self.role {
            Role::Leader { .. } => self.state.v,
            Role::Follower => self.v_half,
        };
        if !self.faulty {
            let msg = AgentState::new(self.run_id, self.frame.index as u32, k, self.state.x.into(), velocity.into());
            return Published { msg, crash_after: false };
        }
        let out = self.cold.faults.outgoing(k, self.state.x.into(), velocity.into());
        let mut msg = AgentState::new(self.run_id, self.frame.index as u32, k, out.position, out.velocity);
        if out.drop_left {
            msg.flags |= flags::DROP_LEFT;
        }
        if out.drop_right {
            msg.flags |= flags::DROP_RIGHT;
        }
        Published { msg, crash_after: out.crash_after }
    }

    /// The content of a neighbour's sample (on `side`) that passed the wire checks, or
    /// `None` when it is lost to a drop (counted `dropped`) or unusable (`rejected`).
    pub fn admit(&mut self, side: usize, sample: &AgentState) -> Option<AgentState> {
        self.admits(side, sample).then_some(*sample)
    }

    /// [`Robot::admit`] without the copy: whether the sample's content may reach the law.
    #[inline]
    pub fn admits(&mut self, side: usize, sample: &AgentState) -> bool {
        // The sender flags the link to its right neighbour for our left side, and vice versa.
        let drop_flag = if side == LEFT { flags::DROP_RIGHT } else { flags::DROP_LEFT };
        if sample.flags & drop_flag != 0 || (self.faulty && self.cold.faults.drops_incoming(sample.step, side)) {
            self.counters.dropped += 1;
            return false;
        }
        if !usable(sample) {
            self.counters.rejected += 1;
            return false;
        }
        true
    }

    /// Complete step k from this step's usable neighbour content (`None`: lost, dropped,
    /// rejected, or the neighbour is gone: the last valid state is held).
    #[inline]
    pub fn complete(&mut self, k: u64, left: Option<&AgentState>, right: Option<&AgentState>) -> Kinematics {
        let s = self.measure(k, left, right);
        self.finish_with(&s, k, None)
    }

    /// The first half of [`Robot::complete`]: measure the neighbours (kept for
    /// [`Robot::half_step_velocity`], [`Robot::damp_again`] and [`Robot::finish`]).
    pub fn sense(&mut self, k: u64, left: Option<&AgentState>, right: Option<&AgentState>) {
        self.cold.sensed = self.measure(k, left, right);
    }

    /// What the law knows at step k: this step's neighbour content or the held one,
    /// the leg's forcing and target, sensor noise.
    #[inline]
    fn measure(&mut self, k: u64, left: Option<&AgentState>, right: Option<&AgentState>) -> Sensed {
        let me = self.state.x;
        let mut view = [NeighbourView { position: me, velocity: None, staleness: 0, spacing: 1.0 }; 2];
        for (s, heard) in [left, right].into_iter().enumerate() {
            view[s].spacing = self.spacing[s];
            if !self.has[s] {
                continue;
            }
            match heard {
                Some(m) => {
                    let p = Vec3::from(m.position);
                    self.last_valid[s] = Some((k, p));
                    view[s] = NeighbourView::heard(p, m.velocity.into(), self.spacing[s]);
                }
                None => {
                    // Hold the last valid position (before any valid one: zero offset).
                    self.counters.stale += 1;
                    view[s].position = self.last_valid[s].map_or(me, |v| v.1);
                    view[s].staleness = self.last_valid[s].map_or(k + 1, |v| k - v.0);
                }
            }
        }
        let (leg_prev, leg_now) = step_legs(k, |k| self.leg_at(k));
        // The kick into v_k uses the forcing of the leg in charge at k-1 (at a hand-over
        // the acceleration kept for the next drift is the new leg's, in `finish`).
        let forcing = match (self.spacing[LEFT] > 1.0, self.spacing[RIGHT] > 1.0) {
            (false, false) => self.legs[leg_prev].1.forcing.into(),
            // Bridged over a lost neighbour (the bridge policy refuses legs).
            (true, false) => self.cold.bridge_forcing[0],
            (false, true) => self.cold.bridge_forcing[1],
            (true, true) => self.cold.bridge_forcing[2],
        };
        let mut sensed = self.frame.sensed(k, forcing, self.legs[leg_now].1.target.into(), me, self.v_half, view);
        if self.role == Role::Follower && self.faulty && self.cold.faults.has_sensor_noise() {
            let noisy = |f: &mut RobotFaults, nb: Vec3| Vec3::from(f.sense(k, me.into(), nb.into()));
            sensed.left.position = noisy(&mut self.cold.faults, view[LEFT].position);
            sensed.right.position = noisy(&mut self.cold.faults, view[RIGHT].position);
        }
        self.left_seen = sensed.left.position;
        sensed
    }

    /// The law's half-step velocity from what [`Robot::sense`] measured (the first
    /// damping sub-step, from this step's messages).
    pub fn half_step_velocity(&self) -> Vec3 {
        self.law.half_step_velocity(&self.cold.sensed)
    }

    /// A further damping sub-step (simulator only: each is one more velocity exchange),
    /// from the neighbours' velocities after the previous one.
    pub fn damp_again(&self, left: Vec3, me: Vec3, right: Vec3) -> Vec3 {
        let mut s = self.cold.sensed;
        (s.v_half, s.left.velocity, s.right.velocity) = (me, Some(left), Some(right));
        self.law.half_step_velocity(&s)
    }

    /// The second half of [`Robot::complete`]: law, kick, leg switch, metrics.
    /// `v_half`: the damped half-step velocity if the caller sub-stepped it, else the
    /// law's own ([`Robot::half_step_velocity`]).
    pub fn finish(&mut self, k: u64, v_half: Option<Vec3>) -> Kinematics {
        let s = self.cold.sensed;
        self.finish_with(&s, k, v_half)
    }

    #[inline]
    fn finish_with(&mut self, sensed: &Sensed, k: u64, v_half: Option<Vec3>) -> Kinematics {
        debug_assert_eq!(sensed.step, k, "finish the step that was sensed");
        let (leg_prev, leg_now) = step_legs(k, |k| self.leg_at(k));
        if self.role == Role::Follower {
            let next_forcing = (leg_now != leg_prev).then(|| Vec3::from(self.legs[leg_now].1.forcing));
            let (faulty, faults) = (self.faulty, &mut self.cold.faults);
            let actuate = |a: Vec3| if faulty { Vec3::from(faults.actuate(k, a.into())) } else { a };
            (self.state.v, self.state.a) =
                complete_follower(&self.law, sensed, self.state.v, self.frame.dt, v_half, actuate, next_forcing);
        }
        let target = self.legs[leg_now].1.target;
        self.metrics.observe(&self.windows, k, self.state.x.into(), target, self.state.a.into());
        self.state.into()
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::{add_abs, plausible, plausible_by_sum};
    use crate::fault::PLAUSIBLE_ABS;

    /// A component: ordinary values, values around and at the bound, zeros of both signs,
    /// the extremes, NaN and the infinities.
    fn component() -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => -100.0..100.0f64,
            2 => (0.0..1.0f64).prop_map(|u| PLAUSIBLE_ABS * (0.5 + u)),
            1 => Just(PLAUSIBLE_ABS),
            1 => Just(-PLAUSIBLE_ABS),
            1 => Just(-0.0),
            1 => Just(f64::MAX),
            1 => Just(f64::MIN_POSITIVE),
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
        ]
    }

    proptest! {
        /// The screen passes only vectors the receivers' own test passes, whatever they hold.
        #[test]
        fn the_sum_screen_passes_only_plausible_vectors(
            vs in proptest::collection::vec(proptest::array::uniform3(component()), 0..40)
        ) {
            let sums = vs.iter().fold([0.0; 3], add_abs);
            if plausible_by_sum(sums) {
                prop_assert!(vs.iter().all(plausible), "{vs:?} passed the screen");
            }
        }
    }

    /// The screen passes a chain of ordinary states (what it is for), and fails on one NaN
    /// or one vector past the bound among them.
    #[test]
    fn the_sum_screen_passes_a_long_chain_of_ordinary_states() {
        // 100 000 robots' positions and velocities, every component 100 in size.
        let sums = (0..200_000).fold([0.0; 3], |acc, _| add_abs(acc, &[100.0, -100.0, 100.0]));
        assert!(plausible_by_sum(sums));
        assert!(!plausible_by_sum(add_abs(sums, &[0.0, f64::NAN, 0.0])));
        assert!(!plausible_by_sum(add_abs(sums, &[0.0, 0.0, -2.0 * PLAUSIBLE_ABS])));
    }
}
