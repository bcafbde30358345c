//! The nominal chain: the simulator's fast path for a run without faults.
//!
//! It steps the same kernel as [`Robot`](wavechain_agent::robot::Robot), through the
//! kernel's own functions (`integrate::drift`, `feedback::absorbing_step`,
//! `robot::LawFrame::sensed`, `robot::complete_follower` with the reference law, the
//! metrics' `observe_errors` and `PeakSq`), in the robots' order of operations, over
//! contiguous arrays instead of one robot and its messages per agent. The leg windows
//! take the chain's largest error of a step from `observe_errors` when it has computed
//! it against their leg's targets, instead of computing every error again. What it
//! leaves out can be shown to do nothing in such a run:
//!
//! - the messages and the receiver's checks: without faults nothing is dropped or flagged,
//!   and every published state is checked here with the receiver's own test
//!   ([`plausible`]); at the first one that fails the step is [`Flow::Diverged`] and the
//!   simulator runs the chain of robots instead, from step 0, so such a state is treated
//!   exactly as the robots treat it (held, counted);
//! - the held states and the counters (nothing is ever held: all stay 0), the bridge
//!   (no robot is lost), sensor and actuator noise;
//! - the norm of the error off the windows (unused), and a square root a step for the
//!   effort peak ([`PeakSq`]: the same bits).
//!
//! Coverage ([`law_for`]): no fault record, at least 3 robots, the followers' law is the
//! reference law (`FollowerLaw::as_reference`, as the kernel itself decides), and at most
//! one damping sub-step. Legs and hand-overs, post-arrival damping (one sub-step) and the
//! absorbing right leader are covered. Everything else (faults, bridging, custom laws,
//! damping sub-steps, RK4, fewer than 3 robots) runs the chain of robots.

use wavechain_agent::fault::FaultRecord;
use wavechain_agent::feedback::absorbing_step;
use wavechain_agent::integrate::{drift, Kinematics, State};
use wavechain_agent::law::{self, NeighbourView, ReferenceLaw};
use wavechain_agent::metrics::{AgentMetrics, PeakSq, Windows};
use wavechain_agent::robot::{
    add_abs, complete_follower, plausible, plausible_by_sum, step_legs, Counters, LawFrame, LEFT, RIGHT,
};
use wavechain_agent::Vec3;

use super::{leader_state, wide, Flow, Leaders, Loss, Stepper};
use crate::record::Recording;
use crate::setup::{law_context, PostArrival, Setup};

/// The law the nominal chain steps the followers with, if it covers this run (see the
/// module's coverage rule); `None`: the chain of robots runs.
pub(super) fn law_for(setup: &Setup, faults: &[FaultRecord]) -> Option<ReferenceLaw> {
    let n = setup.n_agents;
    let substeps = if setup.post.damping_weight > 0.0 { setup.post.damping_substeps.max(1) } else { 1 };
    if !faults.is_empty() || n < 3 || substeps > 1 {
        return None;
    }
    // The law the robots build (`Chain::new`), as the kernel dispatches it.
    let law = law::registry().build(&setup.law, &law_context(&setup.post, n, setup.dt_secs)).ok()?;
    law.as_reference()
}

/// The chain as arrays, agent order.
pub(super) struct Nominal<'a> {
    law: ReferenceLaw,
    /// Robot 0's frame (the others differ in their index only).
    frame: LawFrame,
    windows: Windows,
    post: PostArrival,
    setup: &'a Setup,
    /// `x_k`, `v_k`, `a_k` of the last step done.
    state: Vec<State>,
    /// What each robot published at the last step: a follower its undamped half-step
    /// velocity, a leader its velocity.
    published: Vec<Vec3>,
    peak: Vec<PeakSq>,
    metrics: Vec<AgentMetrics>,
    /// `(leg, e)` of the last step: its largest error against that leg's targets, when
    /// the accounting computed the errors (the leg windows take it from here).
    largest: Option<(usize, f64)>,
    last_step: Option<u64>,
    /// Whether [`Nominal::step_avx2`] runs the steps ([`wide::avx2`]).
    avx2: bool,
}

impl<'a> Nominal<'a> {
    pub(super) fn new(setup: &'a Setup, law: ReferenceLaw) -> Nominal<'a> {
        let n = setup.n_agents;
        // The step-0 states the robots start from (`Chain::new`).
        let state: Vec<State> = (0..n)
            .map(|j| {
                let k = match j {
                    0 => leader_state(setup, LEFT, 0),
                    j if j + 1 == n => leader_state(setup, RIGHT, 0),
                    j => Kinematics {
                        position: setup.start_position[j],
                        velocity: setup.start_velocity[j],
                        acceleration: [0.0; 3],
                    },
                };
                State::from(k)
            })
            .collect();
        Nominal {
            law,
            frame: LawFrame::new(0, n, setup.dt_secs, setup.gain),
            windows: setup.windows,
            post: setup.post,
            setup,
            // A follower's half-step velocity before its first drift is its velocity.
            published: state.iter().map(|s| s.v).collect(),
            state,
            peak: vec![PeakSq::default(); n],
            metrics: vec![AgentMetrics::new(); n],
            largest: None,
            last_step: None,
            avx2: wide::avx2(),
        }
    }
}

impl Nominal<'_> {
    /// [`Nominal::step_any`] compiled with AVX2 (see [`wide`]).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2(&mut self, k: u64, leaders: &Leaders) -> Flow {
        self.step_any(k, leaders)
    }

    /// Step k as every robot does it (`Robot::outgoing`, `Robot::complete`): the leaders
    /// move, the followers drift, publish, and complete from their neighbours' step-k
    /// states; the accounting. The followers' drifts into step k and the receivers' checks
    /// come first, in a pass of their own (each drift needs only its own state), then the
    /// completions, then the error accounting: each pass is a loop the compiler keeps
    /// tight (interleaving the drift of j + 1 with the completion of j cost a quarter of
    /// the step; the accounting fused into either loop slowed it).
    #[inline(always)]
    fn step_any(&mut self, k: u64, leaders: &Leaders) -> Flow {
        let n = self.state.len();
        let dt = self.frame.dt;
        let (leg_prev, leg_now) = step_legs(k, |k| self.setup.leg_at(k));
        let legs = &self.setup.legs;
        let (forcing, next, target) = (&legs[leg_prev].forcing, &legs[leg_now].forcing, &legs[leg_now].targets);
        let switch = leg_now != leg_prev;
        let (st, published) = (&mut self.state[..], &mut self.published[..]);
        if k > 0 {
            // The absorbing leader steps from its left neighbour's position of step k-1,
            // so before that neighbour drifts.
            let fb = &self.post;
            st[n - 1] = if fb.absorbing && k > fb.from_step {
                absorbing_step(fb.c_over_h, dt, &st[n - 1], st[n - 2].x, fb.absorb_offset.into())
            } else {
                leaders.sample(RIGHT, k).into()
            };
            st[0] = leaders.sample(LEFT, k).into();
            published[0] = st[0].v;
            published[n - 1] = st[n - 1].v;
        }
        // What the neighbours check of each robot's message, screened in the drift pass on the
        // values it has just made: the absolute values of every component added up (three
        // running sums, `add_abs`), and only if their total is not within the bound each
        // message tested as the receivers test it (`plausible_by_sum`: the same answer). Why
        // a screen: the per-message tests, vectorised across agents, gather the components
        // from the 72-byte agent structs and cost about a quarter of the step; three running
        // sums cost a few additions an agent. Why here and not in the completion loop: there
        // they slow the loop down (`docs/performance.md`, "The simulator").
        let screen = |acc: [f64; 3], x: Vec3, p: Vec3| add_abs(add_abs(acc, &x.into()), &p.into());
        let mut sums = screen(screen([0.0; 3], st[0].x, published[0]), st[n - 1].x, published[n - 1]);
        if k > 0 {
            for (s, p) in st[1..n - 1].iter_mut().zip(&mut published[1..n - 1]) {
                (s.x, *p) = drift(s, dt);
                sums = screen(sums, s.x, *p);
            }
        } else {
            sums = st[1..n - 1].iter().zip(&published[1..n - 1]).fold(sums, |sums, (s, p)| screen(sums, s.x, *p));
        }
        let ok = plausible_by_sum(sums)
            || st.iter().zip(&published[..]).all(|(s, p)| plausible(&s.x.into()) & plausible(&(*p).into()));
        let (forcing, next, target, peak) = (&forcing[..n], &next[..n], &target[..n], &mut self.peak[..n]);
        for j in 1..n - 1 {
            let heard = |i: usize| NeighbourView::heard(st[i].x, published[i], 1.0);
            let frame = LawFrame { index: j, ..self.frame };
            let s = frame.sensed(
                k,
                forcing[j].into(),
                target[j].into(),
                st[j].x,
                published[j],
                [heard(j - 1), heard(j + 1)],
            );
            let next_forcing = switch.then(|| Vec3::from(next[j]));
            (st[j].v, st[j].a) = complete_follower(&self.law, &s, st[j].v, dt, None, |a| a, next_forcing);
            peak[j].add(st[j].a.into());
        }
        if !ok {
            return Flow::Diverged;
        }
        for j in [0, n - 1] {
            self.peak[j].add(st[j].a.into());
        }
        let largest =
            AgentMetrics::observe_errors(&mut self.metrics, &self.windows, k, st.iter().map(|s| s.x.into()), target);
        self.largest = largest.map(|e| (leg_now, e));
        self.last_step = Some(k);
        Flow::Go
    }
}

impl Stepper for Nominal<'_> {
    /// Step k ([`Nominal::step_any`]), through its AVX2 build where [`wide::avx2`] says so.
    #[inline]
    fn step(&mut self, k: u64, leaders: &Leaders) -> Flow {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU has AVX2 (`wide::avx2`).
            return unsafe { self.step_avx2(k, leaders) };
        }
        self.step_any(k, leaders)
    }

    fn observe(&mut self, setup: &Setup, rec: &mut Recording, k: u64) {
        if setup.records(k) {
            rec.push(k, self.state.iter().map(|s| s.x.into()));
        }
    }

    fn states(&self) -> impl Iterator<Item = Kinematics> + Clone + '_ {
        self.state.iter().map(|&s| Kinematics::from(s))
    }

    fn largest_error(&self) -> Option<(usize, f64)> {
        self.largest
    }

    fn into_parts(mut self) -> (Vec<AgentMetrics>, Vec<Counters>, Vec<Loss>) {
        if let Some(last) = self.last_step {
            for (m, p) in self.metrics.iter_mut().zip(&self.peak) {
                m.observe_effort(*p, last);
            }
        }
        let n = self.metrics.len();
        (self.metrics, vec![Counters::default(); n], Vec::new())
    }
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use wavechain_agent::robot::{add_abs, plausible_by_sum};
    use wavechain_config::{load, Source};

    use super::super::{run, simulate, Chain};
    use crate::setup::Setup;

    fn setup(preset: &str, overrides: &[(&str, &str)]) -> Setup {
        let overrides = overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        let source = Source { preset: Some(preset.into()), file: None, overrides };
        Setup::new(load(&source).unwrap_or_else(|e| panic!("{e}"))).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Every number of an outcome, as bits.
    fn bits(o: &super::super::Outcome) -> Vec<u64> {
        let mut v: Vec<f64> = o.recording.positions.iter().flatten().copied().collect();
        for m in &o.metrics {
            v.extend([m.at_arrival, m.accel_max, m.last_step as f64]);
            v.extend(m.windows.iter().flat_map(|w| [w.max_sq, w.sum_sq, w.count as f64]));
        }
        v.extend(o.final_state.iter().flat_map(|k| k.position.into_iter().chain(k.velocity).chain(k.acceleration)));
        v.extend(o.legs.iter().flat_map(|l| [l.at_arrival_max, l.window_max]));
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// A nominal run in which a robot publishes a state its neighbours refuse (here the
    /// leaders head for a circle of radius 3e9, past the plausibility bound) is run again
    /// as the chain of robots from step 0: the chain of robots' numbers and counters, and
    /// the progress reports still only increase.
    #[test]
    fn a_refused_state_runs_the_chain_of_robots_instead() {
        let s = setup("circle", &[("agents", "12"), ("duration_secs", "2.5"), ("target.radius", "3e9")]);
        assert!(super::law_for(&s, &[]).is_some(), "covered at the start");
        let mut reported = Vec::new();
        let fast = simulate(&s, &mut |k| reported.push(k));
        let (slow, diverged) = run(&s, Chain::new(&s, &[]).expect("the chain"), Instant::now(), &mut |_| {});
        assert_eq!(diverged, None);
        assert!(slow.counters.iter().any(|c| c.rejected > 0), "the case must refuse a state to test anything");
        assert_eq!(bits(&fast), bits(&slow));
        assert_eq!(fast.counters, slow.counters);
        assert!(reported.windows(2).all(|w| w[0] < w[1]), "progress went back: {reported:?}");
    }

    /// The nominal chain gives the chain of robots' numbers, bit for bit (what the
    /// sim_fingerprint example checks between builds, here between the two steppers).
    #[test]
    fn nominal_chain_is_the_chain_of_robots() {
        let cases = [
            setup("circle", &[("agents", "30"), ("duration_secs", "2.5"), ("record_stride", "1")]),
            setup(
                "knot",
                &[
                    ("agents", "16"),
                    ("duration_secs", "3"),
                    ("post_arrival.damping", "0.02"),
                    ("post_arrival.damping_substeps", "1"),
                    ("post_arrival.absorbing_leader", "true"),
                ],
            ),
            setup("line", &[("agents", "20"), ("duration_secs", "4"), ("post_arrival.absorbing_leader", "true")]),
            // Positions of up to 5e7: the plausibility screen's sum is past the bound, so every
            // step tests each message (`plausible_by_sum`), and all pass.
            setup("circle", &[("agents", "30"), ("duration_secs", "2.5"), ("target.radius", "5e7")]),
        ];
        for s in &cases {
            assert!(super::law_for(s, &[]).is_some(), "covered");
            let fast = simulate(s, &mut |_| {});
            let (slow, diverged) = run(s, Chain::new(s, &[]).expect("the chain"), Instant::now(), &mut |_| {});
            assert_eq!(diverged, None);
            assert_eq!(bits(&fast), bits(&slow));
            assert_eq!(fast.counters, slow.counters);
            assert_eq!(fast.steps_done, slow.steps_done);
        }
        let last = simulate(&cases[3], &mut |_| {}).final_state;
        let sums = last.iter().fold([0.0; 3], |acc, k| add_abs(add_abs(acc, &k.position), &k.velocity));
        assert!(!plausible_by_sum(sums), "the large circle must take the per-message tests to test them");
    }

    /// The nominal chain's two builds of its step (baseline and AVX2, [`super::wide`])
    /// give the same bits, and the baseline one the chain of robots' (the test above
    /// checks whichever build this process runs).
    #[test]
    fn both_builds_of_the_step_give_the_same_bits() {
        let cases = [
            setup("circle", &[("agents", "30"), ("duration_secs", "2.5"), ("record_stride", "1")]),
            setup("line", &[("agents", "20"), ("duration_secs", "4"), ("post_arrival.absorbing_leader", "true")]),
        ];
        let has_avx2 = super::super::wide::cpu_has_avx2();
        if !has_avx2 {
            eprintln!("this CPU has no AVX2: only the baseline build of the step is compared");
        }
        for s in &cases {
            let law = super::law_for(s, &[]).expect("covered");
            let build = |avx2: bool| {
                let mut nominal = super::Nominal::new(s, law);
                nominal.avx2 = avx2;
                let (outcome, diverged) = run(s, nominal, Instant::now(), &mut |_| {});
                assert_eq!(diverged, None);
                outcome
            };
            let baseline = build(false);
            let (robots, _) = run(s, Chain::new(s, &[]).expect("the chain"), Instant::now(), &mut |_| {});
            assert_eq!(bits(&baseline), bits(&robots));
            if has_avx2 {
                assert_eq!(bits(&build(true)), bits(&baseline));
            }
        }
    }
}
