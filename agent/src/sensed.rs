//! What a follower law may know at a step ([`Sensed`]: its own state, its neighbours' as
//! seen through the links, [`NeighbourView`], and the leg in charge). Below the laws
//! (`crate::law`) and the feedback (`crate::feedback`), which both read it.

use crate::Vec3;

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

impl NeighbourView {
    /// A neighbour whose content of this step was heard: its position and published
    /// velocity, on a link `spacing` long.
    #[inline(always)]
    pub fn heard(position: Vec3, velocity: Vec3, spacing: f64) -> NeighbourView {
        NeighbourView { position, velocity: Some(velocity), staleness: 0, spacing }
    }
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
