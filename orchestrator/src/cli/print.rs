//! What a run prints when it ends: its summary and, with faults, what they did.

use std::path::Path;

use crate::summary::Summary;

pub(super) fn print_fault_summary(s: &Summary, r: &crate::faults::FaultReport) {
    let Some(f) = &s.faults else { return };
    outln!(
        "  faults: {} declared; window error faulty {:.3e} vs nominal {:.3e}; blast radius {} robots (extent {}, tolerance {})",
        r.faults.len(),
        f.faulty_window_max,
        f.nominal_window_max,
        f.blast_radius.robots,
        f.blast_radius.extent,
        f.blast_radius.tolerance
    );
    outln!(
        "  counters: dropped {}, rejected {}, stale {}; lost robots {:?}",
        r.counters.dropped,
        r.counters.rejected,
        r.counters.stale,
        f.lost
    );
    for e in r.faults.iter().filter(|e| !e.step_exact) {
        outln!("  {} fault #{}: {}", e.spec.kind.name(), e.index, e.takes_effect);
    }
    if r.trajectory_changed == Some(false) {
        outln!("  the faults had no effect: the recorded trajectory equals the fault-free run's, bit for bit");
    }
}

/// The short human summary printed at the end of a run.
pub fn print_summary(s: &Summary, dir: &Path) {
    outln!(
        "{}: {} agents, {} target, {} method, c = {}, T = {} s, dt = {:.3e} s, {} steps",
        s.mode,
        s.agents,
        s.target,
        s.method,
        s.c,
        s.t_arrive_secs,
        s.dt_secs,
        s.steps_done
    );
    outln!(
        "  error at T: max {:.3e}  rms {:.3e}   over [T, T+2/c]: max {:.3e}  rms {:.3e}",
        s.error.at_arrival_max,
        s.error.at_arrival_rms,
        s.error.window_max,
        s.error.window_rms
    );
    outln!(
        "  peak acceleration: followers {:.4}  leaders {:.4}",
        s.effort.follower_accel_max,
        s.effort.leader_accel_max
    );
    outln!(
        "  {:.3} s wall, {:.0} steps/s, {:.3e} agent-steps/s",
        s.perf.wall_secs,
        s.perf.steps_per_sec,
        s.perf.agent_steps_per_sec
    );
    outln!("  wrote {}", dir.display());
}
