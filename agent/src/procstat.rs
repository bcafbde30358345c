//! A process's state letter from `/proc/PID/stat`, for the robots' leaving check
//! ([`crate::orphan`]) and the orchestrator's supervision. (The bench reads the same
//! line's counters in `bench::counters`, and the process tests' support has its own
//! reader: neither wants the robot crate for it.)

/// The state letter of process `pid` (R, S, D, T, Z, ...); `None` if it is gone.
pub fn state(pid: u64) -> Option<char> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) S ...": the command name may contain any byte, ')' and spaces included,
    // so the state is what follows the last ')'.
    text.rsplit_once(')').and_then(|(_, rest)| rest.trim_start().chars().next())
}

/// Whether process `pid` exists and is not a zombie (or dead, `X`).
pub fn alive(pid: u64) -> bool {
    !matches!(state(pid), None | Some('Z') | Some('X'))
}

#[cfg(test)]
mod tests {
    #[test]
    fn this_process_is_alive_and_a_gone_one_is_not() {
        let me = u64::from(std::process::id());
        // The main thread's letter: the test runs in another thread, so R or S.
        assert!(matches!(super::state(me), Some('R' | 'S')), "{:?}", super::state(me));
        assert!(super::alive(me));
        assert!(!super::alive(u64::from(u32::MAX)));
        assert_eq!(super::state(u64::from(u32::MAX)), None);
    }
}
