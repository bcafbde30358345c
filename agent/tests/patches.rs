//! The two patched iceoryx2 crates (`agent/patches/`, README there): each patched function
//! gives what the original gives, and does what the patch is for (checked without timing).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use proptest::prelude::*;

/// Counts each thread's allocations (the tests run in parallel threads).
struct Counting;
thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: forwards to the system allocator; the counter is a const-initialised
// thread-local (no allocation of its own).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// iceoryx2-bb-container 0.10.0's `as_escaped_string`, as released (the reference).
fn escaped_as_released(bytes: &[u8]) -> String {
    String::from_utf8(
        bytes
            .iter()
            .flat_map(|c| match *c {
                b'\t' => vec![b'\\', b't'].into_iter(),
                b'\r' => vec![b'\\', b'r'].into_iter(),
                b'\n' => vec![b'\\', b'n'].into_iter(),
                b'\x20'..=b'\x7f' => vec![*c].into_iter(),
                _ => {
                    let hex_digits: &[u8; 16] = b"0123456789abcdef";
                    vec![b'\\', b'x', hex_digits[(c >> 4) as usize], hex_digits[(c & 0xf) as usize]].into_iter()
                }
            })
            .collect::<Vec<u8>>(),
    )
    .unwrap_or_default()
}

proptest! {
    #[test]
    fn escaped_strings_are_the_released_ones(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        prop_assert_eq!(iceoryx2_bb_container::string::as_escaped_string(&bytes), escaped_as_released(&bytes));
    }
}

#[test]
fn an_escaped_string_is_one_allocation_not_one_a_byte() {
    let path = b"/dev/shm/wc-iox2/services/wc_run-123-0-abc_8a7fd48c53066413be975e5f4ac8716979da69c7.service\t\x01";
    let before = allocations();
    let text = iceoryx2_bb_container::string::as_escaped_string(path);
    let made = allocations() - before;
    assert!(text.ends_with("\\t\\x01"), "{text}");
    // As released it made one a byte and then some: 98 for these 93 bytes.
    assert!(made <= 2, "{made} allocations for {} bytes", path.len());
}

/// The host pid as /proc says (the first NSpid entry, else the pid).
fn host_pid_from_proc() -> i32 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("NSpid:"))
        .and_then(|l| l.split_whitespace().next().and_then(|p| p.parse().ok()))
        .unwrap_or_else(|| i32::try_from(std::process::id()).unwrap_or(-1))
}

#[test]
fn the_host_pid_is_read_once_a_process_and_again_after_a_fork() {
    // SAFETY: gethostpid has no preconditions.
    let first = unsafe { iceoryx2_pal_posix::posix::gethostpid() };
    assert_eq!(first, host_pid_from_proc());
    // Cached: a second call reads nothing and allocates nothing (as released it read
    // /proc/self/status into a new String each time).
    let before = allocations();
    // SAFETY: as above.
    let again = unsafe { iceoryx2_pal_posix::posix::gethostpid() };
    assert_eq!(again, first);
    assert_eq!(allocations() - before, 0, "the second call read /proc again");
    // A forked child has a pid of its own, and so a host pid of its own: the cache is
    // keyed on getpid(), so the child does not see the parent's.
    let mut fds = [0; 2];
    // SAFETY: pipe fills fds.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    // SAFETY: the child calls gethostpid (open, read, close, malloc: glibc's malloc is
    // fork-safe) and async-signal-safe functions, then _exit.
    let child = unsafe { libc::fork() };
    assert!(child >= 0, "fork failed");
    if child == 0 {
        // SAFETY: in the child: see above.
        unsafe {
            let mine = iceoryx2_pal_posix::posix::gethostpid();
            let pid = libc::getpid();
            let out = [mine, pid];
            libc::write(fds[1], out.as_ptr().cast(), std::mem::size_of_val(&out));
            libc::_exit(0);
        }
    }
    let mut got = [0i32; 2];
    // SAFETY: reads into got, then reaps the child.
    let read = unsafe { libc::read(fds[0], got.as_mut_ptr().cast(), std::mem::size_of_val(&got)) };
    let mut status = 0;
    // SAFETY: our own child.
    unsafe { libc::waitpid(child, &mut status, 0) };
    // SAFETY: our own descriptors.
    unsafe { libc::close(fds[0]) };
    // SAFETY: as above.
    unsafe { libc::close(fds[1]) };
    assert_eq!(read, std::mem::size_of_val(&got) as isize);
    assert_ne!(got[0], first, "the child got its parent's host pid");
    // Outside a pid namespace the host pid is the pid; inside one the child's differs
    // from the parent's all the same (checked above).
    if first == i32::try_from(std::process::id()).unwrap_or(-1) {
        assert_eq!(got[0], got[1]);
    }
}
