//! A single-threaded reference count whose blocks are recycled by a
//! per-thread pool: the iceoryx2 thread-safety policy of [`super::Ipc`]
//! (issue 6: no heap allocation in the per-tick path).
//!
//! iceoryx2 0.10 wraps every port's shared state, and every loaned sample's
//! chunk state, in `Service::ArcThreadSafetyPolicy`; `ipc::Service` uses
//! `SingleThreaded`, an `Rc`, so each `Publisher::loan_uninit` allocates
//! one small block and each send frees it. [`PooledRc`] has the same
//! semantics (shared ownership on one thread, `!Send`, `!Sync`), but a
//! block whose last owner is dropped goes to this thread's free list for
//! its layout, and the next `new` of that layout takes it back. A thread's
//! first loan allocates the block; every later loan reuses the block that
//! the previous send freed.

use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
use std::alloc::Layout;
use std::cell::Cell;
use std::fmt::{self, Debug};
use std::marker::PhantomData;
use std::ops::Deref;
use std::ptr::{self, NonNull};

/// The reference count and the value, in one block.
struct Shared<T> {
    owners: Cell<usize>,
    value: T,
}

/// Shared ownership of a `T` on one thread, in a block from [`pool`].
pub struct PooledRc<T: Send + Debug + Abandonable> {
    shared: NonNull<Shared<T>>,
    _owns: PhantomData<Shared<T>>,
}

impl<T: Send + Debug + Abandonable> PooledRc<T> {
    const LAYOUT: Layout = Layout::new::<Shared<T>>();

    fn shared(&self) -> &Shared<T> {
        // SAFETY: the block holds a live `Shared<T>` while an owner exists.
        unsafe { self.shared.as_ref() }
    }
}

impl<T: Send + Debug + Abandonable> Clone for PooledRc<T> {
    /// Aborts the process when the count would overflow, as `Rc` does: a
    /// wrapped count would free the value while owners still refer to it
    /// (reachable only by leaking clones, e.g. with `mem::forget`).
    fn clone(&self) -> Self {
        let owners = &self.shared().owners;
        let Some(more) = owners.get().checked_add(1) else {
            std::process::abort();
        };
        owners.set(more);
        Self {
            shared: self.shared,
            _owns: PhantomData,
        }
    }
}

impl<T: Send + Debug + Abandonable> Drop for PooledRc<T> {
    fn drop(&mut self) {
        let owners = &self.shared().owners;
        owners.set(owners.get() - 1);
        if owners.get() == 0 {
            // SAFETY: the last owner: nothing refers to the value any more;
            // the block came from `pool::take(Self::LAYOUT)`.
            unsafe {
                ptr::drop_in_place(self.shared.as_ptr());
                pool::give(self.shared.cast(), Self::LAYOUT);
            }
        }
    }
}

impl<T: Send + Debug + Abandonable> Debug for PooledRc<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PooledRc")
            .field("owners", &self.shared().owners.get())
            .field("value", &self.shared().value)
            .finish()
    }
}

/// As iceoryx2's `SingleThreaded`: the last owner abandons the value (no
/// destructor runs, the block is not reused); any other owner just lets go.
impl<T: Send + Debug + Abandonable> Abandonable for PooledRc<T> {
    unsafe fn abandon_in_place(this: NonNull<Self>) {
        // SAFETY: `this` points to a live, not yet dropped `PooledRc`.
        let shared = unsafe { this.as_ref() }.shared;
        // SAFETY: as above, so the block holds a live `Shared<T>`.
        if unsafe { shared.as_ref() }.owners.get() == 1 {
            // SAFETY: the only owner; the value is never touched again.
            unsafe {
                let value = ptr::addr_of_mut!((*shared.as_ptr()).value);
                T::abandon_in_place(NonNull::new_unchecked(value));
            }
        } else {
            // SAFETY: another owner keeps the block alive.
            unsafe { ptr::drop_in_place(this.as_ptr()) };
        }
    }
}

/// Access to the value; borrows the [`PooledRc`], so it cannot outlive it.
pub struct Guard<'parent, T> {
    value: &'parent T,
}

impl<T> Deref for Guard<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.value
    }
}

impl<'parent, T: Send + Debug + Abandonable> LockGuard<'parent, T> for Guard<'parent, T> {}

impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for PooledRc<T> {
    type LockGuard<'parent>
        = Guard<'parent, T>
    where
        Self: 'parent,
        T: 'parent;

    fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        let block = pool::take(Self::LAYOUT)
            .ok_or(ArcSyncPolicyCreationError::InsufficientResources)?
            .cast::<Shared<T>>();
        // SAFETY: a fresh block of `Shared<T>`'s layout.
        unsafe {
            block.as_ptr().write(Shared {
                owners: Cell::new(1),
                value,
            })
        };
        Ok(Self {
            shared: block,
            _owns: PhantomData,
        })
    }

    fn lock(&self) -> Guard<'_, T> {
        Guard {
            value: &self.shared().value,
        }
    }
}

/// Per-thread free lists of blocks, one per layout, for the few layouts
/// iceoryx2 wraps (port states, chunk states). A free block stores the
/// next one's address in itself: the pool never allocates for its own use.
mod pool {
    use std::alloc::{self, Layout};
    use std::cell::Cell;
    use std::ptr::{self, NonNull};

    /// Layouts kept per thread; blocks of further layouts are freed.
    const LISTS: usize = 8;

    struct FreeList {
        layout: Cell<Option<Layout>>,
        head: Cell<*mut u8>,
    }

    struct Pool([FreeList; LISTS]);

    impl Drop for Pool {
        fn drop(&mut self) {
            for list in &self.0 {
                let Some(layout) = list.layout.get() else {
                    continue;
                };
                let mut block = list.head.get();
                while !block.is_null() {
                    // SAFETY: free blocks of `layout` from `alloc::alloc`,
                    // each holding the next one's address.
                    unsafe {
                        let next = block.cast::<*mut u8>().read();
                        alloc::dealloc(block, layout);
                        block = next;
                    }
                }
            }
        }
    }

    thread_local! {
        static POOL: Pool = const {
            Pool([const { FreeList { layout: Cell::new(None), head: Cell::new(ptr::null_mut()) } }; LISTS])
        };
    }

    /// The free list for `layout`, claiming an unused one if needed.
    fn list_for(pool: &Pool, layout: Layout) -> Option<&FreeList> {
        let list = pool
            .0
            .iter()
            .find(|l| l.layout.get() == Some(layout))
            .or_else(|| pool.0.iter().find(|l| l.layout.get().is_none()))?;
        list.layout.set(Some(layout));
        Some(list)
    }

    /// A block of `layout`: a recycled one, else a new one; `None` when
    /// out of memory. `layout` must fit a pointer (size and alignment).
    pub(super) fn take(layout: Layout) -> Option<NonNull<u8>> {
        debug_assert!(layout.size() >= size_of::<*mut u8>());
        debug_assert!(layout.align() >= align_of::<*mut u8>());
        let recycled = POOL
            .try_with(|pool| {
                let list = list_for(pool, layout)?;
                let block = NonNull::new(list.head.get())?;
                // SAFETY: a free block holds the next one's address.
                list.head.set(unsafe { block.cast::<*mut u8>().read() });
                Some(block)
            })
            .ok()
            .flatten();
        // SAFETY: `layout` has a non-zero size (it fits a pointer).
        recycled.or_else(|| NonNull::new(unsafe { alloc::alloc(layout) }))
    }

    /// Return a block of `layout` whose value has been dropped or moved out.
    ///
    /// # Safety
    /// `block` came from [`take`] with the same `layout` and is not used again.
    pub(super) unsafe fn give(block: NonNull<u8>, layout: Layout) {
        let kept = POOL
            .try_with(|pool| {
                let list = list_for(pool, layout)?;
                // SAFETY: the block is ours now and fits a pointer.
                unsafe { block.cast::<*mut u8>().write(list.head.get()) };
                list.head.set(block.as_ptr());
                Some(())
            })
            .ok()
            .flatten();
        if kept.is_none() {
            // SAFETY: allocated by `alloc::alloc(layout)`.
            unsafe { alloc::dealloc(block.as_ptr(), layout) };
        }
    }

    /// Free blocks of `layout` on this thread (tests).
    #[cfg(test)]
    pub(super) fn free_blocks(layout: Layout) -> usize {
        POOL.with(|pool| {
            let Some(list) = pool.0.iter().find(|l| l.layout.get() == Some(layout)) else {
                return 0;
            };
            let (mut n, mut block) = (0, list.head.get());
            while !block.is_null() {
                n += 1;
                // SAFETY: as in `take`.
                block = unsafe { block.cast::<*mut u8>().read() };
            }
            n
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::rc::Rc;

    /// Counts drops and abandonments of its values.
    #[derive(Debug)]
    struct Probe {
        drops: Rc<Cell<u32>>,
        abandoned: Rc<Cell<u32>>,
    }
    // SAFETY (test only): a Probe never leaves its thread.
    unsafe impl Send for Probe {}
    impl Drop for Probe {
        fn drop(&mut self) {
            self.drops.set(self.drops.get() + 1);
        }
    }
    impl Abandonable for Probe {
        unsafe fn abandon_in_place(this: NonNull<Self>) {
            // SAFETY: a live Probe.
            let p = unsafe { this.as_ref() };
            p.abandoned.set(p.abandoned.get() + 1);
        }
    }

    fn probe() -> (Probe, Rc<Cell<u32>>, Rc<Cell<u32>>) {
        let (drops, abandoned) = (Rc::new(Cell::new(0)), Rc::new(Cell::new(0)));
        let p = Probe {
            drops: drops.clone(),
            abandoned: abandoned.clone(),
        };
        (p, drops, abandoned)
    }

    #[test]
    fn a_clone_that_would_overflow_the_count_aborts() {
        // Run in a child process (this test binary, this test only): an
        // abort ends the whole process.
        const CHILD: &str = "REFSPREAD_TEST_POOLED_RC_OVERFLOW";
        if std::env::var_os(CHILD).is_some() {
            let (p, _, _) = probe();
            let a = PooledRc::new(p).unwrap();
            a.shared().owners.set(usize::MAX);
            std::mem::forget(a.clone());
            std::process::exit(0);
        }
        let name = concat!(
            module_path!(),
            "::a_clone_that_would_overflow_the_count_aborts"
        );
        let name = name.split_once("::").map_or(name, |(_, rest)| rest);
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", name, "--test-threads=1"])
            .env(CHILD, "1")
            .output()
            .unwrap();
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(
            out.status.signal(),
            Some(libc::SIGABRT),
            "the clone did not abort: {:?}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }

    #[test]
    fn the_value_is_dropped_once_by_its_last_owner() {
        let (p, drops, _) = probe();
        let a = PooledRc::new(p).unwrap();
        let b = a.clone();
        assert!(std::ptr::eq(&*a.lock(), &*b.lock()));
        drop(a);
        assert_eq!(drops.get(), 0);
        drop(b);
        assert_eq!(drops.get(), 1);
    }

    #[test]
    fn a_freed_block_is_taken_again_by_the_next_value_of_its_layout() {
        let layout = PooledRc::<Probe>::LAYOUT;
        let (p, _, _) = probe();
        let first = PooledRc::new(p).unwrap();
        let address = first.shared.as_ptr() as usize;
        let before = pool::free_blocks(layout);
        drop(first);
        assert_eq!(pool::free_blocks(layout), before + 1);
        let (p, _, _) = probe();
        let second = PooledRc::new(p).unwrap();
        assert_eq!(second.shared.as_ptr() as usize, address);
        assert_eq!(pool::free_blocks(layout), before);
    }

    #[test]
    fn abandoning_the_last_owner_abandons_the_value_and_other_owners_let_go() {
        let (p, drops, abandoned) = probe();
        let a = PooledRc::new(p).unwrap();
        let b = a.clone();
        b.abandon();
        assert_eq!((a.shared().owners.get(), abandoned.get()), (1, 0));
        a.abandon();
        assert_eq!((drops.get(), abandoned.get()), (0, 1));
    }
}
