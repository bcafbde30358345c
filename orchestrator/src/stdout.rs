//! What the CLI prints on stdout goes through [`outln!`] and [`out!`], never `println!`.
//!
//! Why: `println!` panics when stdout is gone (`wavechain bench | head -3`, a closed
//! terminal), which turned a reader that stopped reading into exit code 101 and a
//! backtrace, in the middle of a run that had robots to tear down and a recording to
//! write. A person or a pipe reads this text; the files in the run directory are the
//! record. So a write that fails is dropped: the command finishes its work, writes its
//! files and exits with its own code (see "Exit codes" in the README).

/// `println!` that drops the line when stdout cannot take it (see the module doc).
macro_rules! outln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        // Dropped on purpose: stdout is a courtesy, the run directory is the record.
        let _ = ::std::writeln!(::std::io::stdout().lock(), $($arg)*);
    }};
}

/// `print!` that drops the text when stdout cannot take it (see the module doc); flushes,
/// as a progress line without a newline is read at once.
macro_rules! out {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let mut stdout = ::std::io::stdout().lock();
        // Dropped on purpose: stdout is a courtesy, the run directory is the record.
        let _ = ::std::write!(stdout, $($arg)*);
        let _ = stdout.flush();
    }};
}
