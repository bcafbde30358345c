//! Reading a `points` target: a CSV file of 1 to 3 numeric columns.

use std::path::Path;

use crate::Problem;

/// Largest points file accepted, in bytes.
pub const MAX_POINTS_FILE_BYTES: u64 = 256 * 1024 * 1024;
/// Largest number of points accepted.
pub const MAX_POINTS: usize = 10_000_000;
/// At most this many line problems are reported per file.
const MAX_REPORTED: usize = 10;

/// Parse the text of a points file. `origin` names the file in problems, `key` is the
/// scenario key that named it (e.g. `target.file`).
///
/// Format: one point per line, 1 to 3 numbers separated by commas (or whitespace);
/// `#` starts a comment; blank lines are skipped; the first content line may be a
/// header (no field of it is a number). Every line must have the same number of
/// columns. Missing columns are 0 in the result. Returns the points and the column count.
pub fn parse_points(text: &str, origin: &str, key: &str) -> Result<(Vec<[f64; 3]>, usize), Vec<Problem>> {
    let mut problems = Vec::new();
    let mut points = Vec::new();
    let mut columns: Option<(usize, usize)> = None; // (count, line where fixed)
    let mut first_content = true;
    let problem = |line: usize, message: String| Problem {
        origin: origin.to_string(),
        line: Some(line),
        column: None,
        key: key.to_string(),
        message,
    };
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let fields: Vec<&str> = if content.contains(',') {
            content.split(',').map(str::trim).collect()
        } else {
            content.split_whitespace().collect()
        };
        let is_header = first_content && fields.iter().all(|f| f.parse::<f64>().is_err());
        first_content = false;
        if is_header {
            continue;
        }
        if problems.len() >= MAX_REPORTED {
            break;
        }
        if fields.is_empty() || fields.len() > 3 {
            problems.push(problem(line_no, format!("expected 1 to 3 columns (x[,y[,z]]), found {}", fields.len())));
            continue;
        }
        match columns {
            None => columns = Some((fields.len(), line_no)),
            Some((n, at)) if n != fields.len() => {
                problems.push(problem(
                    line_no,
                    format!("found {} columns, but line {at} has {n}; every point needs the same number", fields.len()),
                ));
                continue;
            }
            Some(_) => {}
        }
        let mut p = [0.0; 3];
        let mut ok = true;
        for (j, f) in fields.iter().enumerate() {
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() => p[j] = v,
                Ok(v) => {
                    problems.push(problem(line_no, format!("column {} is {v}; coordinates must be finite", j + 1)));
                    ok = false;
                    break;
                }
                Err(_) => {
                    problems.push(problem(line_no, format!("column {} is `{f}`, not a number", j + 1)));
                    ok = false;
                    break;
                }
            }
        }
        if ok {
            if points.len() >= MAX_POINTS {
                problems.push(problem(line_no, format!("more than {MAX_POINTS} points; thin the curve out")));
                break;
            }
            points.push(p);
        }
    }
    if problems.is_empty() && points.len() < crate::validate::MIN_POINTS {
        problems.push(Problem {
            origin: origin.to_string(),
            line: None,
            column: None,
            key: key.to_string(),
            message: format!("has {} points; at least {} are needed", points.len(), crate::validate::MIN_POINTS),
        });
    }
    if problems.is_empty() {
        Ok((points, columns.map_or(1, |c| c.0)))
    } else {
        Err(problems)
    }
}

/// Read and parse a points file; see [`parse_points`].
pub fn read_points(path: &Path, key: &str) -> Result<(Vec<[f64; 3]>, usize), Vec<Problem>> {
    let origin = path.display().to_string();
    let fail = |message: String| {
        vec![Problem { origin: origin.clone(), line: None, column: None, key: key.to_string(), message }]
    };
    match std::fs::metadata(path) {
        Err(e) => return Err(fail(format!("cannot read points file: {e}"))),
        Ok(m) if m.len() > MAX_POINTS_FILE_BYTES => {
            return Err(fail(format!(
                "points file is {} bytes, more than the limit of {MAX_POINTS_FILE_BYTES}",
                m.len()
            )))
        }
        Ok(_) => {}
    }
    let text = std::fs::read_to_string(path).map_err(|e| fail(format!("cannot read points file: {e}")))?;
    parse_points(&text, &origin, key)
}
