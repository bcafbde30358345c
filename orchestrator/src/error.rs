//! The error every command ends with, and the exit codes it maps to (documented in
//! `crate::cli`). Here, below every module that runs something, so that what decides an
//! exit code (bad input, an abort, an interruption) need not import the CLI above it;
//! `cli::main_with` maps a `CliError` to the process's exit, once.

use std::path::Path;

pub const EXIT_FAILURE: i32 = 1;
pub const EXIT_BAD_INPUT: i32 = 2;
pub const EXIT_ABORTED: i32 = 3;
pub const EXIT_INTERRUPTED: i32 = 130;

/// An error with the exit code it maps to; printed once, by `main`.
#[derive(Debug)]
pub struct CliError {
    pub code: i32,
    pub error: anyhow::Error,
}

impl CliError {
    pub fn bad_input(error: impl Into<anyhow::Error>) -> CliError {
        CliError { code: EXIT_BAD_INPUT, error: error.into() }
    }
}

impl From<anyhow::Error> for CliError {
    fn from(error: anyhow::Error) -> CliError {
        CliError { code: EXIT_FAILURE, error }
    }
}

/// A run that ended early (its directory holds what was recorded), as its exit code: an
/// interruption, an abort by what happened to a robot or a host (exit 3), or a failure.
/// One rule for runs on one host and across hosts.
pub fn ended_early(interrupted: bool, aborted: bool, e: anyhow::Error, dir: &Path) -> CliError {
    let code = match (interrupted, aborted) {
        (true, _) => EXIT_INTERRUPTED,
        (false, true) => EXIT_ABORTED,
        (false, false) => EXIT_FAILURE,
    };
    CliError { code, error: e.context(format!("run aborted; recorded steps kept in {}", dir.display())) }
}
