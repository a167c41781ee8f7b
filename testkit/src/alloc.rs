//! A counting global allocator for the "no allocation after warm-up"
//! tests: counts allocations and reallocations while started, on every
//! thread or only on threads that marked themselves.
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: rp_testkit::alloc::CountingAllocator = rp_testkit::alloc::CountingAllocator::new();
//!
//! ALLOC.start(Scope::AllThreads);
//! hot_path();
//! assert_eq!(ALLOC.stop(), 0);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Which threads' allocations count while the allocator is started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// Every thread's.
    AllThreads,
    /// Only those of threads that called [`mark_this_thread`]`(true)`.
    MarkedThreads,
}

thread_local! {
    static MARKED: Cell<bool> = const { Cell::new(false) };
}

/// Marks (or unmarks) the calling thread: with [`Scope::MarkedThreads`],
/// only marked threads' allocations count.
pub fn mark_this_thread(on: bool) {
    MARKED.with(|m| m.set(on));
}

/// Forwards to the system allocator and counts `alloc`, `alloc_zeroed` and
/// `realloc` calls while started.
pub struct CountingAllocator {
    started: AtomicBool,
    all_threads: AtomicBool,
    count: AtomicU64,
}

impl CountingAllocator {
    /// A stopped allocator (counts nothing until [`CountingAllocator::start`]).
    pub const fn new() -> Self {
        CountingAllocator {
            started: AtomicBool::new(false),
            all_threads: AtomicBool::new(true),
            count: AtomicU64::new(0),
        }
    }

    /// Resets the count to 0 and starts counting the allocations of `scope`.
    pub fn start(&self, scope: Scope) {
        self.all_threads
            .store(scope == Scope::AllThreads, Ordering::SeqCst);
        self.count.store(0, Ordering::SeqCst);
        self.started.store(true, Ordering::SeqCst);
    }

    /// Stops counting; returns the count since [`CountingAllocator::start`].
    pub fn stop(&self) -> u64 {
        self.started.store(false, Ordering::SeqCst);
        self.count.load(Ordering::SeqCst)
    }

    /// The count so far.
    pub fn count(&self) -> u64 {
        self.count.load(Ordering::SeqCst)
    }

    fn note(&self) {
        if self.started.load(Ordering::Relaxed)
            && (self.all_threads.load(Ordering::Relaxed)
                || MARKED.try_with(|m| m.get()).unwrap_or(false))
        {
            self.count.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Default for CountingAllocator {
    fn default() -> Self {
        Self::new()
    }
}

// SAFETY: forwards every call to the system allocator unchanged; only counts
// (atomics and a const-initialised thread-local, which do not allocate).
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        self.note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        self.note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        self.note();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Calls the allocator directly (not as the global one), so the test
    /// counts exactly the calls it makes.
    fn one_alloc(a: &CountingAllocator) {
        let l = Layout::from_size_align(64, 8).unwrap();
        // SAFETY: a valid non-zero layout; freed with the same layout.
        unsafe {
            let p = a.alloc(l);
            assert!(!p.is_null());
            let p = a.realloc(p, l, 128);
            a.dealloc(p, Layout::from_size_align(128, 8).unwrap());
        }
    }

    #[test]
    fn counts_only_while_started_and_in_scope() {
        let a = CountingAllocator::new();
        one_alloc(&a);
        assert_eq!(a.count(), 0, "stopped");
        a.start(Scope::AllThreads);
        one_alloc(&a);
        assert_eq!(a.stop(), 2, "alloc + realloc");
        a.start(Scope::MarkedThreads);
        one_alloc(&a);
        assert_eq!(a.count(), 0, "unmarked thread");
        mark_this_thread(true);
        one_alloc(&a);
        std::thread::scope(|s| {
            s.spawn(|| one_alloc(&a));
        });
        mark_this_thread(false);
        assert_eq!(a.stop(), 2, "only the marked thread's two");
    }
}
