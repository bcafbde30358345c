//! Process-wide signal flags for the orchestrator: SIGINT/SIGTERM ask the run to stop;
//! SIGCHLD tells a supervisor to reap (so 1000 children are not polled every tick).
//!
//! The handlers (installed through `signal-hook`) only store to atomics; supervisors read
//! the flags. Each [`ChildEvents`] has its own SIGCHLD flag, so that several swarms in one
//! process (tests) do not take each other's events.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

use signal_hook::consts::{SIGCHLD, SIGINT, SIGTERM};
use signal_hook::SigId;

static INTERRUPT: OnceLock<Arc<AtomicUsize>> = OnceLock::new();

/// If `interrupts`, install the SIGINT/SIGTERM flag (once per process). A library user (a
/// test harness) may keep its own SIGINT handling by passing false.
pub fn install_handlers(interrupts: bool) {
    if interrupts {
        INTERRUPT.get_or_init(|| {
            let flag = Arc::new(AtomicUsize::new(0));
            for sig in [SIGINT, SIGTERM] {
                if let Err(e) = signal_hook::flag::register_usize(sig, flag.clone(), sig as usize) {
                    tracing::warn!("cannot handle signal {sig}: {e}");
                }
            }
            flag
        });
    }
}

/// The signal that asked to stop, if any.
pub fn interrupted() -> Option<i32> {
    match INTERRUPT.get().map_or(0, |f| f.load(Ordering::SeqCst)) {
        0 => None,
        s => i32::try_from(s).ok(),
    }
}

/// A SIGCHLD flag of one supervisor: set by every SIGCHLD after it was created.
#[derive(Debug)]
pub struct ChildEvents {
    flag: Arc<AtomicBool>,
    id: Option<SigId>,
}

impl ChildEvents {
    /// Registers the flag. If that fails the flag stays set, so the supervisor reaps at
    /// every tick instead (slower, still correct).
    pub fn new() -> ChildEvents {
        let flag = Arc::new(AtomicBool::new(false));
        let id = match signal_hook::flag::register(SIGCHLD, flag.clone()) {
            Ok(id) => Some(id),
            Err(e) => {
                tracing::warn!("cannot handle SIGCHLD ({e}): reaping at every tick");
                flag.store(true, Ordering::SeqCst);
                None
            }
        };
        ChildEvents { flag, id }
    }

    /// Whether a child changed state since the last [`ChildEvents::take`].
    pub fn pending(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// Clears the flag (before reaping: a change after this sets it again).
    pub fn take(&self) {
        if self.id.is_some() {
            self.flag.store(false, Ordering::SeqCst);
        }
    }
}

impl Default for ChildEvents {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for ChildEvents {
    fn drop(&mut self) {
        if let Some(id) = self.id.take() {
            signal_hook::low_level::unregister(id);
        }
    }
}
