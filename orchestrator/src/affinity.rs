//! CPU affinity for a chain of processes (`runtime.pin`): contiguous slices of the chain,
//! one per CPU this process may use, so that neighbours share a core and only the cuts
//! between slices cross cores. A wake then stays on its core (no inter-processor
//! interrupt, the woken robot finds its neighbour's sample in the cache it was written
//! to). Measured by `wavechain bench`, which runs both chains pinned and unpinned
//! (`docs/performance.md`).

/// The CPUs this process may run on, in order.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: sched_getaffinity fills the set for our own process.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return vec![0];
        }
        (0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
    }
}

/// Restrict process `pid` to `cpus` (`sched_setaffinity`).
pub fn set_cpus(pid: u32, cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes inside it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(pid as libc::pid_t, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// The CPU of chain position `j` of `n` among `cpus`: contiguous slices of equal length.
pub fn slice_cpu(j: usize, n: usize, cpus: &[usize]) -> usize {
    let per = n.div_ceil(cpus.len().max(1)).max(1);
    cpus[(j / per).min(cpus.len() - 1)]
}

/// Pin a chain's processes (in chain order) in contiguous slices, one per allowed CPU.
/// Returns how many were pinned (a process that is gone is skipped).
pub fn pin_chain(pids: &[u32]) -> usize {
    let cpus = allowed_cpus();
    pids.iter().enumerate().filter(|(j, &pid)| set_cpus(pid, &[slice_cpu(*j, pids.len(), &cpus)]).is_ok()).count()
}

/// Let a chain's processes run on every CPU this process may use.
pub fn unpin_chain(pids: &[u32]) -> usize {
    let cpus = allowed_cpus();
    pids.iter().filter(|&&pid| set_cpus(pid, &cpus).is_ok()).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slices_are_contiguous_and_cover_every_cpu() {
        let cpus = [0, 1];
        let of: Vec<usize> = (0..5).map(|j| slice_cpu(j, 5, &cpus)).collect();
        assert_eq!(of, [0, 0, 0, 1, 1]);
        let one = [3];
        assert!((0..7).all(|j| slice_cpu(j, 7, &one) == 3));
        let many = [0, 1, 2, 3];
        assert_eq!((0..2).map(|j| slice_cpu(j, 2, &many)).collect::<Vec<_>>(), [0, 1]);
    }

    #[test]
    fn pinning_ourselves_round_trips() {
        let cpus = allowed_cpus();
        assert!(!cpus.is_empty());
        // The test runs in a thread of its own: pin that thread (its tid), not the process.
        // SAFETY: gettid has no preconditions.
        let me = unsafe { libc::gettid() } as u32;
        set_cpus(me, &cpus[..1]).expect("pin to one allowed CPU");
        assert_eq!(allowed_cpus(), cpus[..1].to_vec());
        set_cpus(me, &cpus).expect("restore");
        assert_eq!(allowed_cpus(), cpus);
    }
}
