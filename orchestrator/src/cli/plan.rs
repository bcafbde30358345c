//! `wavechain plan`: the leaders' plan to plan.csv, and its peaks.

use anyhow::Context;

use super::ScenarioArgs;
use crate::error::CliError;
use crate::setup::Setup;

pub(super) fn cmd_plan(args: &ScenarioArgs) -> Result<(), CliError> {
    let setup = Setup::new(args.load_without_ros2("plan")?).map_err(CliError::bad_input)?;
    let dir = args.out_dir("plan");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let f = dir.join("plan.csv");
    crate::record::write_plan_csv(&setup, &f).with_context(|| format!("writing {}", f.display()))?;
    let plan = &setup.plan;
    let (mut vmax, mut amax) = (0.0f64, 0.0f64);
    for k in 0..=setup.steps {
        for end in [wavechain_leader::End::Left, wavechain_leader::End::Right] {
            let s = plan.leader(end, setup.t_of(k));
            vmax = vmax.max(wavechain_agent::metrics::norm(s.velocity));
            amax = amax.max(wavechain_agent::metrics::norm(s.acceleration));
        }
    }
    let s = &setup.scenario;
    outln!(
        "plan: {} target, {} method, N = {}, c = {}, T = {} s (T_min = {} s)",
        s.target.kind_name(),
        plan.spec().method.name(),
        s.agents,
        s.wave_speed,
        s.t_arrive_secs,
        s.t_min_secs()
    );
    outln!("  peak leader speed {vmax:.4} m/s, peak leader acceleration {amax:.4} m/s^2");
    outln!("  wrote {}", f.display());
    Ok(())
}
