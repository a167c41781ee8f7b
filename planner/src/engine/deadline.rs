//! Where planning must stop: the clock checks and the preemption hook.

use super::costs::{Estimator, ESTIMATE_SAFETY};
use rp_proto::*;
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

pub(super) fn now_ns() -> u64 {
    monotonic_ns()
}

/// Where planning must stop, checked at bounded granularity: before every
/// phase, per node in the sampling and unary passes, per candidate pair,
/// per batch of ego samples in the safety checks and per LBP iteration.
///
/// `stop` may be lowered while a plan runs: on the calling thread between
/// node batches and phases, the caller's preemption hook is asked for the
/// latest time it wants planning to end (the daemon: when a request with an
/// earlier deadline arrived that would otherwise miss it). Worker threads
/// only read `stop`. Once a check fails `cut` stays set and the stage under
/// way is abandoned; the answer is the last complete stage.
pub(super) struct Guard<'h> {
    pub(super) clock: Clock,
    pub(super) hook: RefCell<&'h mut PreemptHook<'h>>,
    pub(super) est: Estimator,
}

/// A preemption hook: given the cost model and the time, the latest time
/// the caller wants planning to end (`u64::MAX`: no limit).
pub type PreemptHook<'a> = dyn FnMut(&Estimator, u64) -> u64 + 'a;

/// The part of a [`Guard`] worker threads read.
pub(super) struct Clock {
    pub(super) stop: AtomicU64,
    pub(super) cut: AtomicBool,
}

impl Clock {
    /// Whether work starting now and taking `est_ns` (before the safety
    /// factor) ends before the stop; a failed check cuts.
    pub(super) fn fits(&self, est_ns: f64) -> bool {
        if self.cut.load(Ordering::Relaxed) {
            return false;
        }
        let now = now_ns();
        let ok = (now as f64 + ESTIMATE_SAFETY * est_ns) < self.stop.load(Ordering::Relaxed) as f64;
        if !ok {
            self.cut.store(true, Ordering::Relaxed);
        }
        ok
    }

    pub(super) fn is_cut(&self) -> bool {
        self.cut.load(Ordering::Relaxed)
    }

    pub(super) fn stop_ns(&self) -> u64 {
        self.stop.load(Ordering::Relaxed)
    }
}

impl Guard<'_> {
    /// On the calling thread: asks the preemption hook for its stop, then
    /// checks like [`Clock::fits`].
    pub(super) fn poll(&self, est_ns: f64) -> bool {
        let now = now_ns();
        let s = match self.hook.try_borrow_mut() {
            Ok(mut h) => (*h)(&self.est, now),
            Err(_) => u64::MAX,
        };
        self.clock.stop.fetch_min(s, Ordering::Relaxed);
        self.clock.fits(est_ns)
    }

    pub(super) fn is_cut(&self) -> bool {
        self.clock.is_cut()
    }

    pub(super) fn stop_ns(&self) -> u64 {
        self.clock.stop_ns()
    }
}

/// Estimated work per worker thread between two preemption polls of the
/// unary pass: a batch holds as many nodes as fit in it by their estimate
/// (at least one: a node costs ~3 ms at K = 128, T = 50 with 32 lanes and
/// 16 obstacles, ~20 ms more with 2048 boundary segments; ~25 µs on the
/// N = 32 bench scene, whose whole pass is then one batch).
pub(super) const NODE_BATCH_NS: f64 = 1e6;

/// Nodes per worker thread in one batch of the unary pass, each estimated
/// at `node_est_ns`: within [`NODE_BATCH_NS`], 1 to 64.
pub(super) fn nodes_per_poll(node_est_ns: f64) -> usize {
    (NODE_BATCH_NS / node_est_ns.max(1.0)).clamp(1.0, 64.0) as usize
}

/// Candidate pairs per batch between two preemption polls (per worker
/// thread); a pair's energies cost ~0.1 ms at K = 128, T = 50.
pub(super) const PAIRS_PER_POLL: usize = 16;

/// Ego samples per clock check in the stage-1 safety checks.
pub(super) const SAMPLES_PER_CHECK: usize = 16;
