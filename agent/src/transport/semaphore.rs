//! An iceoryx2 service type whose events are POSIX semaphores in shared memory instead of
//! a unix datagram per notification. Everything else is identical to
//! `iceoryx2::service::ipc::Service`, so nodes, pub-sub services and their cleanup are
//! shared with it; only event services differ (and are named differently, see
//! `names::wake_service`), so that a process using the other flavour fails with
//! `DoesNotExist` instead of hanging.
//!
//! # Why not `iceoryx2_cal::event::SemaphoreShmCountingBitSet`
//!
//! iceoryx2 0.10 ships a semaphore event, but its listener's `timed_wait` goes through
//! `UnnamedSemaphore::timed_wait`, which for the (default) monotonic clock is an
//! *adaptive sleep-poll* (`yield`, then `nanosleep` in growing steps until the timeout),
//! not a blocking wait: with 1000 robots on 2 cores that is exactly the polling that
//! starves the robots that have work. [`BlockingSemaphoreEvent`] is the same design with
//! a waiter that blocks in `sem_clockwait(CLOCK_MONOTONIC)` (a futex wait); notifiers
//! `sem_post` (a futex wake only when someone sleeps).
//!
//! iceoryx2's WaitSet needs file-descriptor based events and does not work with this
//! type; the transport waits on its single listener, so it does not need one.

use core::cell::UnsafeCell;
use core::fmt::Debug;
use core::marker::PhantomData;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::sync::atomic::{AtomicBool, Ordering};
use core::time::Duration;

use iceoryx2::prelude::{FileName, Path};
use iceoryx2_bb_concurrency::atomic::{AtomicU8, Ordering as IoxOrdering};
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::dynamic_storage::DynamicStorage;
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::event_state::EventState;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};
use iceoryx2_cal::*;

use super::trigger::{self, AlwaysTrigger, UNTRACKED};

extern "C" {
    // glibc >= 2.30; not (yet) in the libc crate for linux-gnu.
    fn sem_clockwait(sem: *mut libc::sem_t, clockid: libc::clockid_t, abstime: *const libc::timespec) -> libc::c_int;
}

ipc_service_with_event!(
    /// `ipc::Service` with [`BlockingSemaphoreEvent`] events.
    SemaphoreService,
    BlockingSemaphoreEvent
);

type Storage = dynamic_storage::posix_shared_memory::Storage<State<RelocatableCountingBitSet, SemaphoreMgmt>>;

/// The event concept: iceoryx2's shared-memory event state (counting bit set) plus a
/// process-shared POSIX semaphore as trigger, posted on every notification
/// ([`AlwaysTrigger`]: iceoryx2's skip-the-trigger shortcut can lose a wake).
pub type BlockingSemaphoreEvent = EventImpl<
    RelocatableCountingBitSet,
    SemaphoreMgmt,
    Storage,
    AlwaysTrigger<
        RelocatableCountingBitSet,
        SemaphoreMgmt,
        Storage,
        SemaphoreNotifier<RelocatableCountingBitSet, Storage>,
    >,
    SemaphoreWaiter<RelocatableCountingBitSet, Storage>,
>;

/// Lives in the listener's shared memory: a `pshared` semaphore (glibc's `sem_t` is
/// position independent) and a flag set once it is initialised.
#[repr(C)]
pub struct SemaphoreMgmt {
    sem: UnsafeCell<libc::sem_t>,
    initialized: AtomicBool,
}

impl Debug for SemaphoreMgmt {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SemaphoreMgmt").field("initialized", &self.initialized.load(Ordering::Relaxed)).finish()
    }
}

// SAFETY: a process-shared semaphore and an atomic flag; no pointers, valid at any address.
unsafe impl ZeroCopySend for SemaphoreMgmt {}
// SAFETY: sem_t is designed for concurrent use from many threads and processes.
unsafe impl Send for SemaphoreMgmt {}
// SAFETY: as above.
unsafe impl Sync for SemaphoreMgmt {}

impl SemaphoreMgmt {
    fn sem(&self) -> *mut libc::sem_t {
        self.sem.get()
    }
}

/// Notifier side: posts the listener's semaphore.
#[derive(Debug)]
pub struct SemaphoreNotifier<E, S> {
    mgmt: *const SemaphoreMgmt,
    _data: PhantomData<(E, S)>,
}

// SAFETY: only used to sem_post a process-shared semaphore.
unsafe impl<E, S> Send for SemaphoreNotifier<E, S> {}
// SAFETY: as above.
unsafe impl<E, S> Sync for SemaphoreNotifier<E, S> {}

impl<E, S> Abandonable for SemaphoreNotifier<E, S> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E: EventState, S: DynamicStorage<State<E, SemaphoreMgmt>>> HandlerInterface<E, SemaphoreMgmt, S>
    for SemaphoreNotifier<E, S>
{
    fn open(_name: &FileName, _config: &Configuration, mgmt: &SemaphoreMgmt) -> Result<Self, NotifierOpenError> {
        if !mgmt.initialized.load(Ordering::Acquire) {
            return Err(NotifierOpenError::InitializationNotYetFinalized);
        }
        // iceoryx2's event keeps the storage (and so this mapping) alive as long as the
        // handle, exactly as for its own semaphore trigger.
        Ok(Self { mgmt, _data: PhantomData })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        // SAFETY: mgmt points into the mapped, initialised event storage.
        if unsafe { libc::sem_post((*self.mgmt).sem()) } == 0 {
            return Ok(());
        }
        match std::io::Error::last_os_error().raw_os_error() {
            Some(libc::EOVERFLOW) => Err(NotifierNotifyError::BufferIsFull),
            Some(libc::EINVAL) => Err(NotifierNotifyError::Disconnected),
            _ => Err(NotifierNotifyError::InternalFailure),
        }
    }
}

/// Listener side: owns (initialises and destroys) the semaphore and blocks on it.
#[derive(Debug)]
pub struct SemaphoreWaiter<E, S> {
    mgmt: *mut SemaphoreMgmt,
    /// The event's notification state, marked [`UNTRACKED`] whenever the trigger is
    /// emptied (see `trigger`'s docs: no notifier's skipped trigger then waits for
    /// another notifier's).
    state: *const AtomicU8,
    _data: PhantomData<(E, S)>,
}

// SAFETY: only used to wait on a process-shared semaphore.
unsafe impl<E, S> Send for SemaphoreWaiter<E, S> {}
// SAFETY: as above.
unsafe impl<E, S> Sync for SemaphoreWaiter<E, S> {}

impl<E, S> SemaphoreWaiter<E, S> {
    fn sem(&self) -> *mut libc::sem_t {
        // SAFETY: mgmt points into the mapped storage this waiter initialised.
        unsafe { (*self.mgmt).sem() }
    }

    /// sem_trywait: Ok(true) if a count was taken.
    fn try_take(&self) -> Result<bool, ListenerWaitError> {
        // SAFETY: initialised semaphore.
        if unsafe { libc::sem_trywait(self.sem()) } == 0 {
            return Ok(true);
        }
        match std::io::Error::last_os_error().raw_os_error() {
            Some(libc::EAGAIN) => Ok(false),
            Some(libc::EINTR) => Err(ListenerWaitError::InterruptSignal),
            _ => Err(ListenerWaitError::InternalFailure),
        }
    }

    fn destroy(&mut self) {
        // SAFETY: this waiter initialised the semaphore; notifiers only post to it while
        // the storage exists, and posting to a destroyed glibc semaphore is harmless.
        unsafe {
            if (*self.mgmt).initialized.swap(false, Ordering::AcqRel) {
                libc::sem_destroy(self.sem());
            }
        }
    }
}

impl<E, S> Abandonable for SemaphoreWaiter<E, S> {
    unsafe fn abandon_in_place(mut this: NonNull<Self>) {
        // SAFETY: called by iceoryx2 instead of Drop.
        unsafe { this.as_mut().destroy() };
    }
}

impl<E, S> Drop for SemaphoreWaiter<E, S> {
    fn drop(&mut self) {
        self.destroy();
    }
}

impl<E: EventState, S: DynamicStorage<State<E, SemaphoreMgmt>>> WaiterInterface<E, SemaphoreMgmt, S>
    for SemaphoreWaiter<E, S>
{
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    unsafe fn remove(_name: &FileName, _config: &Configuration) -> Result<bool, NamedConceptRemoveError> {
        // nothing outside the event storage, which iceoryx2 removes itself
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &mut MaybeUninit<SemaphoreMgmt>,
    ) -> Result<Self, ListenerCreateError> {
        let ptr = mgmt.as_mut_ptr();
        // SAFETY: ptr is the uninitialised slot in the new event storage; the semaphore is
        // initialised in place (a sem_t must not be moved once initialised).
        unsafe {
            core::ptr::addr_of_mut!((*ptr).initialized).write(AtomicBool::new(false));
            let sem = core::ptr::addr_of_mut!((*ptr).sem) as *mut libc::sem_t;
            if libc::sem_init(sem, 1, 0) != 0 {
                return Err(ListenerCreateError::InternalFailure);
            }
            (*ptr).initialized.store(true, Ordering::Release);
        }
        Ok(Self { mgmt: ptr, state: trigger::state_byte::<E, SemaphoreMgmt>(ptr), _data: PhantomData })
    }

    // The waits take only the count they woke on and leave the rest: iceoryx2's
    // `drain_events` (the only caller of the three, `iceoryx2-cal` 0.10
    // `event/common.rs`) stores IDLE after every wait call and then always calls
    // `empty_buffer` before it reads the event bits. Emptying here as well did that work
    // twice, and the mark stored here was overwritten by that IDLE at once.
    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        self.try_take().map(|_| ())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        let mut now = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: clock_gettime writes into now.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now) };
        let total = now.tv_nsec as u128 + timeout.subsec_nanos() as u128;
        let deadline = libc::timespec {
            tv_sec: now
                .tv_sec
                .saturating_add(timeout.as_secs().min(i64::MAX as u64 / 2) as libc::time_t)
                .saturating_add((total / 1_000_000_000) as libc::time_t),
            tv_nsec: (total % 1_000_000_000) as _,
        };
        // SAFETY: initialised semaphore, valid absolute deadline.
        if unsafe { sem_clockwait(self.sem(), libc::CLOCK_MONOTONIC, &deadline) } == 0 {
            return Ok(());
        }
        match std::io::Error::last_os_error().raw_os_error() {
            Some(libc::ETIMEDOUT) => Ok(()),
            Some(libc::EINTR) => Err(ListenerWaitError::InterruptSignal),
            _ => Err(ListenerWaitError::InternalFailure),
        }
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        // SAFETY: initialised semaphore.
        if unsafe { libc::sem_wait(self.sem()) } == 0 {
            return Ok(());
        }
        match std::io::Error::last_os_error().raw_os_error() {
            Some(libc::EINTR) => Err(ListenerWaitError::InterruptSignal),
            _ => Err(ListenerWaitError::InternalFailure),
        }
    }

    /// iceoryx2 calls this right before it reads the event bits (and after its store of
    /// IDLE): the mark comes first, so a notifier that skipped its trigger set its bit
    /// before they are read.
    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        // SAFETY: `state` points into the event storage this waiter's listener maps.
        unsafe { (*self.state).store(UNTRACKED, IoxOrdering::SeqCst) };
        while self.try_take()? {}
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::SemanticString;
    use iceoryx2_bb_elementary_traits::relocatable_container::RelocatableContainer;
    use iceoryx2_cal::event::EventId;

    /// The listener marks the event's state on the `State` it lives in whenever it empties
    /// its trigger, and empties every pending count.
    #[test]
    fn emptying_the_trigger_marks_the_state_and_takes_every_count() {
        // A State laid out as iceoryx2 lays it out, in local memory; the bit set is never
        // touched, so it may stay uninitialised.
        let mut state: State<RelocatableCountingBitSet, SemaphoreMgmt> = State {
            // SAFETY: never initialised or used; only its size matters for the layout.
            event: unsafe { RelocatableCountingBitSet::new_uninit(2) },
            handle: MaybeUninit::uninit(),
            event_id_max: EventId::new(1),
            notification_state: AtomicU8::new(2), // NOTIFIED
        };
        let name = FileName::new(b"wc_semaphore_test").unwrap();
        let config = Configuration {
            suffix: FileName::new(b".s").unwrap(),
            prefix: FileName::new(b"wc_").unwrap(),
            path_hint: Path::new(b"/tmp").unwrap(),
        };
        let waiter = SemaphoreWaiter::<RelocatableCountingBitSet, Storage>::create(&name, &config, &mut state.handle)
            .expect("a semaphore in local memory");
        for _ in 0..3 {
            // SAFETY: initialised by create.
            assert_eq!(unsafe { libc::sem_post(waiter.sem()) }, 0);
        }
        waiter.empty_buffer().unwrap();
        assert_eq!(state.notification_state.load(IoxOrdering::SeqCst), UNTRACKED);
        assert!(!waiter.try_take().unwrap(), "every count taken");
        assert_eq!(state.event_id_max, EventId::new(1), "nothing else was written");
    }
}
