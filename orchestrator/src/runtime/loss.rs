//! The neighbour-loss policy on the orchestrator's side (`on_neighbor_loss`): under
//! `abort` a lost robot ends the run (see `supervise`); under `hold` it becomes a fixed
//! point for its neighbours from its first unpublished step; under `bridge` the two
//! robots around a single lost follower are linked to each other.

use std::sync::atomic::Ordering;
use std::time::Instant;

use super::Swarm;
use crate::faults::Detection;

impl Swarm {
    /// Robots lost during the run (crashed, killed, or hung past the deadline) under the
    /// hold policy, and how each was detected.
    pub fn detections(&self) -> &[Detection] {
        &self.detections
    }

    pub fn lost_robots(&self) -> Vec<usize> {
        (0..self.n).filter(|&j| self.lost[j]).collect()
    }

    /// Mark robot j lost: its neighbours hold it fixed from its first unpublished step.
    pub(super) fn mark_lost(&mut self, j: usize, how: String, since: Instant) {
        // Bridge: link the two robots around a single lost follower (written before the
        // loss is published, so they see it together with it). A lost leader, or a gap of
        // two or more, is held instead.
        let mut how = how;
        // On a host's slice, a neighbour across a cut may have been lost on its own host
        // (its relay wrote `lost_after` here); and a robot alone in its slice has both
        // neighbours on other hosts, which no relay of this host can link: held.
        let gone = |r: usize| self.lost[r] || self.board.slot(r).lost_after.load(Ordering::Acquire) != 0;
        let linkable = |l: usize, r: usize| self.local.contains(&l) || self.local.contains(&r);
        if self.bridge && j > 0 && j + 1 < self.n && !gone(j - 1) && !gone(j + 1) && linkable(j - 1, j + 1) {
            let (l, r) = (j - 1, j + 1);
            let left_bridged = self.board.slot(l).bridge_to[1].load(Ordering::Acquire) != 0;
            let right_bridged = self.board.slot(r).bridge_to[0].load(Ordering::Acquire) != 0;
            if !left_bridged && !right_bridged {
                self.board.slot(l).bridge_to[1].store(r as u64 + 1, Ordering::Release);
                self.board.slot(r).bridge_to[0].store(l as u64 + 1, Ordering::Release);
                how.push_str(&format!("; bridged {l} <-> {r}"));
            }
        }
        let slot = self.board.slot(j);
        let published = slot.published.load(Ordering::Acquire);
        slot.lost_after.store(published + 1, Ordering::Release);
        self.lost[j] = true;
        let now = Instant::now();
        self.detections.push(Detection {
            agent: j,
            pid: self.child(j).map_or(0, |c| c.pid),
            how,
            last_published_step: published.checked_sub(1),
            detected_at_secs: self.released_at.map_or(0.0, |t| (now - t).as_secs_f64()),
            latency_secs: (now - since).as_secs_f64(),
        });
        tracing::info!("robot {j} lost after step {:?}; its neighbours hold it fixed", published.checked_sub(1));
        if let Some(services) = self.services.as_mut() {
            for nb in [j.checked_sub(1), (j + 1 < self.n).then_some(j + 1)].into_iter().flatten() {
                let _ = services.notify(nb);
            }
        }
    }
}
