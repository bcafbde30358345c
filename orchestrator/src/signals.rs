//! Process-wide signal flags for the orchestrator: SIGINT/SIGTERM ask the run to stop;
//! SIGCHLD tells supervisors to reap (so 1000 children are not polled every tick).
//!
//! Handlers only store to atomics (async-signal-safe); supervisors read the flags.

use std::sync::atomic::{AtomicI32, AtomicU64, Ordering};
use std::sync::Once;

static INTERRUPT: AtomicI32 = AtomicI32::new(0);
static CHILD_EVENTS: AtomicU64 = AtomicU64::new(0);

extern "C" fn on_interrupt(sig: libc::c_int) {
    INTERRUPT.store(sig, Ordering::SeqCst);
}

extern "C" fn on_child(_sig: libc::c_int) {
    CHILD_EVENTS.fetch_add(1, Ordering::SeqCst);
}

fn install(sig: libc::c_int, handler: extern "C" fn(libc::c_int)) {
    // Safety: sigaction with a handler that only touches atomics.
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = handler as usize;
        sa.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(sig, &sa, std::ptr::null_mut());
    }
}

/// Install the SIGCHLD counter (always) and, if `interrupts`, the SIGINT/SIGTERM flag.
/// A library user (a test harness) may keep its own SIGINT handling by passing false.
pub fn install_handlers(interrupts: bool) {
    static CHILD: Once = Once::new();
    static INT: Once = Once::new();
    CHILD.call_once(|| install(libc::SIGCHLD, on_child));
    if interrupts {
        INT.call_once(|| {
            install(libc::SIGINT, on_interrupt);
            install(libc::SIGTERM, on_interrupt);
        });
    }
}

/// The signal that asked to stop, if any.
pub fn interrupted() -> Option<i32> {
    match INTERRUPT.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// A counter that changes whenever a child changed state.
pub fn child_events() -> u64 {
    CHILD_EVENTS.load(Ordering::SeqCst)
}
