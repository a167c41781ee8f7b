//! [`Within4`]: four float lanes, each checked against its own `[lo, hi]`,
//! accumulated over many rows (the poses of a history, the waypoints of a
//! plan). One pair of SSE compares per row on x86-64, where SSE is part of
//! the baseline; plain compares elsewhere.
//!
//! A compare with NaN is false, so with finite bounds a lane passes exactly
//! when its value is finite and in range: what `finite_in` accepts.

/// All rows so far had every lane in range (SSE version).
#[cfg(all(target_arch = "x86_64", target_feature = "sse"))]
#[derive(Clone, Copy)]
pub(super) struct Sse4(std::arch::x86_64::__m128);

#[cfg(all(target_arch = "x86_64", target_feature = "sse"))]
impl Sse4 {
    /// No rows yet: every lane passes.
    #[inline(always)]
    pub(super) fn new() -> Self {
        use std::arch::x86_64::*;
        // SAFETY (all blocks here): these intrinsics only need SSE, which
        // the cfg above guarantees; they read no memory.
        Sse4(unsafe { _mm_cmpeq_ps(_mm_setzero_ps(), _mm_setzero_ps()) })
    }

    /// Adds a row: lane `i` keeps passing iff `lo[i] <= v[i] <= hi[i]`.
    #[inline(always)]
    pub(super) fn row(self, v: [f32; 4], lo: [f32; 4], hi: [f32; 4]) -> Self {
        use std::arch::x86_64::*;
        // SAFETY: as in `new`.
        unsafe {
            let v = _mm_set_ps(v[3], v[2], v[1], v[0]);
            let lo = _mm_set_ps(lo[3], lo[2], lo[1], lo[0]);
            let hi = _mm_set_ps(hi[3], hi[2], hi[1], hi[0]);
            let ok = _mm_and_ps(_mm_cmple_ps(lo, v), _mm_cmple_ps(v, hi));
            Sse4(_mm_and_ps(self.0, ok))
        }
    }

    /// Every lane of every row passed.
    #[inline(always)]
    pub(super) fn all(self) -> bool {
        // SAFETY: as in `new`.
        unsafe { std::arch::x86_64::_mm_movemask_ps(self.0) == 0b1111 }
    }
}

/// All rows so far had every lane in range (portable version).
#[cfg(any(test, not(all(target_arch = "x86_64", target_feature = "sse"))))]
#[derive(Clone, Copy)]
pub(super) struct Portable4([bool; 4]);

#[cfg(any(test, not(all(target_arch = "x86_64", target_feature = "sse"))))]
impl Portable4 {
    /// No rows yet: every lane passes.
    #[inline(always)]
    pub(super) fn new() -> Self {
        Portable4([true; 4])
    }

    /// Adds a row: lane `i` keeps passing iff `lo[i] <= v[i] <= hi[i]`.
    #[inline(always)]
    pub(super) fn row(mut self, v: [f32; 4], lo: [f32; 4], hi: [f32; 4]) -> Self {
        for i in 0..4 {
            self.0[i] &= (lo[i] <= v[i]) & (v[i] <= hi[i]);
        }
        self
    }

    /// Every lane of every row passed.
    #[inline(always)]
    pub(super) fn all(self) -> bool {
        self.0 == [true; 4]
    }
}

/// The version this target uses.
#[cfg(all(target_arch = "x86_64", target_feature = "sse"))]
pub(super) type Within4 = Sse4;
/// The version this target uses.
#[cfg(not(all(target_arch = "x86_64", target_feature = "sse")))]
pub(super) type Within4 = Portable4;
