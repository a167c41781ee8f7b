//! One message from the current messages: source weights, the product
//! with the factor (dense 8-wide AVX kernels or sparse rows), then
//! normalisation with log-damping.

use super::*;
use crate::math::{fast_exp, fast_ln, max_of};

/// Scratch of one direction of a message computation: the source weights,
/// their live list and the raw message (len K), and K rounded up to whole
/// blocks of eight for the element-wise passes (`lw`, `w`, `m`, `old`, `o`:
/// the padding lanes are computed and never read).
#[derive(Debug, Clone, Default)]
pub(super) struct DirScratch {
    pub(super) lw: Vec<f32>,
    pub(super) w: Vec<f32>,
    pub(super) m: Vec<f32>,
    pub(super) old: Vec<f32>,
    pub(super) o: Vec<f32>,
    pub(super) m64: Vec<f64>,
    /// The samples with weight above [`W_SKIP`], increasing: `live[..n_live]`
    /// once `live_built` (see [`ensure_live`]); `n_live` is always set.
    pub(super) live: Vec<u16>,
    pub(super) n_live: usize,
    pub(super) live_built: bool,
}

impl DirScratch {
    fn new(k: usize) -> DirScratch {
        let kp = k.next_multiple_of(8);
        DirScratch {
            lw: vec![0.0; kp],
            w: vec![0.0; kp],
            m: vec![0.0; kp],
            old: vec![0.0; kp],
            o: vec![0.0; kp],
            m64: vec![0.0; k],
            live: vec![0; k],
            n_live: 0,
            live_built: false,
        }
    }
}

/// Scratch of one message computation, or of both directions of one edge
/// at once (len K each).
#[derive(Debug, Clone, Default)]
pub struct MsgScratch {
    pub(super) dirs: [DirScratch; 2],
    pub(super) out: Vec<f32>,
    pub(super) out2: Vec<f32>,
}

impl MsgScratch {
    /// Storage for K samples.
    pub fn new(k: usize) -> MsgScratch {
        MsgScratch {
            dirs: [DirScratch::new(k), DirScratch::new(k)],
            out: vec![0.0; k],
            out2: vec![0.0; k],
        }
    }
}

/// Where the current messages are read from: messages `own_lo..own_hi`
/// from `own` (a block updated in place), all others from `rest`, which
/// holds messages from `rest_lo` on.
#[derive(Clone, Copy)]
pub struct MsgView<'a> {
    pub(super) own: &'a [f32],
    pub(super) own_lo: usize,
    pub(super) own_hi: usize,
    pub(super) rest: &'a [f32],
    pub(super) rest_lo: usize,
    pub(super) k: usize,
}

impl<'a> MsgView<'a> {
    /// Every message from one buffer.
    pub fn whole(logm: &'a [f32], k: usize) -> MsgView<'a> {
        MsgView {
            own: logm,
            own_lo: 0,
            own_hi: logm.len() / k.max(1),
            rest: logm,
            rest_lo: 0,
            k,
        }
    }

    /// Log-message `d`.
    #[inline]
    pub fn get(&self, d: usize) -> &'a [f32] {
        let k = self.k;
        if d >= self.own_lo && d < self.own_hi {
            let o = (d - self.own_lo) * k;
            &self.own[o..o + k]
        } else {
            let o = (d - self.rest_lo) * k;
            &self.rest[o..o + k]
        }
    }
}

/// Source weights of directed message `d` into `ds`: `w(a) ∝ φ_u(a)
/// Π_{in u except the reverse} m(a)`, scaled to max 1, entries at most
/// [`W_SKIP`] set to 0, and the list of the others (`live`).
pub(super) fn source_weights(
    pb: &LbpProblem<'_>,
    logm: &MsgView<'_>,
    d: usize,
    ds: &mut DirScratch,
) {
    let k = pb.k;
    let edges = &pb.graph.edges;
    let u = msg_from(edges, d);
    let rev = d ^ 1;
    let lw = &mut ds.lw[..k];
    for (l, &un) in lw.iter_mut().zip(&pb.unary[u * k..(u + 1) * k]) {
        *l = -un;
    }
    for &din in pb.graph.incoming(u) {
        if din == rev {
            continue;
        }
        for (l, &m) in lw.iter_mut().zip(logm.get(din)) {
            *l += m;
        }
    }
    let mx = max_of(lw);
    // Whole blocks of eight: the padding gets weight e^−∞ → 0.
    let kp = k.next_multiple_of(8);
    ds.lw[k..kp].fill(f32::NEG_INFINITY);
    let w = &mut ds.w[..kp];
    for (wv, &l) in w.iter_mut().zip(ds.lw[..kp].iter()) {
        // Weights below W_SKIP are dropped everywhere (and would make
        // subnormal products in the dense kernels).
        let v = fast_exp(l - mx);
        *wv = if v > W_SKIP { v } else { 0.0 };
    }
    // Weights below W_SKIP (relative to the largest, which is 1) change the
    // message by less than K·W_SKIP relative: skip them. Only counted here
    // (eight at a time from a comparison mask); the list itself is built by
    // [`ensure_live`] for the kernels that read it (the dense pair kernel
    // reads only the weights unless the reverse direction gathers).
    let w = &ds.w[..k];
    let chunks = w.chunks_exact(8);
    let rest = chunks.remainder();
    let mut n = 0;
    for c in chunks {
        n += crate::math::lt_mask(&[W_SKIP; 8], c.try_into().unwrap()).count_ones() as usize;
    }
    n += rest.iter().filter(|&&wv| wv > W_SKIP).count();
    ds.n_live = n;
    ds.live_built = false;
}

/// Builds `ds.live` (the samples with weight above [`W_SKIP`], increasing)
/// from the weights of [`source_weights`], if not built yet.
pub(super) fn ensure_live(ds: &mut DirScratch, k: usize) {
    if ds.live_built {
        return;
    }
    let w = &ds.w[..k];
    let live = &mut ds.live[..k];
    let mut n = 0;
    let chunks = w.chunks_exact(8);
    let rest = chunks.remainder();
    for (blk, c) in chunks.enumerate() {
        let mut msk = crate::math::lt_mask(&[W_SKIP; 8], c.try_into().unwrap());
        while msk != 0 {
            live[n] = (blk * 8 + msk.trailing_zeros() as usize) as u16;
            n += 1;
            msk &= msk - 1;
        }
    }
    for (i, &wv) in rest.iter().enumerate() {
        live[n] = (k - rest.len() + i) as u16;
        n += (wv > W_SKIP) as usize;
    }
    debug_assert_eq!(n, ds.n_live);
    ds.live_built = true;
}

/// `Σ w` over the live samples in f64 (the exact part of a sparse factor's
/// message, which cancels against the sparse part).
pub(super) fn live_sum(ds: &DirScratch) -> f64 {
    debug_assert!(ds.live_built);
    ds.live[..ds.n_live]
        .iter()
        .map(|&a| ds.w[a as usize] as f64)
        .sum()
}

/// The raw message of `d` (from the weights in `ds`) into `ds.m`.
pub(super) fn message_kernel(pb: &LbpProblem<'_>, d: usize, ds: &mut DirScratch) {
    let k = pb.k;
    let e = d / 2;
    // Every branch below reads the live list except the dense j → i one
    // without gathering.
    if pb.sparse[e].is_some() || d & 1 == 0 || ds.n_live * 2 <= k {
        ensure_live(ds, k);
    }
    let w = &ds.w[..k];
    let m = &mut ds.m[..k];
    if let Some(base) = pb.sparse[e] {
        // ψ = 1 + (ψ − 1) with ψ − 1 sparse: m = Σw + sparse product. The
        // sum cancels (to 0 where every live sample collides), so it is
        // accumulated in f64 from ψ stored with full relative precision.
        let rp = &pb.sp_rowptr[base..base + k + 1];
        let m64 = &mut ds.m64[..k];
        m64.fill(0.0);
        let live = &ds.live[..ds.n_live];
        let w_sum: f64 = live.iter().map(|&a| w[a as usize] as f64).sum();
        if d & 1 == 0 {
            for &a in live {
                let a = a as usize;
                let wa = w[a] as f64;
                let (s0, s1) = (rp[a] as usize, rp[a + 1] as usize);
                for (&b, &v) in pb.sp_col[s0..s1].iter().zip(&pb.sp_val[s0..s1]) {
                    m64[b as usize] += wa * (v as f64 - 1.0);
                }
            }
        } else {
            for (a, ma) in m64.iter_mut().enumerate() {
                let (s0, s1) = (rp[a] as usize, rp[a + 1] as usize);
                *ma = sparse_row_dot(&pb.sp_col[s0..s1], &pb.sp_val[s0..s1], w);
            }
        }
        for (mv, &x) in m.iter_mut().zip(m64.iter()) {
            *mv = (w_sum + x).max(0.0) as f32;
        }
    } else if d & 1 == 0 {
        let psi = &pb.psi[e * k * k..(e + 1) * k * k];
        // i → j: m(b) = Σ_a w(a) ψ(a, b).
        m.fill(0.0);
        for &a in &ds.live[..ds.n_live] {
            let a = a as usize;
            axpy(w[a], &psi[a * k..(a + 1) * k], m);
        }
    } else {
        let psi = &pb.psi[e * k * k..(e + 1) * k * k];
        // j → i: m(a) = Σ_b ψ(a, b) w(b), dense or over the few live b.
        let live = &ds.live[..ds.n_live];
        let gather = live.len() * 2 <= k;
        for (a, ma) in m.iter_mut().enumerate() {
            *ma = row_dot(&psi[a * k..(a + 1) * k], w, live, gather);
        }
    }
}

/// Both raw messages of edge `e` (`i → j` from `d0`, `j → i` from `d1`)
/// in one pass over its factor, so each row of ψ is read once for both
/// (half the factor reads). Every output is computed with exactly the
/// operations, in the same order, of [`message_kernel`].
pub(super) fn pair_kernel(pb: &LbpProblem<'_>, e: usize, d0: &mut DirScratch, d1: &mut DirScratch) {
    let k = pb.k;
    // The live lists are read by the sparse kernel and by the dense one
    // when j → i gathers.
    let gather = d1.n_live * 2 <= k;
    if pb.sparse[e].is_some() {
        ensure_live(d0, k);
        ensure_live(d1, k);
    } else if gather {
        ensure_live(d1, k);
    }
    let (w0, w1) = (&d0.w[..k], &d1.w[..k]);
    if let Some(base) = pb.sparse[e] {
        let rp = &pb.sp_rowptr[base..base + k + 1];
        let (m0, m1) = (&mut d0.m64[..k], &mut d1.m64[..k]);
        m0.fill(0.0);
        for (a, ma) in m1.iter_mut().enumerate() {
            let (s0, s1) = (rp[a] as usize, rp[a + 1] as usize);
            let (cols, vals) = (&pb.sp_col[s0..s1], &pb.sp_val[s0..s1]);
            *ma = sparse_row_dot(cols, vals, w1);
            if w0[a] > W_SKIP {
                let wa = w0[a] as f64;
                for (&b, &v) in cols.iter().zip(vals) {
                    m0[b as usize] += wa * (v as f64 - 1.0);
                }
            }
        }
        for ds in [d0, d1] {
            let w_sum = live_sum(ds);
            for (mv, &x) in ds.m[..k].iter_mut().zip(ds.m64[..k].iter()) {
                *mv = (w_sum + x).max(0.0) as f32;
            }
        }
    } else {
        let psi = &pb.psi[e * k * k..(e + 1) * k * k];
        let (m0, m1) = (&mut d0.m[..k], &mut d1.m[..k]);
        m0.fill(0.0);
        let live1 = &d1.live[..if gather { d1.n_live } else { 0 }];
        for (a, (ma, row)) in m1.iter_mut().zip(psi.chunks_exact(k)).enumerate() {
            // `live` of d0 is exactly the samples with w0 > W_SKIP, in order.
            let wa = w0[a];
            *ma = if gather || wa <= W_SKIP {
                let d = row_dot(row, w1, live1, gather);
                if wa > W_SKIP {
                    axpy(wa, row, m0);
                }
                d
            } else {
                dot_axpy(row, w1, wa, m0)
            };
        }
    }
}

/// `Σ (ψ − 1) w` over one sparse row, in f64.
#[inline(always)]
pub(super) fn sparse_row_dot(cols: &[u16], vals: &[f32], w: &[f32]) -> f64 {
    let mut acc = 0.0f64;
    for (&b, &v) in cols.iter().zip(vals) {
        acc += (v as f64 - 1.0) * w[b as usize] as f64;
    }
    acc
}

/// `m += wa · row` (multiply, then add, per element). Written with AVX
/// intrinsics where available: the compiler's own vectorisation of this
/// and of [`dot`] used 4-wide registers and shuffles.
#[inline(always)]
pub(super) fn axpy(wa: f32, row: &[f32], m: &mut [f32]) {
    let n = m.len().min(row.len());
    let (row, m) = (&row[..n], &mut m[..n]);
    let mut i = 0;
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use std::arch::x86_64::*;
        // SAFETY: AVX is enabled at compile time; every load and store
        // covers elements i..i + 8 with i + 8 <= n, inside both slices.
        unsafe {
            let va = _mm256_set1_ps(wa);
            while i + 8 <= n {
                let p = _mm256_mul_ps(va, _mm256_loadu_ps(row.as_ptr().add(i)));
                let y = _mm256_loadu_ps(m.as_ptr().add(i));
                _mm256_storeu_ps(m.as_mut_ptr().add(i), _mm256_add_ps(y, p));
                i += 8;
            }
        }
    }
    for (mb, &p) in m[i..].iter_mut().zip(&row[i..]) {
        *mb += wa * p;
    }
}

/// `Σ_b row(b) w(b)`: dense, or over the `live` b only when `gather`.
#[inline(always)]
pub(super) fn row_dot(row: &[f32], w: &[f32], live: &[u16], gather: bool) -> f32 {
    if gather {
        live.iter().map(|&b| row[b as usize] * w[b as usize]).sum()
    } else {
        dot(row, w)
    }
}

/// Normalises the raw message in `ds.m` into `out` (log domain) with
/// log-damping `alpha` toward the old message `d`; returns the residual
/// max |m_new − m_old| of the normalised message.
pub(super) fn finish_message(
    logm: &MsgView<'_>,
    d: usize,
    alpha: f32,
    ds: &mut DirScratch,
    out: &mut [f32],
) -> f32 {
    let k = out.len();
    let kp = k.next_multiple_of(8);
    let m = &mut ds.m[..k];
    let mut s: f32 = m.iter().sum();
    if !(s > 0.0 && s.is_finite()) {
        // Nothing survives (all weights or factors zero): uniform.
        m.fill(1.0);
        s = k as f32;
    }
    let inv = 1.0 / s;
    // Element-wise passes over whole blocks of eight (padding: 0, finite
    // throughout, never read back), so none has a scalar remainder.
    ds.m[k..kp].fill(0.0);
    ds.old[..k].copy_from_slice(logm.get(d));
    ds.old[k..kp].fill(0.0);
    let (m, old) = (&mut ds.m[..kp], &ds.old[..kp]);
    // Separate branch-free loops so each vectorises: normalise, residual
    // against the old message, log, damping.
    let lw = &mut ds.lw[..kp];
    for ((mv, &ol), r) in m.iter_mut().zip(old).zip(lw.iter_mut()) {
        *mv *= inv;
        *r = (*mv - fast_exp(ol)).abs();
    }
    let residual = max_of(&lw[..k]);
    let o = &mut ds.o[..kp];
    for (o, &p) in o.iter_mut().zip(m.iter()) {
        *o = fast_ln(p.max(MSG_FLOOR));
    }
    if alpha > 0.0 {
        for (o, &ol) in o.iter_mut().zip(old) {
            *o = (1.0 - alpha) * *o + alpha * ol;
        }
        // Renormalise the geometric mixture.
        let lse = log_sum_exp_padded(o, k);
        for (dst, &x) in out.iter_mut().zip(o.iter()) {
            *dst = x - lse;
        }
    } else {
        out.copy_from_slice(&o[..k]);
    }
    residual
}

/// `log_sum_exp(&v[..k])` (stable log Σ exp, `crate::math`) bit for bit, with the exponentials
/// of the last partial block computed as one block of eight (`v` holds `k`
/// rounded up to a multiple of eight; the padding must be finite).
pub(super) fn log_sum_exp_padded(v: &[f32], k: usize) -> f32 {
    let m = max_of(&v[..k]);
    if !m.is_finite() {
        return m;
    }
    let full = k - k % 8;
    let mut acc = [0.0f32; 8];
    for c in v[..full].chunks_exact(8) {
        for l in 0..8 {
            acc[l] += fast_exp(c[l] - m);
        }
    }
    let mut tail = [0.0f32; 8];
    if full < k {
        for (t, &x) in tail.iter_mut().zip(&v[full..full + 8]) {
            *t = fast_exp(x - m);
        }
    }
    let s = tail[..k - full].iter().sum::<f32>() + acc.iter().sum::<f32>();
    m + fast_ln(s)
}

/// Computes directed message `d` from the current messages `logm` into
/// `out` (normalised log domain) with log-damping `alpha` toward `old`;
/// returns the residual max |m_new − m_old| of the normalised message.
pub(super) fn compute_message(
    pb: &LbpProblem<'_>,
    logm: &MsgView<'_>,
    d: usize,
    alpha: f32,
    sc: &mut MsgScratch,
    out: &mut [f32],
) -> f32 {
    let ds = &mut sc.dirs[0];
    source_weights(pb, logm, d, ds);
    message_kernel(pb, d, ds);
    finish_message(logm, d, alpha, ds, &mut out[..pb.k])
}

/// Computes both messages of edge `e` (`2e` into `out0` damped by
/// `alpha0`, `2e + 1` into `out1` by `alpha1`) from the same current
/// messages, reading the factor once;
/// identical to two [`compute_message`] calls (neither reads the other).
/// Returns both residuals.
pub(super) fn compute_pair(
    pb: &LbpProblem<'_>,
    logm: &MsgView<'_>,
    e: usize,
    (alpha0, alpha1): (f32, f32),
    sc: &mut MsgScratch,
    out0: &mut [f32],
    out1: &mut [f32],
) -> (f32, f32) {
    let k = pb.k;
    let [d0, d1] = &mut sc.dirs;
    source_weights(pb, logm, 2 * e, d0);
    source_weights(pb, logm, 2 * e + 1, d1);
    pair_kernel(pb, e, d0, d1);
    (
        finish_message(logm, 2 * e, alpha0, d0, &mut out0[..k]),
        finish_message(logm, 2 * e + 1, alpha1, d1, &mut out1[..k]),
    )
}

/// `dot(row, w)` and `axpy(wa, row, m)` in one pass over `row`, with
/// exactly their operations in their order (so bit for bit the same).
#[inline(always)]
pub(super) fn dot_axpy(row: &[f32], w: &[f32], wa: f32, m: &mut [f32]) -> f32 {
    let n = row.len().min(w.len()).min(m.len());
    let (row, w, m) = (&row[..n], &w[..n], &mut m[..n]);
    let full = n - n % 8;
    let mut acc = [0.0f32; 8];
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use std::arch::x86_64::*;
        // SAFETY: AVX is enabled at compile time; every load and store
        // covers elements i..i + 8 with i + 8 <= full <= n, inside the three
        // slices (all of length n), and the last store writes the eight f32
        // of `acc`.
        unsafe {
            let va = _mm256_set1_ps(wa);
            let mut v = _mm256_setzero_ps();
            let mut i = 0;
            while i < full {
                let r = _mm256_loadu_ps(row.as_ptr().add(i));
                v = _mm256_add_ps(v, _mm256_mul_ps(r, _mm256_loadu_ps(w.as_ptr().add(i))));
                let y = _mm256_loadu_ps(m.as_ptr().add(i));
                _mm256_storeu_ps(
                    m.as_mut_ptr().add(i),
                    _mm256_add_ps(y, _mm256_mul_ps(va, r)),
                );
                i += 8;
            }
            _mm256_storeu_ps(acc.as_mut_ptr(), v);
        }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    for ((x, y), mb) in row[..full]
        .chunks_exact(8)
        .zip(w[..full].chunks_exact(8))
        .zip(m[..full].chunks_exact_mut(8))
    {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
            mb[l] += wa * x[l];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for ((&x, &y), mb) in row[full..].iter().zip(&w[full..]).zip(&mut m[full..]) {
        s += x * y;
        *mb += wa * x;
    }
    s
}

/// Dot product with eight independent accumulators (lane l sums the
/// products of elements 8i + l; the summation order is fixed, so results
/// do not depend on threads), with AVX intrinsics where available.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let full = n - n % 8;
    let mut acc = [0.0f32; 8];
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use std::arch::x86_64::*;
        // SAFETY: AVX is enabled at compile time; every load covers
        // elements i..i + 8 with i + 8 <= full <= n, inside both slices, and
        // the store writes the eight f32 of `acc`.
        unsafe {
            let mut v = _mm256_setzero_ps();
            let mut i = 0;
            while i < full {
                let p = _mm256_mul_ps(
                    _mm256_loadu_ps(a.as_ptr().add(i)),
                    _mm256_loadu_ps(b.as_ptr().add(i)),
                );
                v = _mm256_add_ps(v, p);
                i += 8;
            }
            _mm256_storeu_ps(acc.as_mut_ptr(), v);
        }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    for (x, y) in a[..full].chunks_exact(8).zip(b[..full].chunks_exact(8)) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in a[full..].iter().zip(&b[full..]) {
        s += x * y;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fused row kernel against its definition, `dot` then `axpy`:
    /// bit for bit, for lengths with and without a tail of fewer than eight.
    #[test]
    fn dot_axpy_is_dot_then_axpy_bit_for_bit() {
        let mut state = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            state = crate::math::splitmix64(state);
            // Spread over many binades so rounding differences would show.
            let u = (state >> 40) as f32 / (1u64 << 24) as f32;
            u * u * u * 10.0
        };
        for n in [1usize, 7, 8, 50, 100, 101, 128] {
            let row: Vec<f32> = (0..n).map(|_| next()).collect();
            let w: Vec<f32> = (0..n).map(|_| next()).collect();
            let m0: Vec<f32> = (0..n).map(|_| next()).collect();
            let wa = next();
            let (mut m_ref, mut m) = (m0.clone(), m0);
            let want = dot(&row, &w);
            axpy(wa, &row, &mut m_ref);
            let got = dot_axpy(&row, &w, wa, &mut m);
            assert_eq!(got.to_bits(), want.to_bits(), "n = {n}");
            for (x, y) in m.iter().zip(&m_ref) {
                assert_eq!(x.to_bits(), y.to_bits(), "n = {n}");
            }
        }
    }

    /// The blockwise log Σ exp against the definition over the first k
    /// entries, bit for bit, whatever the (finite) padding holds.
    #[test]
    fn log_sum_exp_padded_is_log_sum_exp_bit_for_bit() {
        let mut state = 0x0fed_cba9_8765_4321u64;
        let mut next = || {
            state = crate::math::splitmix64(state);
            ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 60.0
        };
        for k in [1usize, 3, 8, 9, 50, 100, 127, 128] {
            let kp = k.next_multiple_of(8);
            let v: Vec<f32> = (0..kp).map(|_| next()).collect();
            let want = crate::math::log_sum_exp(&v[..k]);
            assert_eq!(
                log_sum_exp_padded(&v, k).to_bits(),
                want.to_bits(),
                "k = {k}"
            );
        }
        let ninf = [f32::NEG_INFINITY; 8];
        assert_eq!(log_sum_exp_padded(&ninf, 5), f32::NEG_INFINITY);
    }
}
