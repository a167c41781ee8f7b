//! One message from the current messages: source weights, the product
//! with the factor (its non-trivial block, 8-wide AVX kernels), then
//! normalisation with log-damping.

use super::*;
use crate::math::{fast_exp, fast_ln, max_of};

/// Scratch of one direction of a message computation: the source weights
/// and the raw message, K rounded up to whole blocks of eight for the
/// element-wise passes (`lw`, `w`, `m`, `old`, `o`: the padding lanes are
/// computed and never read), and `g`, the weights gathered to a factor's
/// columns or its block's partial products.
#[derive(Debug, Clone, Default)]
pub(super) struct DirScratch {
    pub(super) lw: Vec<f32>,
    pub(super) w: Vec<f32>,
    pub(super) m: Vec<f32>,
    pub(super) old: Vec<f32>,
    pub(super) o: Vec<f32>,
    pub(super) g: Vec<f32>,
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
            g: vec![0.0; kp],
        }
    }
}

/// Scratch of one message computation, or of both directions of one edge
/// at once.
#[derive(Debug, Clone, Default)]
pub struct MsgScratch {
    pub(super) dirs: [DirScratch; 2],
}

impl MsgScratch {
    /// Storage for K samples.
    pub fn new(k: usize) -> MsgScratch {
        MsgScratch {
            dirs: [DirScratch::new(k), DirScratch::new(k)],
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
/// [`W_SKIP`] set to 0 (padding to whole blocks of eight included).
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
}

/// Sum of the first `k` weights (eight lanes, in the order of [`dot`]; the
/// padding to whole blocks of eight is 0).
#[inline(always)]
fn weight_sum(w: &[f32], k: usize) -> f32 {
    let mut acc = [0.0f32; 8];
    for c in w[..k.next_multiple_of(8)].chunks_exact(8) {
        for l in 0..8 {
            acc[l] += c[l];
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// The raw message of `d` (from the weights in `ds`) into `ds.m`: the
/// product with the edge's factor ψ = 1 outside its block A × B (see
/// [`Factors`]), so
/// `i → j`: m(b) = Σ_a w(a) for b ∉ B, Σ_{a ∉ A} w(a) + Σ_{a ∈ A} w(a) ψ(a, b) for b ∈ B;
/// `j → i`: m(a) = Σ_b w(b) for a ∉ A, Σ_{b ∉ B} w(b) + Σ_{b ∈ B} ψ(a, b) w(b) for a ∈ A.
/// Every term is non-negative (no cancellation), and the block is read
/// eight columns at a time.
pub(super) fn message_kernel(pb: &LbpProblem<'_>, d: usize, ds: &mut DirScratch) {
    let k = pb.k;
    let f = pb.factors.edge(d / 2);
    let nbp = f.nbp;
    let w = &ds.w[..k];
    let m = &mut ds.m[..k];
    let g = &mut ds.g[..nbp];
    if d & 1 == 0 {
        let (all, out) = (weight_sum(&ds.w, k), dot(f.free_rows, w));
        g.fill(0.0);
        for (&a, row) in f.rows.iter().zip(f.sub.chunks_exact(nbp.max(1))) {
            let wa = w[a as usize];
            if wa > 0.0 {
                axpy(wa, row, g);
            }
        }
        m.fill(all);
        for (&b, &x) in f.cols.iter().zip(g.iter()) {
            m[b as usize] = out + x;
        }
    } else {
        let (all, out) = (weight_sum(&ds.w, k), dot(f.free_cols, w));
        gather(w, f.cols, g);
        m.fill(all);
        for (&a, row) in f.rows.iter().zip(f.sub.chunks_exact(nbp.max(1))) {
            m[a as usize] = out + dot(row, g);
        }
    }
}

/// `g[bi] = w[cols[bi]]`, the rest of `g` (padding) 0.
#[inline(always)]
fn gather(w: &[f32], cols: &[u16], g: &mut [f32]) {
    for (gv, &b) in g.iter_mut().zip(cols) {
        *gv = w[b as usize];
    }
    g[cols.len()..].fill(0.0);
}

/// Both raw messages of edge `e` (`i → j` from `d0`, `j → i` from `d1`)
/// in one pass over its factor block, so each row is read once for both.
/// Every output is computed with exactly the operations, in the same
/// order, of [`message_kernel`].
pub(super) fn pair_kernel(pb: &LbpProblem<'_>, e: usize, d0: &mut DirScratch, d1: &mut DirScratch) {
    let k = pb.k;
    let f = pb.factors.edge(e);
    let nbp = f.nbp;
    let (w0, w1) = (&d0.w[..k], &d1.w[..k]);
    let (all0, out0) = (weight_sum(&d0.w, k), dot(f.free_rows, w0));
    let (all1, out1) = (weight_sum(&d1.w, k), dot(f.free_cols, w1));
    let (acc, g) = (&mut d0.g[..nbp], &mut d1.g[..nbp]);
    gather(w1, f.cols, g);
    acc.fill(0.0);
    let m1 = &mut d1.m[..k];
    m1.fill(all1);
    for (&a, row) in f.rows.iter().zip(f.sub.chunks_exact(nbp.max(1))) {
        let wa = w0[a as usize];
        let s = if wa > 0.0 {
            dot_axpy(row, g, wa, acc)
        } else {
            dot(row, g)
        };
        m1[a as usize] = out1 + s;
    }
    let m0 = &mut d0.m[..k];
    m0.fill(all0);
    for (&b, &x) in f.cols.iter().zip(acc.iter()) {
        m0[b as usize] = out0 + x;
    }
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

/// Source weights of directed message `d` and its current value (into
/// `ds.old`, padded with 0 to whole blocks of eight): everything a message
/// reads from the current messages, so that its result may then be written
/// over them.
pub(super) fn prepare_message(
    pb: &LbpProblem<'_>,
    logm: &MsgView<'_>,
    d: usize,
    ds: &mut DirScratch,
) {
    let (k, kp) = (pb.k, pb.k.next_multiple_of(8));
    source_weights(pb, logm, d, ds);
    ds.old[..k].copy_from_slice(logm.get(d));
    ds.old[k..kp].fill(0.0);
}

/// Normalises the raw message in `ds.m` into `out` (log domain) with
/// log-damping `alpha` toward the old message in `ds.old` (see
/// [`prepare_message`]); returns the residual max |m_new − m_old| of the
/// normalised message.
pub(super) fn finish_message(alpha: f32, ds: &mut DirScratch, out: &mut [f32]) -> f32 {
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
    prepare_message(pb, logm, d, ds);
    message_kernel(pb, d, ds);
    finish_message(alpha, ds, &mut out[..pb.k])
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
    (out0, out1): (&mut [f32], &mut [f32]),
) -> (f32, f32) {
    let k = pb.k;
    let [d0, d1] = &mut sc.dirs;
    prepare_message(pb, logm, 2 * e, d0);
    prepare_message(pb, logm, 2 * e + 1, d1);
    pair_kernel(pb, e, d0, d1);
    (
        finish_message(alpha0, d0, &mut out0[..k]),
        finish_message(alpha1, d1, &mut out1[..k]),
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

    /// The block products against their dense definition
    /// m_{i→j}(b) = Σ_a w(a) ψ(a, b), m_{j→i}(a) = Σ_b ψ(a, b) w(b) with
    /// ψ = e^{−(E − min E)} (f64 brute force), on small random edges whose
    /// rows are all at the minimum (ψ = 1 everywhere), none of them, or
    /// some; minimum 0 or positive; weights with zeros. The pair kernel and
    /// the one-direction kernel give the same bits.
    #[test]
    fn block_products_match_the_dense_definition() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state = crate::math::splitmix64(state);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        for case in 0..60 {
            let k = [1usize, 3, 8, 9, 13, 20, 33][case % 7];
            let kind = case % 5;
            let base = if case % 3 == 0 { 2.0 * next() } else { 0.0 };
            let mut en = vec![base; k * k];
            for a in 0..k {
                // kind 0: every row at the minimum; 1: no row; else some.
                let busy = match kind {
                    0 => false,
                    1 => true,
                    _ => next() < 0.4,
                };
                for b in 0..k {
                    if busy && (kind == 1 || next() < 0.5) {
                        en[a * k + b] = base + 30.0 * next() * next();
                    }
                }
            }
            let mn = en.iter().copied().fold(f32::INFINITY, f32::min);
            let mut f = Factors::default();
            f.build(&en, 1, k, None);
            let psi = |a: usize, b: usize| {
                let v = crate::math::fast_exp(-(en[a * k + b] - mn));
                if v < PSI_FLOOR {
                    0.0
                } else {
                    v
                }
            };
            for a in 0..k {
                for b in 0..k {
                    assert_eq!(f.psi(0, a, b), psi(a, b), "case {case}: ({a}, {b})");
                }
            }
            let mut graph = Graph::with_capacity(2, 1);
            graph.edges.push(Edge { i: 0, j: 1 });
            graph.finish(2);
            let unary = vec![0.0; 2 * k];
            let pb = LbpProblem {
                k,
                graph: &graph,
                unary: &unary,
                factors: &f,
            };
            let mut sc = MsgScratch::new(k);
            let kp = k.next_multiple_of(8);
            for ds in &mut sc.dirs {
                for (b, w) in ds.w[..kp].iter_mut().enumerate() {
                    let x = next();
                    *w = if b >= k || x < 0.2 { 0.0 } else { x };
                }
            }
            let (w0, w1) = (sc.dirs[0].w.clone(), sc.dirs[1].w.clone());
            let mut single = sc.clone();
            let [d0, d1] = &mut sc.dirs;
            pair_kernel(&pb, 0, d0, d1);
            for d in 0..2 {
                message_kernel(&pb, d, &mut single.dirs[d]);
            }
            for b in 0..k {
                let want: f64 = (0..k).map(|a| w0[a] as f64 * psi(a, b) as f64).sum();
                let got = sc.dirs[0].m[b];
                assert!(
                    (got as f64 - want).abs() <= 1e-6 * (1.0 + want),
                    "case {case} i→j b {b}: {got} vs {want}"
                );
                assert_eq!(got.to_bits(), single.dirs[0].m[b].to_bits());
            }
            for a in 0..k {
                let want: f64 = (0..k).map(|b| psi(a, b) as f64 * w1[b] as f64).sum();
                let got = sc.dirs[1].m[a];
                assert!(
                    (got as f64 - want).abs() <= 1e-6 * (1.0 + want),
                    "case {case} j→i a {a}: {got} vs {want}"
                );
                assert_eq!(got.to_bits(), single.dirs[1].m[a].to_bits());
            }
        }
    }
}
