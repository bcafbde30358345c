//! `wavechain report DIR` and `--plots`: figures and report.md of a run directory.

use std::path::Path;

use crate::error::CliError;

/// `wavechain report DIR` (and `--plots`): bad or missing files are bad input (exit 2).
pub(super) fn cmd_report(dir: &Path) -> Result<(), CliError> {
    let written = crate::report::report(dir).map_err(|e| {
        if e.is_bad_input() {
            CliError::bad_input(e)
        } else {
            CliError::from(anyhow::Error::new(e))
        }
    })?;
    outln!("report: {} figures (PNG and SVG) in {}", written.figures.len() / 2, dir.display());
    if let Some(f) = written.report {
        outln!("  wrote {}", f.display());
    }
    Ok(())
}
