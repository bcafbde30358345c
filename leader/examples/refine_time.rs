//! Wall time of [`wavechain_leader::refine::refine`] for the issue-#12 scenarios: the
//! circle and knot presets, c = 2, T = 2 s, Courant 0.5, both methods, the chain at rest
//! on its start formation (as the orchestrator's `Setup` refines it).
//!
//! ```text
//! cargo run --release -p wavechain-leader --example refine_time -- [N ...]
//! ```
//!
//! Prints one line per case: the time, the time to evaluate the refined plan's leaders at
//! every step up to arrival (what a run spends on it), and the report's figures (to check
//! that a faster refinement still computes the same plan). The default N is 100 and 1000.

use std::time::Instant;

use wavechain_config::Source;
use wavechain_leader::refine::{self, Chain, Options};
use wavechain_leader::{scenario, End};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse()).collect::<Result<_, _>>()?;
    let sizes = if args.is_empty() { vec![100, 1000] } else { args };
    for n in sizes {
        for preset in ["circle", "knot"] {
            for method in ["one-sided", "two-sided"] {
                let overrides = [("agents", n.to_string()), ("method", method.to_string()), ("courant", "0.5".into())];
                let source = Source {
                    preset: Some(preset.to_string()),
                    file: None,
                    overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
                };
                let s = wavechain_config::load(&source)?;
                let plan = scenario::plan(&s)?;
                let (positions, velocities) = plan.start_state(n);
                let chain = Chain { n_agents: n, dt_secs: s.dt_secs() };
                let start = Instant::now();
                let plan = refine::refine(plan, chain, &positions, &velocities, &Options::default())?;
                let secs = start.elapsed().as_secs_f64();
                let r = plan.refinement().ok_or("refine gave no report")?;
                // What a run then spends on the plan: both leaders at every step to arrival.
                let start = Instant::now();
                let mut sink = 0.0;
                for k in 0..=r.arrival_step {
                    for end in [End::Left, End::Right] {
                        sink += plan.leader(end, k as f64 * chain.dt_secs).acceleration[0];
                    }
                }
                let replay = start.elapsed().as_secs_f64();
                println!(
                    "N={n:5} {preset:6} {method:9} {secs:8.3} s (replay {replay:.3} s)  basis {:?} residual {:.3e} -> {:.6e} ridge {:.0e} \
                     du {:.6e} ddu {:.6e} leader acc {:.6e} follower acc {:.6e}",
                    r.basis,
                    r.residual_before,
                    r.residual_after,
                    r.ridge,
                    r.correction_max,
                    r.correction_accel_max,
                    r.leader_accel_max[1],
                    r.follower_accel_max[1],
                );
                std::hint::black_box(sink);
            }
        }
    }
    Ok(())
}
