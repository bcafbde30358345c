//! `wavechain experiment`: a sweep, one multi-process run per row.

use std::path::Path;

use super::ExperimentArgs;
use crate::error::CliError;

pub(super) fn cmd_experiment(args: &ExperimentArgs) -> Result<(), CliError> {
    let robot_bin = args.robots.robot_bin()?;
    // Validate the whole sweep before anything runs or is written.
    crate::experiment::plan(&args.sweep).map_err(CliError::bad_input)?;
    let name = args.sweep.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "sweep".into());
    let out = args.out.clone().unwrap_or_else(|| Path::new("runs").join(format!("experiment-{name}")));
    crate::experiment::run(&args.sweep, &out, &robot_bin, &args.across)?;
    Ok(())
}
