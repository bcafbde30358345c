//! Looks at the file system and process limits: the files of a domain (by prefix), the
//! descriptors of this process, and the monitor of a node that died before writing its
//! details ([`remove_dead_node_monitor`]), which iceoryx2 0.10 cannot find; and what
//! they say about a failed creation ([`classify`]).

use std::collections::BTreeSet;
use std::os::fd::BorrowedFd;
use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use rustix::io::{fcntl_getfd, fcntl_setfd, FdFlags};
use rustix::net::{getpeername, getsockname, SocketAddrUnix};
use rustix::process::{getrlimit, setrlimit, Resource, Rlimit};

use super::{names, TransportError};

/// Where POSIX shared memory objects live on Linux.
const SHM_DIR: &str = "/dev/shm";

/// iceoryx2's creation errors do not carry errno. When one happens, look at the process
/// and the system: an exhausted descriptor table or a full /dev/shm is the likely cause
/// at scale, and deserves its own error.
pub(super) fn classify(error: TransportError) -> TransportError {
    if let Some((open, limit)) = fd_usage() {
        if open + 4 >= limit {
            return TransportError::FdLimit { what: error.to_string(), open, limit };
        }
    }
    if let Some(free_bytes) = shm_free_bytes() {
        if free_bytes < 1 << 20 {
            return TransportError::ShmFull { what: error.to_string(), free_bytes };
        }
    }
    error
}

fn iceoryx2_root() -> PathBuf {
    match names::domain_config("wc_probe_") {
        Ok(c) => PathBuf::from(c.global.root_path().to_string()),
        Err(_) => PathBuf::from(Config::default().global.root_path().to_string()),
    }
}

/// Every entry of `dir` (recursively) whose file name satisfies `keep`.
fn walk(dir: &Path, depth: usize, keep: &mut dyn FnMut(&str) -> bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let path = entry.path();
        if keep(&name) {
            out.push(path.clone());
        }
        if depth > 0 && entry.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            walk(&path, depth - 1, keep, out);
        }
    }
}

fn all_matching(keep: &mut dyn FnMut(&str) -> bool) -> Vec<PathBuf> {
    let mut out = Vec::new();
    walk(Path::new(SHM_DIR), 0, keep, &mut out);
    walk(&iceoryx2_root(), 3, keep, &mut out);
    out
}

/// Whether `dir` is a node's directory under iceoryx2's root (`<root>/nodes/<id>`).
pub(super) fn is_node_dir(dir: &Path) -> bool {
    dir.parent().is_some_and(|p| p == iceoryx2_root().join("nodes"))
}

/// Files in /dev/shm and under iceoryx2's root whose name starts with `prefix`.
pub(super) fn files_with_prefix(prefix: &str) -> Vec<PathBuf> {
    all_matching(&mut |name| name.starts_with(prefix))
}

/// Tags of all domains that have files and whose tag starts with `tag_prefix`.
pub(super) fn domain_tags(tag_prefix: &str) -> BTreeSet<String> {
    let mut tags = BTreeSet::new();
    all_matching(&mut |name| {
        if let Some(tag) = names::tag_of_file(name) {
            if tag.starts_with(tag_prefix) {
                tags.insert(tag.to_owned());
            }
        }
        false
    });
    tags
}

/// (open descriptors, soft limit) of this process.
pub(super) fn fd_usage() -> Option<(u64, u64)> {
    let open = std::fs::read_dir("/proc/self/fd").ok()?.count() as u64;
    Some((open, getrlimit(Resource::Nofile).current.unwrap_or(u64::MAX)))
}

/// Raises the soft descriptor limit to the hard limit (best effort).
pub(super) fn raise_fd_limit() {
    let lim = getrlimit(Resource::Nofile);
    // `None` is unlimited.
    let below = match (lim.current, lim.maximum) {
        (Some(cur), Some(max)) => cur < max,
        (Some(_), None) => true,
        (None, _) => false,
    };
    if below {
        let _ = setrlimit(Resource::Nofile, Rlimit { current: lim.maximum, maximum: lim.maximum });
    }
}

/// Free bytes in /dev/shm.
pub(super) fn shm_free_bytes() -> Option<u64> {
    let st = rustix::fs::statvfs(SHM_DIR).ok()?;
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// Whether the unix socket `fd` is bound or connected to a path containing `prefix`.
fn unix_socket_has_prefix(fd: BorrowedFd<'_>, prefix: &[u8]) -> bool {
    let local = getsockname(fd).ok();
    let peer = getpeername(fd).ok().flatten();
    [local, peer].into_iter().flatten().any(|addr| {
        SocketAddrUnix::try_from(addr)
            .ok()
            .and_then(|u| u.path_bytes().map(|p| p.windows(prefix.len()).any(|w| w == prefix)))
            .unwrap_or(false)
    })
}

/// iceoryx2 0.10 opens most of its files and sockets *without* `O_CLOEXEC` (node monitor
/// and lock files, static service files, port tags, unix datagram sockets; only the
/// `/dev/shm` segments have it). Every process spawned afterwards would inherit them: the
/// orchestrator's ~4 descriptors per robot would end up in every robot. This marks every
/// descriptor of the domain close-on-exec. Returns how many were changed.
pub(super) fn set_cloexec_on_domain_fds(prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir("/proc/self/fd") else {
        return 0;
    };
    let fds: Vec<i32> = entries.flatten().filter_map(|e| e.file_name().to_str()?.parse().ok()).collect();
    let mut changed = 0;
    for fd in fds {
        if fd <= 2 {
            continue;
        }
        // Already close-on-exec: nothing to do, and no readlink. The orchestrator scans
        // again after every new notifier, so with thousands of descriptors the readlinks
        // made stopping 2000 robots quadratic (minutes of `readlink` in shutdown).
        // SAFETY: F_GETFD on a descriptor of this process only reads its flags.
        let flags = unsafe { libc::fcntl(fd, libc::F_GETFD) };
        if flags < 0 || flags & libc::FD_CLOEXEC != 0 {
            continue;
        }
        let Ok(target) = std::fs::read_link(format!("/proc/self/fd/{fd}")) else {
            continue;
        };
        // SAFETY: `fd` is open in this process (just listed in /proc/self/fd, and this
        // runs while the domain's objects that own it are alive); the borrow ends here.
        let fd = unsafe { BorrowedFd::borrow_raw(fd) };
        let target = target.to_string_lossy();
        let ours = if target.starts_with("socket:") {
            unix_socket_has_prefix(fd, prefix.as_bytes())
        } else {
            target.contains(prefix)
        };
        if !ours {
            continue;
        }
        if let Ok(flags) = fcntl_getfd(fd) {
            if !flags.contains(FdFlags::CLOEXEC) && fcntl_setfd(fd, flags | FdFlags::CLOEXEC).is_ok() {
                changed += 1;
            }
        }
    }
    changed
}

/// Removes the monitor files (`<prefix><node id>.node_monitor*`) of a node whose monitor
/// reports it dead and whose details were never written. Returns how many were removed.
pub(super) fn remove_dead_node_monitor(prefix: &str, node_id: u128) -> std::io::Result<usize> {
    let stem = format!("{prefix}{node_id}.node_monitor");
    let mut removed = 0;
    for path in all_matching(&mut |name| name.starts_with(&stem)) {
        match std::fs::remove_file(&path) {
            Ok(()) => removed += 1,
            // Another process's cleanup got there first.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(removed)
}
