//! `/proc/PID/stat`: the one parser of that line, for the robots' leaving check
//! ([`crate::orphan`]), the orchestrator's supervision and the bench's counters.

/// One reading of `/proc/PID/stat`.
#[derive(Debug, Clone)]
pub struct Stat {
    /// The fields after the command name, from field 3 (the state) on.
    rest: Vec<String>,
}

impl Stat {
    /// Process `pid`'s line; `None` if it is gone.
    pub fn read(pid: u64) -> Option<Stat> {
        let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // "pid (comm) S ...": the command name may contain any byte, ')' and spaces
        // included, so the fields are what follows the last ')'.
        let rest = text.rsplit_once(')')?.1;
        Some(Stat { rest: rest.split_whitespace().map(str::to_string).collect() })
    }

    /// The state letter (R, S, D, T, Z, ...).
    pub fn state(&self) -> Option<char> {
        self.rest.first().and_then(|s| s.chars().next())
    }

    /// Numeric field `n`, numbered as in proc(5) (4: the parent's pid, 10: minor faults,
    /// 14: user time in ticks, ...); `None` for fields 1 to 3 or past the line.
    pub fn field(&self, n: usize) -> Option<u64> {
        self.rest.get(n.checked_sub(3)?).and_then(|v| v.parse().ok())
    }
}

/// The state letter of process `pid` (R, S, D, T, Z, ...); `None` if it is gone.
pub fn state(pid: u64) -> Option<char> {
    Stat::read(pid)?.state()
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
        let stat = super::Stat::read(me).unwrap_or_else(|| panic!("no /proc/self/stat"));
        assert_eq!(
            stat.field(4),
            Some(u64::from(rustix::process::getppid().map_or(0, |p| p.as_raw_nonzero().get() as u32)))
        );
        assert_eq!(stat.field(3), None, "the state is not a number");
        assert_eq!(stat.field(1), None);
    }
}
