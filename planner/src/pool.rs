//! The worker threads one plan's parallel sections run on.
//!
//! A section is a borrowed task `Fn(usize)` over indices `0..n`; the
//! calling thread takes indices beside the workers (so it never sleeps
//! waiting to be handed the result back) and returns once every index is
//! done. Publishing a section allocates nothing: the task is borrowed, the
//! indices come from one counter. Idle workers spin for [`SPIN`] before they
//! sleep, since the sections of one plan follow each other within
//! microseconds. Which thread runs which index varies from run to run, so a
//! task must only write what its index owns (the [`Pieces`] it is given).

use std::marker::PhantomData;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::SeqCst};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker waits for the next section before it sleeps.
const SPIN: Duration = Duration::from_micros(200);

/// Past every section's last index: claims fail once `next` is here.
const CLOSED: usize = usize::MAX / 2;

/// A section's task with its lifetime erased; only dereferenced for an
/// index claimed while the section is open (see [`WorkPool::for_each`]).
#[derive(Clone, Copy)]
struct TaskPtr(*const (dyn Fn(usize) + Sync));

// SAFETY: the pointee is `Sync`; the pointer is only followed while the
// caller that published it waits in `for_each`.
unsafe impl Send for TaskPtr {}

/// The current section, read by workers under its lock.
struct Slot {
    epoch: u64,
    task: Option<TaskPtr>,
    n: usize,
}

struct Shared {
    slot: Mutex<Slot>,
    /// The latest published epoch, watched by idle workers.
    epoch: AtomicU64,
    /// The next index of the current section to hand out.
    next: AtomicUsize,
    /// Workers between taking a section and leaving it.
    active: AtomicUsize,
    /// Workers asleep on `wake` (or about to be).
    sleeping: AtomicUsize,
    wake: Mutex<()>,
    wake_cv: Condvar,
    /// A worker's task panicked in the current section.
    panicked: AtomicBool,
    stop: AtomicBool,
}

/// A fixed pool: the calling thread plus `threads − 1` workers.
pub struct WorkPool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    /// A section is running: a nested or concurrent call runs inline.
    busy: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic never happens while these locks are held (only plain
    // assignments under them), but stay usable if one ever did.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl WorkPool {
    /// Starts `threads − 1` workers (named `{name}-1`, …); with `threads`
    /// ≤ 1 every section runs on the calling thread.
    pub fn new(threads: usize, name: &str) -> std::io::Result<WorkPool> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                epoch: 0,
                task: None,
                n: 0,
            }),
            epoch: AtomicU64::new(0),
            next: AtomicUsize::new(CLOSED),
            active: AtomicUsize::new(0),
            sleeping: AtomicUsize::new(0),
            wake: Mutex::new(()),
            wake_cv: Condvar::new(),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let mut pool = WorkPool {
            shared,
            workers: Vec::with_capacity(threads.saturating_sub(1)),
            busy: AtomicBool::new(false),
        };
        for w in 1..threads.max(1) {
            let sh = Arc::clone(&pool.shared);
            let h = std::thread::Builder::new()
                .name(format!("{name}-{w}"))
                .spawn(move || work(&sh))?;
            pool.workers.push(h);
        }
        Ok(pool)
    }

    /// Threads that run a section: the caller and the workers.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// The pool when it has workers, for code whose one-thread path is a
    /// different algorithm.
    pub fn parallel(&self) -> Option<&WorkPool> {
        (!self.workers.is_empty()).then_some(self)
    }

    /// Calls `task(i)` once for every `i` in `0..n`, on this thread and the
    /// workers, and returns when all are done. A panic in a task is raised
    /// here after the others have finished.
    pub fn for_each(&self, n: usize, task: &(dyn Fn(usize) + Sync)) {
        if n == 0 {
            return;
        }
        if n == 1 || self.workers.is_empty() || self.busy.swap(true, SeqCst) {
            // No one to share with, or inside a section already (whose
            // `busy` stays set).
            (0..n).for_each(task);
            return;
        }
        let sh = &*self.shared;
        // Workers still leaving the previous section hold no index; wait
        // for them before `next` is reset under them.
        wait_idle(sh);
        sh.panicked.store(false, SeqCst);
        // SAFETY: only the lifetime is erased; `finish` below does not let
        // this call return (or unwind) while a worker may still call it.
        let erased = TaskPtr(unsafe {
            std::mem::transmute::<&(dyn Fn(usize) + Sync), &'static (dyn Fn(usize) + Sync)>(task)
        });
        let epoch = {
            let mut s = lock(&sh.slot);
            s.epoch += 1;
            s.task = Some(erased);
            s.n = n;
            sh.next.store(0, SeqCst);
            s.epoch
        };
        sh.epoch.store(epoch, SeqCst);
        if sh.sleeping.load(SeqCst) > 0 {
            let _g = lock(&sh.wake);
            sh.wake_cv.notify_all();
        }
        let finish = Finish { pool: self };
        loop {
            let i = sh.next.fetch_add(1, SeqCst);
            if i >= n {
                break;
            }
            task(i);
        }
        drop(finish);
        if sh.panicked.swap(false, SeqCst) {
            resume_unwind(Box::new("a task of the engine's worker pool panicked"));
        }
    }

    /// Calls `task(i, piece i)` for every piece of `pieces` (see
    /// [`WorkPool::for_each`]).
    pub fn for_each_piece<P: Pieces>(&self, pieces: P, task: impl Fn(usize, P::Piece) + Sync) {
        let n = pieces.count();
        // SAFETY: `for_each` calls every index below `n` exactly once.
        self.for_each(n, &|i| task(i, unsafe { pieces.piece(i) }));
    }

    /// Runs `a` and `b`, possibly at the same time, and returns both results.
    pub fn join<RA: Send, RB: Send>(
        &self,
        a: impl FnOnce() -> RA + Send,
        b: impl FnOnce() -> RB + Send,
    ) -> (RA, RB) {
        let (a, b) = (Mutex::new(Some(a)), Mutex::new(Some(b)));
        let (ra, rb) = (Mutex::new(None), Mutex::new(None));
        self.for_each(2, &|i| {
            if i == 0 {
                let f = lock(&a).take();
                *lock(&ra) = f.map(|f| f());
            } else {
                let f = lock(&b).take();
                *lock(&rb) = f.map(|f| f());
            }
        });
        let ra = ra.into_inner().unwrap_or_else(|e| e.into_inner());
        let rb = rb.into_inner().unwrap_or_else(|e| e.into_inner());
        match (ra, rb) {
            (Some(ra), Some(rb)) => (ra, rb),
            _ => unreachable!("for_each ran both halves of the join"),
        }
    }
}

/// Closes the running section, also while unwinding from the caller's own
/// task: no index is handed out any more, and the section's task is dropped
/// from the slot once no worker is inside it.
struct Finish<'p> {
    pool: &'p WorkPool,
}

impl Drop for Finish<'_> {
    fn drop(&mut self) {
        let sh = &*self.pool.shared;
        sh.next.store(CLOSED, SeqCst);
        wait_idle(sh);
        lock(&sh.slot).task = None;
        self.pool.busy.store(false, SeqCst);
    }
}

/// Waits until no worker is inside a section. (A frame of its own, as
/// [`wait_for_section`], so instruction counts can tell waiting from work.)
#[inline(never)]
fn wait_idle(sh: &Shared) {
    let mut spins = 0u32;
    while sh.active.load(SeqCst) != 0 {
        spins += 1;
        if spins < 4096 {
            std::hint::spin_loop();
        } else {
            std::thread::yield_now();
        }
    }
}

impl Drop for WorkPool {
    fn drop(&mut self) {
        self.shared.stop.store(true, SeqCst);
        {
            let _g = lock(&self.shared.wake);
            self.shared.wake_cv.notify_all();
        }
        for h in self.workers.drain(..) {
            let _ = h.join();
        }
    }
}

/// The first epoch after `seen`, spinning for [`SPIN`] and then asleep;
/// `None` once the pool stops.
#[inline(never)]
fn wait_for_section(sh: &Shared, seen: u64) -> Option<u64> {
    let idle_since = Instant::now();
    loop {
        if sh.stop.load(SeqCst) {
            return None;
        }
        let e = sh.epoch.load(SeqCst);
        if e != seen {
            return Some(e);
        }
        if idle_since.elapsed() < SPIN {
            std::hint::spin_loop();
            continue;
        }
        let mut g = lock(&sh.wake);
        sh.sleeping.fetch_add(1, SeqCst);
        while sh.epoch.load(SeqCst) == seen && !sh.stop.load(SeqCst) {
            g = sh.wake_cv.wait(g).unwrap_or_else(|e| e.into_inner());
        }
        sh.sleeping.fetch_sub(1, SeqCst);
    }
}

/// A worker: waits for each new epoch and takes indices of its section.
fn work(sh: &Shared) {
    let mut seen = 0u64;
    while let Some(e) = wait_for_section(sh, seen) {
        seen = e;
        // Announce ourselves before looking at the section: the caller
        // closes a section only once `active` is 0, so a section we find
        // open stays valid until we leave.
        sh.active.fetch_add(1, SeqCst);
        let section = {
            let s = lock(&sh.slot);
            match s.task {
                Some(t) if s.epoch == seen => Some((t, s.n)),
                _ => None,
            }
        };
        if let Some((task, n)) = section {
            loop {
                let i = sh.next.fetch_add(1, SeqCst);
                if i >= n {
                    break;
                }
                // SAFETY: index `i` was claimed while the section was open
                // and we are counted in `active`, so its caller is still
                // waiting in `for_each` and the task is alive.
                let f = unsafe { &*task.0 };
                if catch_unwind(AssertUnwindSafe(|| f(i))).is_err() {
                    sh.panicked.store(true, SeqCst);
                    sh.next.store(CLOSED, SeqCst);
                }
            }
        }
        sh.active.fetch_sub(1, SeqCst);
    }
}

/// Disjoint pieces of borrowed data that the tasks of one section take by
/// index: slices cut into chunks, and pairs of pieces (nest pairs for
/// more).
pub trait Pieces: Sync {
    /// What one index gets.
    type Piece;
    /// How many pieces there are (of a pair: the shorter side's).
    fn count(&self) -> usize;
    /// Piece `i`.
    ///
    /// # Safety
    ///
    /// `i < self.count()`, and each index at most once for this value.
    unsafe fn piece(&self, i: usize) -> Self::Piece;
}

/// A mutable slice in chunks of `size` (the last one shorter).
pub struct ChunksMut<'a, T> {
    ptr: *mut T,
    len: usize,
    size: usize,
    _borrow: PhantomData<&'a mut [T]>,
}

// SAFETY: distinct indices give disjoint chunks; `T: Send` lets a chunk be
// written from another thread.
unsafe impl<T: Send> Sync for ChunksMut<'_, T> {}

/// Cuts `s` into chunks of `size` > 0 for [`WorkPool::for_each_piece`].
pub fn chunks_mut<T>(s: &mut [T], size: usize) -> ChunksMut<'_, T> {
    assert!(size > 0, "chunk size 0");
    ChunksMut {
        ptr: s.as_mut_ptr(),
        len: s.len(),
        size,
        _borrow: PhantomData,
    }
}

impl<'a, T: Send> Pieces for ChunksMut<'a, T> {
    type Piece = &'a mut [T];
    fn count(&self) -> usize {
        self.len.div_ceil(self.size)
    }
    unsafe fn piece(&self, i: usize) -> &'a mut [T] {
        let at = i * self.size;
        let len = self.size.min(self.len - at);
        // SAFETY: in bounds (`i < count`), disjoint from every other index's
        // chunk, and the slice is borrowed mutably for `'a`.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(at), len) }
    }
}

/// A shared slice in chunks of `size` (the last one shorter).
pub struct Chunks<'a, T>(&'a [T], usize);

/// Cuts `s` into chunks of `size` > 0 for [`WorkPool::for_each_piece`].
pub fn chunks<T>(s: &[T], size: usize) -> Chunks<'_, T> {
    assert!(size > 0, "chunk size 0");
    Chunks(s, size)
}

impl<'a, T: Sync> Pieces for Chunks<'a, T> {
    type Piece = &'a [T];
    fn count(&self) -> usize {
        self.0.len().div_ceil(self.1)
    }
    unsafe fn piece(&self, i: usize) -> &'a [T] {
        let at = i * self.1;
        &self.0[at..(at + self.1).min(self.0.len())]
    }
}

/// The elements of a mutable slice, one per index.
pub struct ItemsMut<'a, T>(ChunksMut<'a, T>);

/// One piece per element of `s`, for [`WorkPool::for_each_piece`].
pub fn items_mut<T>(s: &mut [T]) -> ItemsMut<'_, T> {
    ItemsMut(chunks_mut(s, 1))
}

impl<'a, T: Send> Pieces for ItemsMut<'a, T> {
    type Piece = &'a mut T;
    fn count(&self) -> usize {
        self.0.count()
    }
    unsafe fn piece(&self, i: usize) -> &'a mut T {
        // SAFETY: forwarded contract; a chunk of size 1 has one element.
        unsafe { &mut self.0.piece(i)[0] }
    }
}

impl<A: Pieces, B: Pieces> Pieces for (A, B) {
    type Piece = (A::Piece, B::Piece);
    fn count(&self) -> usize {
        self.0.count().min(self.1.count())
    }
    unsafe fn piece(&self, i: usize) -> Self::Piece {
        // SAFETY: forwarded contract (`i` below both counts).
        unsafe { (self.0.piece(i), self.1.piece(i)) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;

    #[test]
    fn every_index_runs_once_per_section() {
        for threads in [1, 2, 3] {
            let pool = WorkPool::new(threads, "t").unwrap();
            for n in [0usize, 1, 2, 7, 64, 1000] {
                for _ in 0..50 {
                    let hits: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
                    pool.for_each(n, &|i| {
                        hits[i].fetch_add(1, SeqCst);
                    });
                    assert!(hits.iter().all(|h| h.load(SeqCst) == 1), "n {n}");
                }
            }
        }
    }

    #[test]
    fn both_threads_take_part_and_sleeping_workers_wake() {
        let pool = WorkPool::new(2, "t").unwrap();
        let main = std::thread::current().id();
        for pause in [0u64, 1, 5] {
            // Past the spin: the worker is asleep when the section comes.
            std::thread::sleep(Duration::from_millis(pause));
            let other = AtomicU32::new(0);
            pool.for_each(64, &|_| {
                if std::thread::current().id() != main {
                    other.fetch_add(1, SeqCst);
                }
                std::thread::sleep(Duration::from_micros(200));
            });
            assert!(other.load(SeqCst) > 0, "the worker ran nothing");
        }
    }

    #[test]
    fn pieces_are_the_chunks_of_each_index() {
        let pool = WorkPool::new(2, "t").unwrap();
        let mut a = vec![0u32; 103];
        let mut b = vec![0u64; 11];
        let c: Vec<u32> = (0..50).collect();
        let pieces = (chunks_mut(&mut a, 10), (items_mut(&mut b), chunks(&c, 5)));
        pool.for_each_piece(pieces, |i, (ca, (cb, cc))| {
            ca.iter_mut().for_each(|x| *x = i as u32 + 1);
            *cb = cc.iter().map(|&x| x as u64).sum();
        });
        // The shortest side (c: 10 chunks of 5) sets the count.
        for (at, x) in a.iter().enumerate() {
            let want = if at < 100 { at as u32 / 10 + 1 } else { 0 };
            assert_eq!(*x, want, "a[{at}]");
        }
        for (i, x) in b.iter().enumerate() {
            let want = if i < 10 {
                (5 * i..5 * i + 5).sum::<usize>()
            } else {
                0
            };
            assert_eq!(*x, want as u64, "b[{i}]");
        }
    }

    #[test]
    fn nested_sections_run_inline_and_join_returns_both() {
        let pool = WorkPool::new(2, "t").unwrap();
        let total = AtomicU32::new(0);
        pool.for_each(8, &|_| {
            pool.for_each(4, &|_| {
                total.fetch_add(1, SeqCst);
            });
        });
        assert_eq!(total.load(SeqCst), 32);
        let (x, y) = pool.join(|| 3, || "b");
        assert_eq!((x, y), (3, "b"));
    }

    #[test]
    fn a_panicking_task_is_raised_to_the_caller_and_the_pool_stays_usable() {
        let pool = WorkPool::new(2, "t").unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            pool.for_each(100, &|i| {
                if i == 57 {
                    panic!("task 57");
                }
                std::thread::sleep(Duration::from_micros(20));
            })
        }));
        assert!(r.is_err());
        let count = AtomicU32::new(0);
        pool.for_each(100, &|_| {
            count.fetch_add(1, SeqCst);
        });
        assert_eq!(count.load(SeqCst), 100);
    }
}
