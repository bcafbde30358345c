//! Problems (one located complaint) and the error that collects them.

use std::fmt;

/// One problem with a scenario: where the offending value came from, which key, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Where the value came from: a file path, `preset NAME`, `command line: --KEY`,
    /// or `scenario` for a problem found by [`crate::Scenario::validate`] alone.
    pub origin: String,
    /// 1-based line in `origin`, when known.
    pub line: Option<usize>,
    /// 1-based column (in characters) in `origin`, when known.
    pub column: Option<usize>,
    /// Dotted key in snake_case, e.g. `target.radius`; empty for syntax errors.
    pub key: String,
    /// What is wrong, in words.
    pub message: String,
}

impl Problem {
    /// A problem without location (origin `scenario`), as [`crate::Scenario::validate`] makes.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Problem { origin: "scenario".to_string(), line: None, column: None, key: key.into(), message: message.into() }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.origin)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(column) = self.column {
                write!(f, ":{column}")?;
            }
        }
        if self.key.is_empty() {
            write!(f, ": {}", self.message)
        } else {
            write!(f, ": key `{}`: {}", self.key, self.message)
        }
    }
}

/// Everything wrong with a scenario, all at once. `Display` prints one problem per line.
#[derive(Debug, thiserror::Error)]
#[error("{}", render(&self.problems))]
pub struct ConfigError {
    /// The problems, in the order found (parse, then type, then semantic checks).
    pub problems: Vec<Problem>,
}

fn render(problems: &[Problem]) -> String {
    if problems.is_empty() {
        return "invalid scenario".to_string();
    }
    problems.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("\n")
}

impl From<Vec<Problem>> for ConfigError {
    fn from(problems: Vec<Problem>) -> Self {
        ConfigError { problems }
    }
}
