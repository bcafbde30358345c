//! Per-process counters read from the outside (`/proc/PID/...`), summed over a set of
//! processes: what the benchmark's breakdown is made of. Nothing here needs the measured
//! processes' cooperation, so the robots and the pipe nodes are measured alike.
//!
//! | counter | source |
//! |---|---|
//! | on-CPU and run-queue time (ns) | `/proc/PID/schedstat` (exact, scheduler accounting) |
//! | user / system time | `/proc/PID/stat` fields 14, 15 (clock ticks: statistical, good summed) |
//! | minor / major page faults | `/proc/PID/stat` fields 10, 12 |
//! | voluntary / involuntary context switches | `/proc/PID/status` |
//! | CPU migrations | `/proc/PID/sched` `se.nr_migrations` (kernels with scheduler debug) |
//! | RSS, PSS (anon / file / shmem) | `/proc/PID/smaps_rollup` |
//!
//! PSS (proportional set size) charges each shared page to its sharers in equal parts,
//! so the sum over a chain's processes is the memory the chain really holds; RSS counts
//! the shared binary and libraries in full in every process.

use std::ops::Sub;

/// Cumulative scheduler and fault counters of one process or a sum of processes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Counters {
    /// Processes summed (those whose files could be read).
    pub processes: u64,
    pub cpu_ns: u64,
    pub runqueue_ns: u64,
    pub user_ticks: u64,
    pub system_ticks: u64,
    pub minor_faults: u64,
    pub major_faults: u64,
    pub voluntary_switches: u64,
    pub involuntary_switches: u64,
    /// `None` if the kernel does not expose `/proc/PID/sched`.
    pub migrations: Option<u64>,
}

impl Counters {
    /// The counters of one process, `None` if it is gone (or /proc is unreadable). Of a
    /// process with several threads these are its main thread's (`/proc/PID` is the
    /// thread group leader; `/proc/TID` of another thread gives that thread's): a robot
    /// has one thread, and the orchestrator supervises on its main thread.
    pub fn of_pid(pid: u32) -> Option<Counters> {
        let stat = wavechain_agent::procstat::Stat::read(u64::from(pid))?;
        let field = |n: usize| stat.field(n).unwrap_or(0);
        let schedstat = std::fs::read_to_string(format!("/proc/{pid}/schedstat")).ok()?;
        let mut s = schedstat.split_whitespace().map(|v| v.parse::<u64>().unwrap_or(0));
        let (cpu_ns, runqueue_ns) = (s.next().unwrap_or(0), s.next().unwrap_or(0));
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        let key = |text: &str, k: &str| {
            text.lines()
                .find(|l| l.starts_with(k))
                .and_then(|l| l.rsplit(|c: char| c == ':' || c.is_whitespace()).find(|v| !v.is_empty()))
                .and_then(|v| v.parse::<u64>().ok())
        };
        let migrations =
            std::fs::read_to_string(format!("/proc/{pid}/sched")).ok().and_then(|t| key(&t, "se.nr_migrations"));
        Some(Counters {
            processes: 1,
            cpu_ns,
            runqueue_ns,
            user_ticks: field(14),
            system_ticks: field(15),
            minor_faults: field(10),
            major_faults: field(12),
            voluntary_switches: key(&status, "voluntary_ctxt_switches").unwrap_or(0),
            involuntary_switches: key(&status, "nonvoluntary_ctxt_switches").unwrap_or(0),
            migrations,
        })
    }

    /// The sum over `pids` (processes that are gone are left out and not counted).
    pub fn of_pids(pids: &[u32]) -> Counters {
        pids.iter().filter_map(|&p| Counters::of_pid(p)).fold(Counters::default(), |a, b| a + b)
    }
}

impl std::ops::Add for Counters {
    type Output = Counters;
    fn add(self, o: Counters) -> Counters {
        Counters {
            processes: self.processes + o.processes,
            cpu_ns: self.cpu_ns + o.cpu_ns,
            runqueue_ns: self.runqueue_ns + o.runqueue_ns,
            user_ticks: self.user_ticks + o.user_ticks,
            system_ticks: self.system_ticks + o.system_ticks,
            minor_faults: self.minor_faults + o.minor_faults,
            major_faults: self.major_faults + o.major_faults,
            voluntary_switches: self.voluntary_switches + o.voluntary_switches,
            involuntary_switches: self.involuntary_switches + o.involuntary_switches,
            // The empty sum (processes == 0) is the identity.
            migrations: if self.processes == 0 {
                o.migrations
            } else if o.processes == 0 {
                self.migrations
            } else {
                self.migrations.zip(o.migrations).map(|(a, b)| a + b)
            },
        }
    }
}

impl Sub for Counters {
    type Output = Counters;
    /// `self` is the later snapshot of the same process(es); `processes` stays.
    fn sub(self, o: Counters) -> Counters {
        Counters {
            processes: self.processes,
            cpu_ns: self.cpu_ns.saturating_sub(o.cpu_ns),
            runqueue_ns: self.runqueue_ns.saturating_sub(o.runqueue_ns),
            user_ticks: self.user_ticks.saturating_sub(o.user_ticks),
            system_ticks: self.system_ticks.saturating_sub(o.system_ticks),
            minor_faults: self.minor_faults.saturating_sub(o.minor_faults),
            major_faults: self.major_faults.saturating_sub(o.major_faults),
            voluntary_switches: self.voluntary_switches.saturating_sub(o.voluntary_switches),
            involuntary_switches: self.involuntary_switches.saturating_sub(o.involuntary_switches),
            migrations: self.migrations.zip(o.migrations).map(|(a, b)| a.saturating_sub(b)),
        }
    }
}

/// Counters per agent-step: a window's deltas divided by (processes x steps).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PerAgentStep {
    pub cpu_us: f64,
    pub runqueue_us: f64,
    /// The share of CPU time spent in the kernel (from the tick counts).
    pub system_share: f64,
    pub voluntary: f64,
    pub involuntary: f64,
    pub migrations: Option<f64>,
    pub minor_faults: f64,
}

impl PerAgentStep {
    pub fn of(d: &Counters, steps: f64) -> PerAgentStep {
        let per = (d.processes as f64 * steps).max(1.0);
        let ticks = (d.user_ticks + d.system_ticks).max(1) as f64;
        PerAgentStep {
            cpu_us: d.cpu_ns as f64 / 1e3 / per,
            runqueue_us: d.runqueue_ns as f64 / 1e3 / per,
            system_share: d.system_ticks as f64 / ticks,
            voluntary: d.voluntary_switches as f64 / per,
            involuntary: d.involuntary_switches as f64 / per,
            migrations: d.migrations.map(|m| m as f64 / per),
            minor_faults: d.minor_faults as f64 / per,
        }
    }
}

/// How many of a chain's processes the bench reads the memory of while the chain runs
/// ([`Memory::of_sample`]). Why not all: reading 1000 `smaps_rollup`s takes 0.5-0.6 s on 2
/// loaded CPUs after the steady window, by which time most robots of a 2000-step run have
/// ended (a robot's PSS rises as the sharers of its pages exit: 0.60 MB against 0.34 MB,
/// file pages), and 2-9 s before it, which pushes the window out of the run; 64 take a
/// few tens of milliseconds.
pub const MEMORY_SAMPLE: usize = 64;

/// `count` of a chain's `pids` (in chain order), evenly spaced along it and away from its
/// ends (the leaders are another binary); all of them when there are no more than twice
/// `count`, so small chains are read whole.
pub fn spread_sample(pids: &[u32], count: usize) -> Vec<u32> {
    spread_indices(pids.len(), count).into_iter().map(|i| pids[i]).collect()
}

/// The indices [`spread_sample`] takes of a chain of `n`.
pub fn spread_indices(n: usize, count: usize) -> Vec<usize> {
    if count == 0 || n <= 2 * count {
        return (0..n).collect();
    }
    // Index (2i + 1) n / (2 count): the middle of the i-th of `count` equal stretches; they
    // are at least 2 apart, as n > 2 count.
    (0..count).map(|i| (2 * i + 1) * n / (2 * count)).collect()
}

/// Memory of one process from `/proc/PID/smaps_rollup`, in bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Memory {
    pub processes: u64,
    pub rss: u64,
    pub pss: u64,
    pub pss_anon: u64,
    pub pss_file: u64,
    pub pss_shmem: u64,
}

impl Memory {
    pub fn of_pid(pid: u32) -> Option<Memory> {
        let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
        let kib = |k: &str| {
            text.lines()
                .find(|l| l.starts_with(k) && l[k.len()..].starts_with(':'))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap_or(0)
                * 1024
        };
        // A zombie (or a process that is exiting) has no mappings left: not a sample.
        if kib("Rss") == 0 {
            return None;
        }
        Some(Memory {
            processes: 1,
            rss: kib("Rss"),
            pss: kib("Pss"),
            pss_anon: kib("Pss_Anon"),
            pss_file: kib("Pss_File"),
            pss_shmem: kib("Pss_Shmem"),
        })
    }

    /// The sum over `pids` (gone processes left out).
    pub fn of_pids(pids: &[u32]) -> Memory {
        pids.iter().filter_map(|&p| Memory::of_pid(p)).fold(Memory::default(), |a, b| Memory {
            processes: a.processes + b.processes,
            rss: a.rss + b.rss,
            pss: a.pss + b.pss,
            pss_anon: a.pss_anon + b.pss_anon,
            pss_file: a.pss_file + b.pss_file,
            pss_shmem: a.pss_shmem + b.pss_shmem,
        })
    }

    /// The sum over [`spread_sample`]`(pids, MEMORY_SAMPLE)` (gone processes left out):
    /// what the bench reads while the chain runs.
    pub fn of_sample(pids: &[u32]) -> Memory {
        Memory::of_pids(&spread_sample(pids, MEMORY_SAMPLE))
    }

    /// Per process, in MB.
    pub fn per_process_mb(&self) -> MemoryPer {
        let n = self.processes.max(1) as f64 * 1e6;
        MemoryPer {
            rss: self.rss as f64 / n,
            pss: self.pss as f64 / n,
            pss_anon: self.pss_anon as f64 / n,
            pss_file: self.pss_file as f64 / n,
            pss_shmem: self.pss_shmem as f64 / n,
        }
    }
}

/// [`Memory`] per process, in MB.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MemoryPer {
    pub rss: f64,
    pub pss: f64,
    pub pss_anon: f64,
    pub pss_file: f64,
    pub pss_shmem: f64,
}

/// How many `read` syscalls a process has made (`/proc/PID/io` `syscr`): the pipe nodes'
/// progress, read from outside (each interior node reads twice per step).
pub fn read_syscalls(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/io")).ok()?;
    text.lines().find(|l| l.starts_with("syscr:")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_counters_are_read_and_grow() {
        // This thread's counters, through `/proc/TID`: `/proc/PID` is the thread group
        // leader's, here the test harness's main thread, which may sit idle the whole
        // time this test runs on a thread of its own (a robot process is one thread).
        let me = rustix::thread::gettid().as_raw_pid() as u32;
        let a = Counters::of_pid(me).expect("own /proc readable");
        // Burn some CPU and fault in fresh pages.
        let v: Vec<u8> = vec![1; 8 << 20];
        let mut x = 0u64;
        for (i, b) in v.iter().enumerate().step_by(4096) {
            x = x.wrapping_add(*b as u64 * i as u64);
        }
        std::hint::black_box(x);
        // The kernel adds a running thread's time to its counters when it stops running
        // (or at a tick): a short sleep makes the read below see the burn.
        std::thread::sleep(std::time::Duration::from_millis(2));
        let b = Counters::of_pid(me).expect("own /proc readable");
        let d = b - a;
        assert_eq!(d.processes, 1);
        assert!(d.cpu_ns > 0, "on-CPU time grows: {d:?}");
        assert!(d.minor_faults > 0, "touching 8 MB faults pages in: {d:?}");
    }

    #[test]
    fn own_memory_has_pss_no_larger_than_rss() {
        let m = Memory::of_pid(std::process::id()).expect("smaps_rollup readable");
        assert!(m.rss > 0);
        assert!(m.pss > 0 && m.pss <= m.rss, "{m:?}");
    }

    #[test]
    fn gone_processes_drop_out() {
        // pid_max is at most 2^22: this pid does not exist.
        assert!(Counters::of_pid(u32::MAX - 1).is_none());
        assert_eq!(Counters::of_pids(&[u32::MAX - 1]).processes, 0);
    }

    #[test]
    fn the_memory_sample_is_spread_along_the_chain_and_skips_its_ends() {
        // Small chains are read whole.
        let small: Vec<u32> = (0..100).collect();
        assert_eq!(spread_sample(&small, 64), small);
        assert_eq!(spread_sample(&small, 0), small);
        for n in [129u32, 300, 1000, 2000, 100_000] {
            let pids: Vec<u32> = (0..n).collect();
            let s = spread_sample(&pids, 64);
            assert_eq!(s.len(), 64, "n = {n}");
            assert!(s.windows(2).all(|w| w[1] >= w[0] + 2), "n = {n}: not increasing by 2 or more: {s:?}");
            assert!(s[0] > 0 && s[63] < n - 1, "n = {n}: a leader sampled: {s:?}");
            // Every stretch of n/64 holds a sample: none of the chain is left out.
            let stretch = n as usize / 64 + 1;
            assert!(s[0] as usize <= stretch && (n - 1 - s[63]) as usize <= stretch, "n = {n}: {s:?}");
            assert!(s.windows(2).all(|w| ((w[1] - w[0]) as usize) <= stretch), "n = {n}: {s:?}");
        }
    }
}
