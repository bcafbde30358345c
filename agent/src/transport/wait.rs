//! How one wait on a robot's wake event ends, whatever carries the wakes (the futex
//! words of `futex` or iceoryx2's event services in `iox`): below both.

/// How one wait on a robot's wake event ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Waited {
    /// A wake was consumed.
    Woken,
    /// The whole timeout passed without one.
    TimedOut,
    /// It returned without a wake before the timeout (a spurious return): wait on.
    Early,
}

/// A failed listener wait.
pub(super) enum WaitError {
    /// A signal interrupted the wait (EINTR).
    Interrupted,
    /// Anything else, rendered.
    Other(String),
}
