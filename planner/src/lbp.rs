//! Sum-product loopy belief propagation over the kept interaction edges,
//! in the log domain, and the ego-conditioned marginals.
//!
//! Messages are stored as normalised log-probabilities (log Σ exp = 0).
//! Factors are `ψ = exp(−(E − min E))` per edge (exact: the shift cancels
//! in normalisation). Damping is applied to log-messages (geometric mixing),
//! which stays stable when energies span hundreds of nats. Forests are
//! solved exactly with an undamped two-pass schedule; loopy graphs use
//! block Gauss–Seidel sweeps (default; messages that have stopped moving
//! are not recomputed) or flooding, until the residual (max change of a
//! normalised message, before damping) falls below the tolerance, the
//! iteration cap, or the deadline.

use crate::math::{fast_exp, fast_ln, max_of};
use rayon::prelude::*;

/// Relative weight below which a sample is skipped in a message product
/// (e^-23: its contribution is below f32 resolution of the sum).
pub const W_SKIP: f32 = 1e-10;

/// Entries of a dense factor ψ = e^{−(E − min E)} below this are stored as
/// 0 (e^-69: far below f32 resolution next to the entry equal to 1).
pub const PSI_FLOOR: f32 = 1e-30;

/// Smallest probability kept in a message (its log is finite).
pub const MSG_FLOOR: f32 = 1e-30;

/// An edge of the interaction graph (i < j), with where its matrices live.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// Lower node index.
    pub i: usize,
    /// Higher node index.
    pub j: usize,
}

/// The kept-edge graph with per-node incoming-message lists.
#[derive(Debug, Default, Clone)]
pub struct Graph {
    /// Nodes in the model (ego = 0).
    pub nodes: usize,
    /// Kept edges.
    pub edges: Vec<Edge>,
    /// CSR offsets into `incoming` per node (len nodes + 1).
    pub in_start: Vec<usize>,
    /// Directed message ids flowing into each node.
    pub incoming: Vec<usize>,
    /// Forest test result.
    pub is_forest: bool,
    /// Two-pass schedule (directed message ids) when the graph is a forest.
    pub schedule: Vec<usize>,
    // Scratch for building.
    parent: Vec<usize>,
    order: Vec<usize>,
    stack: Vec<usize>,
}

/// Source node of directed message `d` (2e: i→j, 2e+1: j→i).
#[inline]
pub fn msg_from(edges: &[Edge], d: usize) -> usize {
    let e = edges[d / 2];
    if d & 1 == 0 {
        e.i
    } else {
        e.j
    }
}

/// Target node of directed message `d`.
#[inline]
pub fn msg_to(edges: &[Edge], d: usize) -> usize {
    let e = edges[d / 2];
    if d & 1 == 0 {
        e.j
    } else {
        e.i
    }
}

impl Graph {
    /// Storage for up to `nodes` nodes and `edges` edges.
    pub fn with_capacity(nodes: usize, edges: usize) -> Graph {
        Graph {
            nodes: 0,
            edges: Vec::with_capacity(edges),
            in_start: Vec::with_capacity(nodes + 1),
            incoming: Vec::with_capacity(2 * edges),
            is_forest: false,
            schedule: Vec::with_capacity(2 * edges),
            parent: Vec::with_capacity(nodes),
            order: Vec::with_capacity(nodes),
            stack: Vec::with_capacity(nodes),
        }
    }

    /// Builds adjacency and the forest schedule for the current `edges`.
    pub fn finish(&mut self, nodes: usize) {
        self.nodes = nodes;
        self.in_start.clear();
        self.in_start.resize(nodes + 1, 0);
        for e in &self.edges {
            self.in_start[e.i + 1] += 1;
            self.in_start[e.j + 1] += 1;
        }
        for n in 0..nodes {
            self.in_start[n + 1] += self.in_start[n];
        }
        self.incoming.clear();
        self.incoming.resize(2 * self.edges.len(), 0);
        // Fill in edge order (deterministic); use `parent` as a cursor.
        self.parent.clear();
        self.parent.extend_from_slice(&self.in_start[..nodes]);
        for (ei, e) in self.edges.iter().enumerate() {
            self.incoming[self.parent[e.j]] = 2 * ei; // i → j
            self.parent[e.j] += 1;
            self.incoming[self.parent[e.i]] = 2 * ei + 1; // j → i
            self.parent[e.i] += 1;
        }
        self.build_forest_schedule();
    }

    /// Directed messages into node `n`.
    pub fn incoming(&self, n: usize) -> &[usize] {
        &self.incoming[self.in_start[n]..self.in_start[n + 1]]
    }

    fn build_forest_schedule(&mut self) {
        let n = self.nodes;
        self.schedule.clear();
        self.parent.clear();
        self.parent.resize(n, usize::MAX);
        self.order.clear();
        // DFS from each unvisited node; a non-tree edge makes it loopy.
        // `parent[v]` holds the directed message id from the parent into v
        // (usize::MAX - 1 marks a root), usize::MAX unvisited.
        const ROOT: usize = usize::MAX - 1;
        let mut forest = true;
        for root in 0..n {
            if self.parent[root] != usize::MAX {
                continue;
            }
            self.parent[root] = ROOT;
            self.stack.clear();
            self.stack.push(root);
            while let Some(u) = self.stack.pop() {
                self.order.push(u);
                for &d in &self.incoming[self.in_start[u]..self.in_start[u + 1]] {
                    let v = msg_from(&self.edges, d);
                    let out = d ^ 1; // u → v
                    if self.parent[u] == d {
                        continue; // the edge to our parent
                    }
                    if self.parent[v] != usize::MAX {
                        forest = false;
                        continue;
                    }
                    self.parent[v] = out;
                    self.stack.push(v);
                }
            }
        }
        self.is_forest = forest;
        if !forest {
            return;
        }
        // Upward: children before parents (reverse DFS order), child → parent.
        for idx in (0..self.order.len()).rev() {
            let v = self.order[idx];
            let pd = self.parent[v];
            if pd < ROOT {
                self.schedule.push(pd ^ 1);
            }
        }
        // Downward: parents before children, parent → child.
        for idx in 0..self.order.len() {
            let v = self.order[idx];
            let pd = self.parent[v];
            if pd < ROOT {
                self.schedule.push(pd);
            }
        }
    }
}

/// Outcome of one LBP run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LbpResult {
    /// Iterations (sweeps) completed.
    pub iterations: u32,
    /// Residual of the last iteration.
    pub residual: f32,
    /// Stop reason code (`rp_proto::stop_reason`).
    pub stop_reason: u8,
}

/// Inputs and storage of LBP: unaries, factors, messages.
pub struct LbpProblem<'a> {
    /// Samples per node.
    pub k: usize,
    /// The graph.
    pub graph: &'a Graph,
    /// Unary energies, node-major (len nodes·K).
    pub unary: &'a [f32],
    /// Factor matrices ψ per edge (K×K each, row = sample of `edge.i`);
    /// only read for edges stored densely.
    pub psi: &'a [f32],
    /// Sparse factors: per edge, where its `ψ − 1` rows live (None = dense).
    pub sparse: &'a [Option<usize>],
    /// CSR row offsets (K + 1 per sparse edge, starting at the `usize`
    /// in `sparse`).
    pub sp_rowptr: &'a [u32],
    /// CSR column (sample of `edge.j`) of each non-zero of `ψ − 1`.
    pub sp_col: &'a [u16],
    /// CSR value `ψ = e^{−E}` of each non-zero of `ψ − 1` (ψ itself keeps
    /// full relative precision where ψ − 1 in f32 would round to −1).
    pub sp_val: &'a [f32],
}

/// Storage of the sparse factors of an LBP problem.
#[derive(Debug, Default, Clone)]
pub struct SparseFactors {
    /// Per edge: offset of its K + 1 row pointers in `rowptr`, if sparse.
    pub index: Vec<Option<usize>>,
    /// Row pointers (slot of K + 1 per edge; absolute positions in `col`).
    pub rowptr: Vec<u32>,
    /// Columns (slot of K²/16 per edge).
    pub col: Vec<u16>,
    /// Values `ψ` at the non-zeros of `ψ − 1` (slot of K²/16 per edge).
    pub val: Vec<f32>,
    /// Per edge: stored sparse (scratch of `build`).
    sparse: Vec<bool>,
}

impl SparseFactors {
    /// Builds the factors of every edge from its energies: an edge whose
    /// minimum energy is 0 (so ψ = e^{−E} exactly) and whose non-zero
    /// entries are at most 1/16 is stored as CSR of `ψ − 1` (measured: the
    /// scalar sparse product loses to the 8-wide dense one above ~8 %
    /// density, on the N = 32 bench scene 1/16 beat 1/3 by 1.4×); the others
    /// get a dense ψ = e^{−(E − min E)} in `psi` (slot e).
    /// All edges are filled in parallel on `pool`, each into fixed slots.
    pub fn build(
        &mut self,
        energy: &[f32],
        n_edges: usize,
        k: usize,
        psi: &mut [f32],
        pool: Option<&rayon::ThreadPool>,
    ) {
        let kk = k * k;
        // Every edge has fixed CSR slots (K + 1 row pointers, at most
        // K²/16 non-zeros, the sparse criterion), so sparse edges are
        // filled in parallel too. Grow only: every slot of a sparse edge is
        // written before it is read and other slots are never read.
        let cap = (kk / 16).max(1);
        if self.rowptr.len() < n_edges * (k + 1) {
            self.rowptr.resize(n_edges * (k + 1), 0);
        }
        if self.col.len() < n_edges * cap {
            self.col.resize(n_edges * cap, 0);
            self.val.resize(n_edges * cap, 0.0);
        }
        self.sparse.clear();
        self.sparse.resize(n_edges, false);
        type Slots<'s> = (
            &'s mut [f32],
            (
                (&'s mut [u32], (&'s mut [u16], &'s mut [f32])),
                &'s mut bool,
            ),
        );
        let edge = |(e, (en, (q, ((rp, (col, val)), sp)))): (usize, (&[f32], Slots<'_>))| {
            let (mn, nnz) = min_and_nonzeros(en);
            *sp = mn == 0.0 && nnz * 16 <= kk;
            if *sp {
                let base = e * cap;
                let mut n = 0;
                for a in 0..k {
                    rp[a] = (base + n) as u32;
                    for (b, &x) in en[a * k..(a + 1) * k].iter().enumerate() {
                        if x > 0.0 {
                            col[n] = b as u16;
                            let v = fast_exp(-x);
                            val[n] = if v < PSI_FLOOR { 0.0 } else { v };
                            n += 1;
                        }
                    }
                }
                rp[k] = (base + n) as u32;
            } else {
                for (q, &x) in q.iter_mut().zip(en) {
                    // Flushed below PSI_FLOOR: products of such entries are
                    // subnormal, which costs ~100x per operation on x86.
                    let v = fast_exp(-(x - mn));
                    *q = if v < PSI_FLOOR { 0.0 } else { v };
                }
            }
        };
        let (energy, psi) = (&energy[..n_edges * kk], &mut psi[..n_edges * kk]);
        let rowptr = &mut self.rowptr[..n_edges * (k + 1)];
        let (col, val) = (
            &mut self.col[..n_edges * cap],
            &mut self.val[..n_edges * cap],
        );
        match pool {
            Some(pool) if n_edges > 1 => pool.install(|| {
                energy
                    .par_chunks(kk)
                    .zip(
                        psi.par_chunks_mut(kk).zip(
                            rowptr
                                .par_chunks_mut(k + 1)
                                .zip(col.par_chunks_mut(cap).zip(val.par_chunks_mut(cap)))
                                .zip(self.sparse.par_iter_mut()),
                        ),
                    )
                    .enumerate()
                    .for_each(edge)
            }),
            _ => energy
                .chunks(kk)
                .zip(
                    psi.chunks_mut(kk).zip(
                        rowptr
                            .chunks_mut(k + 1)
                            .zip(col.chunks_mut(cap).zip(val.chunks_mut(cap)))
                            .zip(self.sparse.iter_mut()),
                    ),
                )
                .enumerate()
                .for_each(edge),
        }
        self.index.clear();
        for e in 0..n_edges {
            self.index.push(self.sparse[e].then_some(e * (k + 1)));
        }
    }
}

/// Minimum and number of positive entries of an energy matrix (eight
/// lanes, so it vectorises).
fn min_and_nonzeros(en: &[f32]) -> (f32, usize) {
    let mut mn = [f32::INFINITY; 8];
    let mut nz = [0u32; 8];
    let chunks = en.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            mn[l] = mn[l].min(c[l]);
            nz[l] += (c[l] > 0.0) as u32;
        }
    }
    let mut m = mn.iter().fold(f32::INFINITY, |a, &b| a.min(b));
    let mut n: usize = nz.iter().map(|&x| x as usize).sum();
    for &x in rest {
        m = m.min(x);
        n += (x > 0.0) as usize;
    }
    (m, n)
}

/// Scratch of one direction of a message computation (len K each): the
/// source weights, their live list and the raw message.
#[derive(Debug, Clone, Default)]
struct DirScratch {
    lw: Vec<f32>,
    w: Vec<f32>,
    m: Vec<f32>,
    m64: Vec<f64>,
    /// The samples with weight above [`W_SKIP`], increasing: `live[..n_live]`.
    live: Vec<u16>,
    n_live: usize,
}

impl DirScratch {
    fn new(k: usize) -> DirScratch {
        DirScratch {
            lw: vec![0.0; k],
            w: vec![0.0; k],
            m: vec![0.0; k],
            m64: vec![0.0; k],
            live: vec![0; k],
            n_live: 0,
        }
    }
}

/// Scratch of one message computation, or of both directions of one edge
/// at once (len K each).
#[derive(Debug, Clone, Default)]
pub struct MsgScratch {
    dirs: [DirScratch; 2],
    out: Vec<f32>,
    out2: Vec<f32>,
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
/// from `own` (a block updated in place), all others from `rest`.
#[derive(Clone, Copy)]
pub struct MsgView<'a> {
    own: &'a [f32],
    own_lo: usize,
    own_hi: usize,
    rest: &'a [f32],
    k: usize,
}

impl<'a> MsgView<'a> {
    /// Every message from one buffer.
    pub fn whole(logm: &'a [f32], k: usize) -> MsgView<'a> {
        MsgView {
            own: logm,
            own_lo: 0,
            own_hi: logm.len() / k.max(1),
            rest: logm,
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
            &self.rest[d * k..(d + 1) * k]
        }
    }
}

/// Source weights of directed message `d` into `ds`: `w(a) ∝ φ_u(a)
/// Π_{in u except the reverse} m(a)`, scaled to max 1, entries at most
/// [`W_SKIP`] set to 0, and the list of the others (`live`).
fn source_weights(pb: &LbpProblem<'_>, logm: &MsgView<'_>, d: usize, ds: &mut DirScratch) {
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
    let w = &mut ds.w[..k];
    for (wv, &l) in w.iter_mut().zip(lw.iter()) {
        // Weights below W_SKIP are dropped everywhere (and would make
        // subnormal products in the dense kernels).
        let v = fast_exp(l - mx);
        *wv = if v > W_SKIP { v } else { 0.0 };
    }
    // Weights below W_SKIP (relative to the largest, which is 1) change the
    // message by less than K·W_SKIP relative: skip them.
    // Compacted eight at a time from a comparison mask.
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
    ds.n_live = n;
}

/// `Σ w` over the live samples in f64 (the exact part of a sparse factor's
/// message, which cancels against the sparse part).
fn live_sum(ds: &DirScratch) -> f64 {
    ds.live[..ds.n_live]
        .iter()
        .map(|&a| ds.w[a as usize] as f64)
        .sum()
}

/// The raw message of `d` (from the weights in `ds`) into `ds.m`.
fn message_kernel(pb: &LbpProblem<'_>, d: usize, ds: &mut DirScratch) {
    let k = pb.k;
    let e = d / 2;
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
fn pair_kernel(pb: &LbpProblem<'_>, e: usize, d0: &mut DirScratch, d1: &mut DirScratch) {
    let k = pb.k;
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
        let live1 = &d1.live[..d1.n_live];
        let gather = live1.len() * 2 <= k;
        for (a, ma) in m1.iter_mut().enumerate() {
            let row = &psi[a * k..(a + 1) * k];
            *ma = row_dot(row, w1, live1, gather);
            // `live` of d0 is exactly the samples with w0 > W_SKIP, in order.
            if w0[a] > W_SKIP {
                axpy(w0[a], row, m0);
            }
        }
    }
}

/// `Σ (ψ − 1) w` over one sparse row, in f64.
#[inline(always)]
fn sparse_row_dot(cols: &[u16], vals: &[f32], w: &[f32]) -> f64 {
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
fn axpy(wa: f32, row: &[f32], m: &mut [f32]) {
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
fn row_dot(row: &[f32], w: &[f32], live: &[u16], gather: bool) -> f32 {
    if gather {
        live.iter().map(|&b| row[b as usize] * w[b as usize]).sum()
    } else {
        dot(row, w)
    }
}

/// Normalises the raw message in `ds.m` into `out` (log domain) with
/// log-damping `alpha` toward the old message `d`; returns the residual
/// max |m_new − m_old| of the normalised message.
fn finish_message(
    logm: &MsgView<'_>,
    d: usize,
    alpha: f32,
    ds: &mut DirScratch,
    out: &mut [f32],
) -> f32 {
    let k = out.len();
    let m = &mut ds.m[..k];
    let mut s: f32 = m.iter().sum();
    if !(s > 0.0 && s.is_finite()) {
        // Nothing survives (all weights or factors zero): uniform.
        m.fill(1.0);
        s = k as f32;
    }
    let inv = 1.0 / s;
    let old = logm.get(d);
    // Separate branch-free loops so each vectorises: normalise, residual
    // against the old message, log, damping.
    let lw = &mut ds.lw[..k];
    for ((mv, &ol), r) in m.iter_mut().zip(old).zip(lw.iter_mut()) {
        *mv *= inv;
        *r = (*mv - fast_exp(ol)).abs();
    }
    let residual = max_of(lw);
    for (o, &p) in out.iter_mut().zip(m.iter()) {
        *o = fast_ln(p.max(MSG_FLOOR));
    }
    if alpha > 0.0 {
        for (o, &ol) in out.iter_mut().zip(old) {
            *o = (1.0 - alpha) * *o + alpha * ol;
        }
        // Renormalise the geometric mixture.
        let lse = crate::math::log_sum_exp(out);
        for o in out.iter_mut() {
            *o -= lse;
        }
    }
    residual
}

/// Computes directed message `d` from the current messages `logm` into
/// `out` (normalised log domain) with log-damping `alpha` toward `old`;
/// returns the residual max |m_new − m_old| of the normalised message.
fn compute_message(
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

/// Computes both messages of edge `e` (`2e` into `out0`, `2e + 1` into
/// `out1`) from the same current messages, reading the factor once;
/// identical to two [`compute_message`] calls (neither reads the other).
/// Returns both residuals.
fn compute_pair(
    pb: &LbpProblem<'_>,
    logm: &MsgView<'_>,
    e: usize,
    alpha: f32,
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
        finish_message(logm, 2 * e, alpha, d0, &mut out0[..k]),
        finish_message(logm, 2 * e + 1, alpha, d1, &mut out1[..k]),
    )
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

/// Sets every message to uniform.
pub fn init_messages(k: usize, n_msgs: usize, logm: &mut [f32]) {
    let u = -(k as f32).ln();
    logm[..n_msgs * k].fill(u);
}

/// Solves a forest exactly: one upward and one downward pass, undamped.
pub fn run_forest(
    pb: &LbpProblem<'_>,
    logm: &mut [f32],
    sc: &mut MsgScratch,
    tmp: &mut [f32],
) -> LbpResult {
    let k = pb.k;
    for &d in &pb.graph.schedule {
        compute_message(pb, &MsgView::whole(logm, k), d, 0.0, sc, &mut tmp[..k]);
        logm[d * k..(d + 1) * k].copy_from_slice(&tmp[..k]);
    }
    LbpResult {
        iterations: 1,
        residual: 0.0,
        stop_reason: rp_proto::stop_reason::EXACT_TREE,
    }
}

/// One flooding iteration: every message from the previous ones, written
/// into `next`; returns the max residual. Parallel over messages when a
/// pool is given (results are identical either way).
pub fn flood_iteration(
    pb: &LbpProblem<'_>,
    logm: &[f32],
    next: &mut [f32],
    alpha: f32,
    pool: Option<&rayon::ThreadPool>,
    scratch: &mut [MsgScratch],
) -> f32 {
    let k = pb.k;
    let n_msgs = 2 * pb.graph.edges.len();
    let next = &mut next[..n_msgs * k];
    let view = MsgView::whole(&logm[..n_msgs * k], k);
    match pool {
        Some(pool) if n_msgs >= 8 => {
            let threads = scratch.len().max(1);
            // Whole edges per chunk: both messages of an edge in one pass.
            let per = 2 * (n_msgs / 2).div_ceil(threads);
            pool.install(|| {
                next.par_chunks_mut(per * k)
                    .zip(scratch.par_iter_mut())
                    .enumerate()
                    .map(|(ci, (chunk, sc))| flood_edges(pb, &view, ci * per / 2, chunk, alpha, sc))
                    .reduce(|| 0.0f32, f32::max)
            })
        }
        _ => flood_edges(pb, &view, 0, next, alpha, &mut scratch[0]),
    }
}

/// Both messages of the edges from `e0` on into `chunk` (two messages per
/// edge); returns their max residual.
fn flood_edges(
    pb: &LbpProblem<'_>,
    view: &MsgView<'_>,
    e0: usize,
    chunk: &mut [f32],
    alpha: f32,
    sc: &mut MsgScratch,
) -> f32 {
    let k = pb.k;
    let mut r: f32 = 0.0;
    for (off, pair) in chunk.chunks_mut(2 * k).enumerate() {
        let (o0, o1) = pair.split_at_mut(k);
        let (r0, r1) = compute_pair(pb, view, e0 + off, alpha, sc, o0, o1);
        r = r.max(r0).max(r1);
    }
    r
}

/// Residual bookkeeping of the lazy sweep: a message is recomputed only
/// while it or its inputs still move. Per directed message: its residual
/// when last computed and the input change accumulated since; per node and
/// sweep: the largest (and, for excluding the reverse message, second
/// largest) residual of a message into it.
#[derive(Debug, Default, Clone)]
pub struct LazySweep {
    res: Vec<f32>,
    acc: Vec<f32>,
    /// Node changes of the previous sweep: (largest, its source, second).
    prev: Vec<(f32, u32, f32)>,
    /// Node changes of this sweep, per block (merged after the sweep).
    next: [Vec<(f32, u32, f32)>; SWEEP_BLOCKS],
}

impl LazySweep {
    /// Storage for up to `nodes` nodes and `edges` edges.
    pub fn with_capacity(nodes: usize, edges: usize) -> LazySweep {
        LazySweep {
            res: Vec::with_capacity(2 * edges),
            acc: Vec::with_capacity(2 * edges),
            prev: Vec::with_capacity(nodes),
            next: std::array::from_fn(|_| Vec::with_capacity(nodes)),
        }
    }

    /// Marks every message as moving (before the first sweep).
    pub fn reset(&mut self, nodes: usize, n_msgs: usize) {
        self.res.clear();
        self.res.resize(n_msgs, f32::INFINITY);
        self.acc.clear();
        self.acc.resize(n_msgs, 0.0);
        self.prev.clear();
        self.prev
            .resize(nodes, (f32::INFINITY, u32::MAX, f32::INFINITY));
        for n in &mut self.next {
            n.clear();
            n.resize(nodes, (0.0, u32::MAX, 0.0));
        }
    }
}

/// Records residual `r` of a message from `from` into node change `slot`.
#[inline]
fn note_change(slot: &mut (f32, u32, f32), r: f32, from: usize) {
    if r > slot.0 {
        *slot = (r, from as u32, slot.0);
    } else if r > slot.2 {
        slot.2 = r;
    }
}

/// Messages of block `lo..hi` updated in place in id order, each from the
/// newest messages of its own block and the iteration-start `snap` of the
/// others; a message whose own last residual and accumulated input change
/// are both below `still` is left as it is. Returns the block's max
/// residual over the messages computed.
#[allow(clippy::too_many_arguments)]
fn sweep_block(
    pb: &LbpProblem<'_>,
    region: &mut [f32],
    lo: usize,
    hi: usize,
    snap: &[f32],
    alpha: f32,
    still: f32,
    res: &mut [f32],
    acc: &mut [f32],
    prev: &[(f32, u32, f32)],
    next: &mut [(f32, u32, f32)],
    sc: &mut MsgScratch,
) -> f32 {
    let k = pb.k;
    let edges = &pb.graph.edges;
    let mut out = std::mem::take(&mut sc.out);
    let mut out2 = std::mem::take(&mut sc.out2);
    let mut r: f32 = 0.0;
    // Whether message d must be recomputed (accumulates its input change).
    let needed = |d: usize, res: &[f32], acc: &mut [f32]| {
        let (u, v) = (msg_from(edges, d), msg_to(edges, d));
        let pc = prev[u];
        let input = if pc.1 as usize == v { pc.2 } else { pc.0 };
        let i = d - lo;
        acc[i] += input;
        !(res[i] < still && acc[i] < still)
    };
    let mut d = lo;
    while d < hi {
        // Both messages of an edge are consecutive ids and neither reads
        // the other, so when both move they are computed in one pass over
        // the factor, with the same result as one after the other.
        let pair = d & 1 == 0 && d + 1 < hi;
        let n0 = needed(d, res, acc);
        let n1 = pair && needed(d + 1, res, acc);
        let view = MsgView {
            own: region,
            own_lo: lo,
            own_hi: hi,
            rest: snap,
            k,
        };
        let (r0, r1) = match (n0, n1) {
            (true, true) => {
                let (a, b) = compute_pair(pb, &view, d / 2, alpha, sc, &mut out, &mut out2);
                (Some(a), Some(b))
            }
            (true, false) => (
                Some(compute_message(pb, &view, d, alpha, sc, &mut out)),
                None,
            ),
            (false, true) => {
                let b = compute_message(pb, &view, d + 1, alpha, sc, &mut out2);
                (None, Some(b))
            }
            (false, false) => (None, None),
        };
        for (dd, rd, o) in [(d, r0, &out), (d + 1, r1, &out2)] {
            let Some(rd) = rd else { continue };
            let i = dd - lo;
            region[i * k..(i + 1) * k].copy_from_slice(&o[..k]);
            res[i] = rd;
            acc[i] = 0.0;
            let (u, v) = (msg_from(edges, dd), msg_to(edges, dd));
            note_change(&mut next[v], rd, u);
            r = r.max(rd);
        }
        d += if pair { 2 } else { 1 };
    }
    sc.out = out;
    sc.out2 = out2;
    r
}

/// One block Gauss–Seidel sweep: the messages are split into
/// [`SWEEP_BLOCKS`] fixed blocks by id; within a block they are updated in
/// place from the newest values (so information crosses the graph within
/// one sweep and the damped iteration converges where flooding
/// oscillates), across blocks from the values at the start of the sweep
/// (kept in `snap`), so blocks run in parallel and the result does not
/// depend on the thread count. Messages that have stopped moving (own
/// residual and the change of their inputs since they were last computed
/// both below `still`, in probability) are not recomputed: on dense scenes
/// most of the graph settles within a few sweeps while a few strong
/// factors keep oscillating. Returns the max residual of the messages
/// computed.
#[allow(clippy::too_many_arguments)]
pub fn sweep_iteration(
    pb: &LbpProblem<'_>,
    logm: &mut [f32],
    snap: &mut [f32],
    alpha: f32,
    still: f32,
    lazy: &mut LazySweep,
    pool: Option<&rayon::ThreadPool>,
    scratch: &mut [MsgScratch],
) -> f32 {
    let k = pb.k;
    let n_msgs = 2 * pb.graph.edges.len();
    let (logm, snap) = (&mut logm[..n_msgs * k], &mut snap[..n_msgs * k]);
    snap.copy_from_slice(logm);
    let snap = &*snap;
    let mid = n_msgs.div_ceil(SWEEP_BLOCKS);
    let (r0, r1) = logm.split_at_mut(mid * k);
    let (res0, res1) = lazy.res[..n_msgs].split_at_mut(mid);
    let (acc0, acc1) = lazy.acc[..n_msgs].split_at_mut(mid);
    let prev = &lazy.prev[..];
    let [n0, n1] = &mut lazy.next;
    for n in [&mut *n0, &mut *n1] {
        n.fill((0.0, u32::MAX, 0.0));
    }
    let (a, b) = match (pool, scratch) {
        (Some(pool), [s0, s1, ..]) if n_msgs >= 8 => pool.join(
            || sweep_block(pb, r0, 0, mid, snap, alpha, still, res0, acc0, prev, n0, s0),
            || {
                sweep_block(
                    pb, r1, mid, n_msgs, snap, alpha, still, res1, acc1, prev, n1, s1,
                )
            },
        ),
        (_, [s0, ..]) => (
            sweep_block(pb, r0, 0, mid, snap, alpha, still, res0, acc0, prev, n0, s0),
            sweep_block(
                pb, r1, mid, n_msgs, snap, alpha, still, res1, acc1, prev, n1, s0,
            ),
        ),
        (_, []) => (0.0, 0.0),
    };
    // This sweep's node changes become the next sweep's inputs.
    // (Messages into a node come from distinct sources, so the merged
    // second largest is the larger of the winner's second and the other's
    // largest.)
    for (p, (&x, &y)) in lazy.prev.iter_mut().zip(n0.iter().zip(n1.iter())) {
        let (hi, lo) = if x.0 >= y.0 { (x, y) } else { (y, x) };
        *p = (hi.0, hi.1, hi.2.max(lo.0));
    }
    a.max(b)
}

/// Fixed number of blocks of [`sweep_iteration`] (not the thread count,
/// so that plans are identical for any number of threads).
pub const SWEEP_BLOCKS: usize = 2;

/// Node beliefs `b_n ∝ exp(−U_n) Π_in m` into `out` (node-major, len nodes·K).
pub fn beliefs(pb: &LbpProblem<'_>, logm: &[f32], lw: &mut [f32], out: &mut [f32]) {
    let k = pb.k;
    for n in 0..pb.graph.nodes {
        let l = &mut lw[..k];
        for (x, &u) in l.iter_mut().zip(&pb.unary[n * k..(n + 1) * k]) {
            *x = -u;
        }
        for &d in pb.graph.incoming(n) {
            for (x, &m) in l.iter_mut().zip(&logm[d * k..(d + 1) * k]) {
                *x += m;
            }
        }
        crate::math::softmax_into(l, &mut out[n * k..(n + 1) * k]);
    }
}

/// Ego-conditioned marginal of the actor on ego edge `e` (edge.i = 0):
/// `p(b | a) ∝ φ_i(b) ψ_0i(a, b) Π_{k∈N(i)\0} m_{k→i}(b)`, as the product of
/// incoming messages (not a belief divided by a message). Writes K×K rows
/// (row = ego sample a, each summing to 1) into `out`; `energy` is E_0i.
/// Also writes the cavity `φ_i(b) Π_{k∈N(i)\0} m_{k→i}(b)`, normalised,
/// into `cavity` (len K): the actor's distribution as if it ignored the
/// ego, which is what a row of `out` equals where E_0i(a, ·) is zero.
pub fn conditional(
    pb: &LbpProblem<'_>,
    logm: &[f32],
    e: usize,
    energy: &[f32],
    lq: &mut [f32],
    out: &mut [f32],
    cavity: &mut [f32],
) {
    let k = pb.k;
    let edge = pb.graph.edges[e];
    debug_assert_eq!(edge.i, 0);
    let i = edge.j;
    let from_ego = 2 * e; // 0 → i
    let lq = &mut lq[..k];
    for (x, &u) in lq.iter_mut().zip(&pb.unary[i * k..(i + 1) * k]) {
        *x = -u;
    }
    for &d in pb.graph.incoming(i) {
        if d == from_ego {
            continue;
        }
        for (x, &m) in lq.iter_mut().zip(&logm[d * k..(d + 1) * k]) {
            *x += m;
        }
    }
    crate::math::softmax_into(lq, &mut cavity[..k]);
    for a in 0..k {
        let row = &mut out[a * k..(a + 1) * k];
        let er = &energy[a * k..(a + 1) * k];
        let mut mx = f32::NEG_INFINITY;
        for ((r, &q), &ev) in row.iter_mut().zip(lq.iter()).zip(er) {
            *r = q - ev;
            mx = mx.max(*r);
        }
        let mut s = 0.0;
        for r in row.iter_mut() {
            *r = fast_exp(*r - mx);
            s += *r;
        }
        let inv = 1.0 / s;
        for r in row.iter_mut() {
            *r *= inv;
        }
    }
}
