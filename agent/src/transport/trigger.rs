//! Event notifiers that always fire their trigger, and the socket-flavoured service type
//! that uses one.
//!
//! # Why: iceoryx2 0.10 can lose a wake
//!
//! iceoryx2's event (`iceoryx2_cal::event::common`) keeps a `notification_state` in the
//! listener's shared memory (IDLE, PENDING, NOTIFIED) so that a notifier skips the trigger
//! (the datagram or `sem_post`) while one is outstanding. A notifier moves it
//! IDLE -> PENDING, fires the trigger, then PENDING -> NOTIFIED; the listener moves it
//! NOTIFIED -> IDLE before it waits and stores IDLE after each wait. The last step of the
//! notifier can land late:
//!
//! ```text
//! listener: wait returns, store IDLE
//! notifier: IDLE -> PENDING, fire trigger
//! listener: drain (consumes the trigger and the event bits), return, wait again (PENDING)
//! notifier: PENDING -> NOTIFIED                           <- preempted until here
//! notifier: (next notify) sees NOTIFIED, sets its bit, skips the trigger
//! listener: sleeps until its timeout with a bit set       <- the lost wake
//! ```
//!
//! On two cores with many robots the notifier is often preempted right after the trigger
//! woke the listener, so this happened about once per 20 000 robot-steps: a robot then
//! sat out its whole wait slice (250 ms in the runtime, the full deadline in a test) with
//! its neighbour's state in plain sight.
//!
//! # The fix
//!
//! [`AlwaysTrigger`] wraps a trigger and, before firing it, sets the state to
//! [`UNTRACKED`], a value iceoryx2 never writes. Every compare-and-swap iceoryx2 makes
//! on the state then fails until the listener's next store of IDLE, so a notifier never
//! sees NOTIFIED unless a PENDING notifier is still before its own `notify`, which then
//! fires *after* the skipping notifier set its bit. Every notification is therefore
//! followed by a trigger, as it was before iceoryx2 0.10 added the shortcut. The robots
//! need no shortcut: they notify a neighbour only when it said it is waiting
//! (`agent::process::wake`).
//!
//! That still leaves one notifier's wake in the hands of another: a notifier that moved
//! the state IDLE -> PENDING and is preempted before its own firing lets a second
//! notifier move it PENDING -> NOTIFIED, and a third then skips its trigger, its bit left
//! for the first one's late firing to report. With 1000 robots on 2 cores a preempted
//! robot can wait hundreds of milliseconds for a CPU. The semaphore listener
//! (`semaphore::SemaphoreWaiter`) therefore also marks the state [`UNTRACKED`] each time
//! it empties its trigger, which iceoryx2 does just before it reads the event bits: a
//! notifier can then only have seen IDLE or NOTIFIED before that mark, so its bit is set
//! before the listener reads them. The socket flavour keeps iceoryx2's own listener and
//! only the notifier side of the fix.

use core::fmt::Debug;
use core::marker::PhantomData;
use core::ptr::NonNull;

use iceoryx2::prelude::FileName;
use iceoryx2_bb_concurrency::atomic::{AtomicU8, Ordering};
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::dynamic_storage::DynamicStorage;
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::event_state::EventState;
use iceoryx2_cal::event::trigger::unix_datagram_socket::{UnixDatagramHandle, UnixDatagramWaiter};
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State};
use iceoryx2_cal::event::{NotifierNotifyError, NotifierOpenError};
use iceoryx2_cal::*;

/// The `notification_state` value that no compare-and-swap of iceoryx2 expects (it uses
/// 0, 1 and 2).
pub const UNTRACKED: u8 = 3;

/// The event's `notification_state` byte, from the trigger's `mgmt` that iceoryx2 hands a
/// notifier (`open`) or a listener (`create`): it passes `&state.handle` of the event's
/// `State` in shared memory (also for a zero-sized `M`, a field place has its field's
/// address). `State` is `repr(C)`, so the state byte sits at a fixed distance from it.
pub fn state_byte<E: EventState, M: ZeroCopySend + Send + Sync + Debug>(mgmt: *const M) -> *const AtomicU8 {
    let handle = core::mem::offset_of!(State<E, M>, handle);
    let notification = core::mem::offset_of!(State<E, M>, notification_state);
    (mgmt as *const u8).wrapping_sub(handle).wrapping_add(notification) as *const AtomicU8
}

/// A notifier trigger `H` that marks the event's state [`UNTRACKED`] before each firing
/// (see the module docs).
pub struct AlwaysTrigger<E, M, S, H> {
    inner: H,
    state: *const AtomicU8,
    _data: PhantomData<(E, M, S)>,
}

impl<E, M, S, H: Debug> Debug for AlwaysTrigger<E, M, S, H> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("AlwaysTrigger").field("inner", &self.inner).finish()
    }
}

// SAFETY: the extra field points at an atomic in shared memory that the event's storage
// (owned by the same iceoryx2 notifier) keeps mapped; atomics are for concurrent use.
unsafe impl<E, M, S, H: Send> Send for AlwaysTrigger<E, M, S, H> {}
// SAFETY: as above.
unsafe impl<E, M, S, H: Sync> Sync for AlwaysTrigger<E, M, S, H> {}

impl<E, M, S, H: Abandonable> Abandonable for AlwaysTrigger<E, M, S, H> {
    unsafe fn abandon_in_place(mut this: NonNull<Self>) {
        // SAFETY: forwarded to the wrapped trigger, as iceoryx2 would call it.
        unsafe { H::abandon_in_place(NonNull::from_mut(&mut this.as_mut().inner)) };
    }
}

impl<E, M, S, H> HandlerInterface<E, M, S> for AlwaysTrigger<E, M, S, H>
where
    E: EventState,
    M: ZeroCopySend + Send + Sync + Debug,
    S: DynamicStorage<State<E, M>>,
    H: HandlerInterface<E, M, S>,
{
    fn open(name: &FileName, config: &Configuration, mgmt: &M) -> Result<Self, NotifierOpenError> {
        let inner = H::open(name, config, mgmt)?;
        Ok(Self { inner, state: state_byte::<E, M>(mgmt), _data: PhantomData })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        // SAFETY: `state` points into the mapped event storage (see `open`).
        unsafe { (*self.state).store(UNTRACKED, Ordering::SeqCst) };
        self.inner.notify()
    }
}

ipc_service_with_event!(
    /// `iceoryx2::service::ipc::Service` with [`SocketEvent`] events: the unix-datagram
    /// flavour of [`super::EventMechanism`].
    SocketService,
    SocketEvent
);

type SocketStorage = dynamic_storage::posix_shared_memory::Storage<State<RelocatableCountingBitSet, ()>>;

/// iceoryx2's own unix-datagram event (`event::recommended::Ipc`) with an
/// [`AlwaysTrigger`] notifier.
pub type SocketEvent = EventImpl<
    RelocatableCountingBitSet,
    (),
    SocketStorage,
    AlwaysTrigger<
        RelocatableCountingBitSet,
        (),
        SocketStorage,
        UnixDatagramHandle<RelocatableCountingBitSet, SocketStorage>,
    >,
    UnixDatagramWaiter<RelocatableCountingBitSet, SocketStorage>,
>;

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::MaybeUninit;
    use core::sync::atomic::AtomicUsize;
    use iceoryx2::prelude::SemanticString;
    use iceoryx2_bb_elementary_traits::relocatable_container::RelocatableContainer;
    use iceoryx2_cal::event::EventId;

    static FIRED: AtomicUsize = AtomicUsize::new(0);

    /// Counts its firings, and sees the state its wrapper set before them.
    #[derive(Debug)]
    struct Counting;

    impl Abandonable for Counting {
        unsafe fn abandon_in_place(_this: NonNull<Self>) {}
    }

    impl HandlerInterface<RelocatableCountingBitSet, (), SocketStorage> for Counting {
        fn open(_: &FileName, _: &Configuration, _: &()) -> Result<Self, NotifierOpenError> {
            Ok(Counting)
        }
        fn notify(&self) -> Result<(), NotifierNotifyError> {
            FIRED.fetch_add(1, core::sync::atomic::Ordering::SeqCst);
            Ok(())
        }
    }

    #[test]
    fn the_wrapper_finds_the_state_byte_and_marks_it_before_firing() {
        assert!(![0u8, 1, 2].contains(&UNTRACKED), "iceoryx2 uses 0, 1 and 2");
        // A State laid out as iceoryx2 lays it out, in local memory; the bit set is never
        // touched, so it may stay uninitialised.
        let state: State<RelocatableCountingBitSet, ()> = State {
            // SAFETY: never initialised or used; only its size matters for the layout.
            event: unsafe { RelocatableCountingBitSet::new_uninit(2) },
            handle: MaybeUninit::new(()),
            event_id_max: EventId::new(1),
            notification_state: AtomicU8::new(2), // NOTIFIED: the stuck state
        };
        let name = FileName::new(b"wc_trigger_test").unwrap();
        let config = Configuration {
            suffix: FileName::new(b".s").unwrap(),
            prefix: FileName::new(b"wc_").unwrap(),
            path_hint: iceoryx2::prelude::Path::new(b"/tmp").unwrap(),
        };
        // SAFETY: initialised above (a unit value).
        let mgmt = unsafe { state.handle.assume_init_ref() };
        let trigger =
            AlwaysTrigger::<RelocatableCountingBitSet, (), SocketStorage, Counting>::open(&name, &config, mgmt)
                .unwrap();
        let before = FIRED.load(core::sync::atomic::Ordering::SeqCst);
        trigger.notify().unwrap();
        assert_eq!(state.notification_state.load(Ordering::SeqCst), UNTRACKED);
        assert_eq!(FIRED.load(core::sync::atomic::Ordering::SeqCst), before + 1, "the wrapped trigger fired");
        assert_eq!(state.event_id_max, EventId::new(1), "nothing else was written");
    }
}
