//! The wake-up of [`super::Ipc`]: an iceoryx2 event whose trigger is a
//! futex word in the listener's shared memory instead of a Unix datagram
//! socket (`ipc::Service`'s `UnixDatagramShmCountingBitSet`).
//!
//! Why (issue 17, BENCHMARKS.md "Wake-up path"): a socket listener's timed
//! wait is seven system calls (`fcntl` x 2 to block, `setsockopt` for the
//! timeout, `recvfrom`, `fcntl` x 2 back, `recvfrom` to drain) and every
//! notify a `sendto`, so a plain Unix-socket ring beat the zero-copy
//! pipeline. Here a notify is one atomic swap, plus `FUTEX_WAKE` only when
//! the listener sleeps; a wait is one `FUTEX_WAIT`, whose relative timeout
//! is an hrtimer (precise to the timer slack: realtime's bound needs no
//! `ppoll` of its own), and none at all when the notification is already
//! there.
//!
//! The word ([`FutexMgmt::word`]): `IDLE` -> `NOTIFIED` by a notifier;
//! `IDLE` -> `SLEEPING` by the listener before `FUTEX_WAIT`; a notifier that
//! swaps `SLEEPING` away wakes it. Lost wake-ups cannot happen: the notifier
//! activates the event id (iceoryx2's bit set) before it swaps, and the
//! listener drains the bit set after it wakes.
//!
//! A dead listener is still reported, as the socket did (the plant notices a
//! killed controller by `notify` reaching 0 listeners): the listener's thread
//! holds a robust, process-shared mutex ([`FutexMgmt::alive`]) for its
//! lifetime. When the process dies, even by SIGKILL and before it is reaped,
//! the kernel marks the mutex's owner dead, and a notifier's
//! `pthread_mutex_trylock` (no system call while the owner lives) returns
//! `EOWNERDEAD`: the notify fails with `Disconnected` and iceoryx2 drops the
//! connection, so `notify` counts one listener fewer. The same happens when
//! the listener is dropped (it unlocks).

use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::dynamic_storage::posix_shared_memory;
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::event_state::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{
    FileName, ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError, Path,
};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};
use std::cell::UnsafeCell;
use std::mem::MaybeUninit;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// The event of [`super::Ipc`]: iceoryx2's counting bit set of event ids in
/// POSIX shared memory, woken through [`FutexMgmt`].
pub type FutexEvent =
    EventImpl<RelocatableCountingBitSet, FutexMgmt, Storage, FutexNotifier, FutexListener>;

type Storage = posix_shared_memory::Storage<State<RelocatableCountingBitSet, FutexMgmt>>;

/// No notification pending, the listener is not asleep.
const IDLE: u32 = 0;
/// A notification is pending.
const NOTIFIED: u32 = 1;
/// The listener sleeps in `FUTEX_WAIT` on the word.
const SLEEPING: u32 = 2;

/// The trigger's part of the listener's shared memory.
#[repr(C)]
pub struct FutexMgmt {
    /// `IDLE`, `NOTIFIED` or `SLEEPING` (see the module doc).
    word: AtomicU32,
    /// Robust, process-shared; held by the listener's thread while it lives.
    alive: UnsafeCell<libc::pthread_mutex_t>,
}

impl std::fmt::Debug for FutexMgmt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FutexMgmt")
            .field("word", &self.word.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

// SAFETY: plain data in shared memory; the mutex is process-shared and only
// used through pthread calls, the word only atomically.
unsafe impl Send for FutexMgmt {}
// SAFETY: as above.
unsafe impl Sync for FutexMgmt {}
// SAFETY: no pointers; valid in any process that maps it.
unsafe impl ZeroCopySend for FutexMgmt {}

/// `FUTEX_WAIT` on `word` while it is `expected`, at most `timeout`
/// (relative, `CLOCK_MONOTONIC`). Returns false on EINTR (a signal).
fn futex_wait(word: &AtomicU32, expected: u32, timeout: Option<Duration>) -> bool {
    let ts = timeout.map(|t| libc::timespec {
        tv_sec: t.as_secs().min(i64::MAX as u64 / 2) as libc::time_t,
        tv_nsec: t.subsec_nanos() as libc::c_long,
    });
    let ts_ptr = ts
        .as_ref()
        .map_or(std::ptr::null(), |t| t as *const libc::timespec);
    // SAFETY: `word` is a valid aligned u32 for the call's duration; a
    // shared (not private) futex, as the word lives in shared memory.
    let rc = unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            expected,
            ts_ptr,
        )
    };
    rc == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR)
}

/// `FUTEX_WAKE` one waiter of `word`.
fn futex_wake(word: &AtomicU32) {
    // SAFETY: as in `futex_wait`.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, 1) };
}

/// Is the thread that holds `m.alive` (the listener's) still there?
fn listener_alive(m: &FutexMgmt) -> bool {
    // SAFETY: an initialized process-shared mutex in mapped shared memory.
    match unsafe { libc::pthread_mutex_trylock(m.alive.get()) } {
        // Held by a live thread (or by this very thread: a process that
        // notifies its own listener).
        libc::EBUSY | libc::EDEADLK => true,
        // Its owner died (we own it now), or it was released: gone. Unlock
        // without marking it consistent: it stays unrecoverable, so later
        // attempts fail at once with ENOTRECOVERABLE.
        0 | libc::EOWNERDEAD => {
            // SAFETY: this thread holds the mutex now.
            unsafe { libc::pthread_mutex_unlock(m.alive.get()) };
            false
        }
        _ => false,
    }
}

/// A notifier's trigger.
#[derive(Debug)]
pub struct FutexNotifier {
    /// Into the storage that the owning `Handle` maps, and drops after this.
    mgmt: NonNull<FutexMgmt>,
}

// SAFETY: the shared memory it points to is Send + Sync (`FutexMgmt`).
unsafe impl Send for FutexNotifier {}
// SAFETY: as above.
unsafe impl Sync for FutexNotifier {}

impl Abandonable for FutexNotifier {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl HandlerInterface<RelocatableCountingBitSet, FutexMgmt, Storage> for FutexNotifier {
    fn open(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &FutexMgmt,
    ) -> Result<Self, NotifierOpenError> {
        Ok(FutexNotifier {
            mgmt: NonNull::from(mgmt),
        })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        // SAFETY: the storage outlives this trigger (see `mgmt`).
        let m = unsafe { self.mgmt.as_ref() };
        if !listener_alive(m) {
            return Err(NotifierNotifyError::Disconnected);
        }
        if m.word.swap(NOTIFIED, Ordering::SeqCst) == SLEEPING {
            futex_wake(&m.word);
        }
        Ok(())
    }
}

/// A listener's trigger.
#[derive(Debug)]
pub struct FutexListener {
    /// Into the storage that the owning `Waiter` maps, and drops after this.
    mgmt: NonNull<FutexMgmt>,
}

// SAFETY: the shared memory it points to is Send + Sync (`FutexMgmt`).
unsafe impl Send for FutexListener {}
// SAFETY: as above.
unsafe impl Sync for FutexListener {}

impl Abandonable for FutexListener {
    // The mutex stays held: to the notifiers the listener is alive until
    // this process ends, when the kernel marks its owner dead.
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl Drop for FutexListener {
    fn drop(&mut self) {
        // SAFETY: the storage outlives this trigger; this thread locked the
        // mutex in `create` (a listener port stays on its thread).
        unsafe { libc::pthread_mutex_unlock(self.mgmt.as_ref().alive.get()) };
    }
}

impl FutexListener {
    fn mgmt(&self) -> &FutexMgmt {
        // SAFETY: the storage outlives this trigger (see `mgmt`).
        unsafe { self.mgmt.as_ref() }
    }

    /// Sleep until notified or until `timeout` has passed (`None`: no limit).
    fn wait(&self, timeout: Option<Duration>) -> Result<(), ListenerWaitError> {
        let word = &self.mgmt().word;
        let end = timeout.map(|t| Instant::now() + t);
        loop {
            if word
                .compare_exchange(IDLE, SLEEPING, Ordering::SeqCst, Ordering::SeqCst)
                .is_err()
            {
                // Notified before we slept.
                word.store(IDLE, Ordering::SeqCst);
                return Ok(());
            }
            let left = end.map(|e| e.saturating_duration_since(Instant::now()));
            let signalled = !futex_wait(word, SLEEPING, left);
            let was = word.swap(IDLE, Ordering::SeqCst);
            if was == NOTIFIED {
                return Ok(());
            }
            if signalled {
                return Err(ListenerWaitError::InterruptSignal);
            }
            if end.is_some_and(|e| Instant::now() >= e) {
                return Ok(());
            }
            // A spurious wake-up: sleep again for what is left.
        }
    }
}

impl WaiterInterface<RelocatableCountingBitSet, FutexMgmt, Storage> for FutexListener {
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    unsafe fn remove(
        _name: &FileName,
        _config: &Configuration,
    ) -> Result<bool, NamedConceptRemoveError> {
        // Nothing outside the event's storage, which iceoryx2 removes.
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(
        _name: &FileName,
        _config: &Configuration,
        mgmt: &mut MaybeUninit<FutexMgmt>,
    ) -> Result<Self, ListenerCreateError> {
        let p = mgmt.as_mut_ptr();
        // SAFETY: `p` is valid for writes; the mutex is initialized in place
        // (never moved afterwards) and locked by this, the listener's, thread.
        unsafe {
            std::ptr::addr_of_mut!((*p).word).write(AtomicU32::new(IDLE));
            let m = std::ptr::addr_of_mut!((*p).alive).cast::<libc::pthread_mutex_t>();
            let mut attr: libc::pthread_mutexattr_t = std::mem::zeroed();
            let ok = libc::pthread_mutexattr_init(&mut attr) == 0
                && libc::pthread_mutexattr_setpshared(&mut attr, libc::PTHREAD_PROCESS_SHARED) == 0
                && libc::pthread_mutexattr_setrobust(&mut attr, libc::PTHREAD_MUTEX_ROBUST) == 0
                && libc::pthread_mutex_init(m, &attr) == 0;
            libc::pthread_mutexattr_destroy(&mut attr);
            if !ok || libc::pthread_mutex_lock(m) != 0 {
                return Err(ListenerCreateError::InternalFailure);
            }
            Ok(FutexListener {
                mgmt: NonNull::new_unchecked(p),
            })
        }
    }

    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        self.mgmt().word.store(IDLE, Ordering::SeqCst);
        Ok(())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        self.wait(Some(timeout))
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        self.wait(None)
    }

    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        // The bit set holds the notifications; the word only wakes.
        self.mgmt().word.store(IDLE, Ordering::SeqCst);
        Ok(())
    }
}
