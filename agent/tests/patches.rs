//! The three patched iceoryx2 crates (`vendor/`, README there): each patched function
//! gives what the original gives, and does what the patch is for (checked without timing).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use proptest::prelude::*;
use wavechain_agent::transport::{remove_domain_if_last, Domain};

/// Counts each thread's allocations and the bytes they asked for (the tests run in
/// parallel threads).
struct Counting;
thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    static BYTES: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

fn allocated_bytes() -> usize {
    BYTES.with(Cell::get)
}

// SAFETY: forwards to the system allocator; the counter is a const-initialised
// thread-local (no allocation of its own).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        BYTES.with(|n| n.set(n.get() + layout.size()));
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // A growing String (a `format!`) reallocates: count what it grows by.
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        BYTES.with(|n| n.set(n.get() + new_size.saturating_sub(layout.size())));
        // SAFETY: the caller's contract, passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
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

/// What iceoryx2 logged of failures to create a port: `(origin, message)` (at most
/// [`LOG_CAPTURE_MAX`] lines).
static LOGGED: std::sync::Mutex<Vec<(String, String)>> = std::sync::Mutex::new(Vec::new());
const LOG_CAPTURE_MAX: usize = 64;

struct Capture;

impl iceoryx2_log::Log for Capture {
    fn log(&self, _level: iceoryx2_log::LogLevel, origin: std::fmt::Arguments, message: std::fmt::Arguments) {
        let message = message.to_string();
        if !message.contains("Failed to create new") {
            return;
        }
        if let Ok(mut logged) = LOGGED.lock() {
            if logged.len() < LOG_CAPTURE_MAX {
                logged.push((origin.to_string(), message));
            }
        }
    }
}

fn logged_with(message: &str) -> Vec<String> {
    LOGGED
        .lock()
        .map(|l| l.iter().filter(|(_, m)| m.contains(message)).map(|(o, _)| o.clone()).collect())
        .unwrap_or_default()
}

/// A domain of this test's own (as the runtime makes them: `wc_<tag>_`, under
/// `/dev/shm/wc-iox2/`) and an iceoryx2 node in it, with iceoryx2's debug lines captured.
fn capturing_node() -> (Domain, iceoryx2::node::Node<iceoryx2::service::ipc::Service>) {
    use iceoryx2::prelude::*;
    let domain = Domain::new(&Domain::unique_tag("patches")).expect("a domain");
    // After `Domain::new`, which turns iceoryx2's logs down once a process.
    static CAPTURE: Capture = Capture;
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        assert!(set_logger(&CAPTURE), "another logger was set first");
        set_log_level(LogLevel::Debug);
    });
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(domain.prefix().as_bytes()).expect("a valid prefix");
    if std::path::Path::new("/dev/shm/wc-iox2").is_dir() {
        config.global.set_root_path(&Path::new(b"/dev/shm/wc-iox2/").expect("a valid path"));
    }
    let node = NodeBuilder::new().config(&config).create::<ipc::Service>().expect("a node");
    (domain, node)
}

/// Removes what is left of the domain once its node is gone, and checks nothing is.
fn remove_domain(domain: &Domain) {
    let gone = remove_domain_if_last(domain, std::time::Duration::from_secs(2)).expect("cleaning up");
    assert!(gone, "a node of the domain is still alive");
    assert_eq!(domain.leftover_files(), Vec::<std::path::PathBuf>::new());
}

/// A port is created without formatting its factory's `Debug` text (8.5 KB of a robot's
/// port factory, made for a log line only if creating fails); creating one that fails
/// still logs that text as its origin, and fails as released.
#[test]
fn a_port_formats_its_debug_text_only_when_creating_it_fails() {
    use iceoryx2::port::reader::ReaderCreateError;
    use iceoryx2::port::writer::WriterCreateError;
    use iceoryx2::prelude::*;
    let (domain, node) = capturing_node();
    let name = ServiceName::new("wc/patches/ports").expect("a valid name");
    let service = node
        .service_builder(&name)
        .blackboard_creator::<u64>()
        .add::<u64>(0, 0)
        .max_readers(1)
        .create()
        .expect("a blackboard");
    let text = format!("{:?}", service.writer_builder()).len();
    assert!(text > 4000, "the factory's Debug text is {text} bytes: the check below means nothing");

    let before = allocated_bytes();
    let writer = service.writer_builder().create().expect("a writer");
    let writer_bytes = allocated_bytes() - before;
    let before = allocated_bytes();
    let reader = service.reader_builder().create().expect("a reader");
    let reader_bytes = allocated_bytes() - before;
    // As released each made a String of the whole text first (at least `text` bytes).
    assert!(writer_bytes < text / 2, "creating a writer allocated {writer_bytes} bytes (Debug text: {text})");
    assert!(reader_bytes < text / 2, "creating a reader allocated {reader_bytes} bytes (Debug text: {text})");

    // One writer and one reader at most: the second of each fails, as released, and logs
    // its builder's Debug text as the origin.
    assert!(matches!(service.writer_builder().create(), Err(WriterCreateError::ExceedsMaxSupportedWriters)));
    assert!(matches!(service.reader_builder().create(), Err(ReaderCreateError::ExceedsMaxSupportedReaders)));
    for (what, message) in [("PortFactoryWriter", "new Writer port"), ("PortFactoryReader", "new Reader port")] {
        let origins = logged_with(message);
        assert!(
            origins.iter().any(|o| o.contains(what) && o.contains("wc/patches/ports") && o.len() > text / 2),
            "no {what} Debug text logged: {origins:?}"
        );
    }
    drop((writer, reader, service, node));
    remove_domain(&domain);
}
