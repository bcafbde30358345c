//! `wavechain conform`: robot binaries checked against the robot protocol.

use super::ConformArgs;
use crate::error::CliError;

/// `wavechain conform`: short chains (N = 12 unless `--agents` says otherwise).
pub(super) fn cmd_conform(args: &ConformArgs) -> Result<(), CliError> {
    let mut a = args.scenario.clone();
    if !a.fields.values.iter().any(|(k, _)| k == "agents") {
        a.fields.set("agents", "12".into());
    }
    let scenario = a.load_without_ros2("conform")?;
    if scenario.agents < 8 {
        return Err(CliError::bad_input(anyhow::anyhow!("conform needs a chain of at least 8 robots")));
    }
    let robots = args.robots.clone().unwrap_or_else(crate::conform::default_robots);
    let work = a.out_dir("conform");
    outln!(
        "conform: robots {} on chains of {} (law `{}`)",
        robots.display(),
        scenario.agents,
        wavechain_agent::law::LawSpec::new(
            &scenario.law.kind,
            scenario.law.params.iter().map(|(k, v)| (k.clone(), *v)).collect()
        )
        .to_text()
    );
    let checks = crate::conform::conform(&scenario, &robots, &work);
    let _ = std::fs::remove_dir(&work);
    if crate::conform::print_table(&checks) {
        Ok(())
    } else {
        let first = checks.iter().find_map(|c| c.failure.as_ref().map(|f| format!("{} / {}: {f}", c.case, c.check)));
        Err(CliError::from(anyhow::anyhow!(
            "{} does not conform to the robot protocol: {}",
            robots.display(),
            first.unwrap_or_default()
        )))
    }
}
