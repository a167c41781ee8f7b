//! The kept-edge graph, its message ids and forest schedule, and the
//! factors ψ of its edges (their non-trivial block, the rest being 1).

use super::*;
use crate::math::fast_exp;
use crate::pool::{chunks, chunks_mut, items_mut, WorkPool};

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
    pub(super) parent: Vec<usize>,
    pub(super) order: Vec<usize>,
    pub(super) stack: Vec<usize>,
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

/// The factors ψ = e^{−(E − min E)} of every edge, stored as their
/// non-trivial block: the rows `A` (samples of `edge.i`) and columns `B`
/// (samples of `edge.j`) with some ψ < 1, and ψ on `A × B` as a dense
/// matrix (rows padded to whole blocks of eight with 0). Every entry
/// outside `A × B` is exactly 1 (pairs of samples that never come near each
/// other), so a message product needs only the block and the sums of the
/// weights outside it (see `pair_kernel`).
#[derive(Debug, Default, Clone)]
pub struct Factors {
    /// K, and K rounded up to a multiple of eight (the row stride of `sub`).
    pub(super) k: usize,
    pub(super) kp: usize,
    /// Per edge: |A| and |B|.
    pub(super) na: Vec<u32>,
    pub(super) nb: Vec<u32>,
    /// Per edge (slot of K): the samples of A, increasing.
    pub(super) rows: Vec<u16>,
    /// Per edge (slot of K): the samples of B, increasing.
    pub(super) cols: Vec<u16>,
    /// Per edge (slot of K): 1.0 for a sample of i outside A, else 0.0.
    pub(super) free_rows: Vec<f32>,
    /// Per edge (slot of K): 1.0 for a sample of j outside B, else 0.0.
    pub(super) free_cols: Vec<f32>,
    /// Per edge (slot of K · Kp): ψ on A × B, row ai at `ai · ⌈|B|⌉₈`.
    pub(super) sub: Vec<f32>,
}

/// One edge's factor as [`Factors`] stores it.
pub(super) struct EdgeFactor<'a> {
    pub(super) rows: &'a [u16],
    pub(super) cols: &'a [u16],
    pub(super) free_rows: &'a [f32],
    pub(super) free_cols: &'a [f32],
    /// |B| rounded up to a multiple of eight: the row length in `sub`.
    pub(super) nbp: usize,
    pub(super) sub: &'a [f32],
}

impl Factors {
    /// Edge `e`'s factor.
    #[inline]
    pub(super) fn edge(&self, e: usize) -> EdgeFactor<'_> {
        let (k, kp) = (self.k, self.kp);
        let (na, nb) = (self.na[e] as usize, self.nb[e] as usize);
        let nbp = nb.next_multiple_of(8);
        EdgeFactor {
            rows: &self.rows[e * k..e * k + na],
            cols: &self.cols[e * k..e * k + nb],
            free_rows: &self.free_rows[e * k..(e + 1) * k],
            free_cols: &self.free_cols[e * k..(e + 1) * k],
            nbp,
            sub: &self.sub[e * k * kp..e * k * kp + na * nbp],
        }
    }

    /// ψ(a, b) of edge `e` (1 outside the stored block).
    #[cfg(test)]
    pub(super) fn psi(&self, e: usize, a: usize, b: usize) -> f32 {
        let f = self.edge(e);
        match (
            f.rows.iter().position(|&x| x as usize == a),
            f.cols.iter().position(|&x| x as usize == b),
        ) {
            (Some(ai), Some(bi)) => f.sub[ai * f.nbp + bi],
            _ => 1.0,
        }
    }

    /// Builds the factors of every edge from its energies (`n_edges`
    /// matrices of K × K, row = sample of `edge.i`), each into fixed slots,
    /// in parallel on `pool`. Entries below [`PSI_FLOOR`] are stored as 0:
    /// products of such entries are subnormal, which costs ~100x per
    /// operation on x86.
    pub fn build(&mut self, energy: &[f32], n_edges: usize, k: usize, pool: Option<&WorkPool>) {
        let kk = k * k;
        let kp = k.next_multiple_of(8);
        self.k = k;
        self.kp = kp;
        // Grow only: every slot is written (up to its lengths) before it is
        // read.
        for v in [&mut self.na, &mut self.nb] {
            v.clear();
            v.resize(n_edges, 0);
        }
        for v in [&mut self.rows, &mut self.cols] {
            if v.len() < n_edges * k {
                v.resize(n_edges * k, 0);
            }
        }
        for v in [&mut self.free_rows, &mut self.free_cols] {
            if v.len() < n_edges * k {
                v.resize(n_edges * k, 0.0);
            }
        }
        if self.sub.len() < n_edges * k * kp {
            self.sub.resize(n_edges * k * kp, 0.0);
        }
        type Slots<'s> = (
            ((&'s mut u32, &'s mut u32), (&'s mut [u16], &'s mut [u16])),
            ((&'s mut [f32], &'s mut [f32]), &'s mut [f32]),
        );
        let edge = |(en, (((na, nb), (rows, cols)), ((fr, fc), sub))): (&[f32], Slots<'_>)| {
            let mn = min_of(en);
            // Columns with some entry above the minimum, one bit each (the
            // OR of the rows' comparison masks), and the rows likewise.
            let mut col_mask = [0u8; rp_proto::MAX_SAMPLES.div_ceil(8)];
            let lo = [mn; 8];
            let mut n_a = 0;
            for (a, row) in en.chunks_exact(k).enumerate() {
                let blocks = row.chunks_exact(8);
                let rest = blocks.remainder();
                let mut any = 0u32;
                for (c, cm) in blocks.zip(col_mask.iter_mut()) {
                    let m = crate::math::lt_mask(&lo, c.try_into().unwrap());
                    *cm |= m as u8;
                    any |= m;
                }
                for (i, &x) in rest.iter().enumerate() {
                    let m = ((x > mn) as u8) << i;
                    col_mask[k / 8] |= m;
                    any |= m as u32;
                }
                fr[a] = if any != 0 { 0.0 } else { 1.0 };
                rows[n_a] = a as u16;
                n_a += (any != 0) as usize;
            }
            let mut n_b = 0;
            for (b, f) in fc.iter_mut().enumerate() {
                let h = col_mask[b / 8] >> (b % 8) & 1 != 0;
                *f = if h { 0.0 } else { 1.0 };
                cols[n_b] = b as u16;
                n_b += h as usize;
            }
            *na = n_a as u32;
            *nb = n_b as u32;
            let nbp = n_b.next_multiple_of(8);
            let mut x = [0.0f32; rp_proto::MAX_SAMPLES.next_multiple_of(8)];
            for (&a, out) in rows[..n_a].iter().zip(sub.chunks_exact_mut(nbp.max(1))) {
                let row = &en[a as usize * k..(a as usize + 1) * k];
                // SAFETY: `cols[..n_b]` holds samples b < k (written above),
                // and `row` has length k.
                unsafe { gather_row(row, &cols[..n_b], &mut x[..n_b]) };
                // The padding: e^{−∞} = 0 … stored as 0 below.
                for (o, &xv) in out[..n_b].iter_mut().zip(&x[..n_b]) {
                    let v = fast_exp(-(xv - mn));
                    *o = if v < PSI_FLOOR { 0.0 } else { v };
                }
                out[n_b..nbp].fill(0.0);
            }
        };
        let energy = &energy[..n_edges * kk];
        let (na, nb) = (&mut self.na[..], &mut self.nb[..]);
        let (rows, cols) = (&mut self.rows[..n_edges * k], &mut self.cols[..n_edges * k]);
        let (fr, fc) = (
            &mut self.free_rows[..n_edges * k],
            &mut self.free_cols[..n_edges * k],
        );
        let sub = &mut self.sub[..n_edges * k * kp];
        match pool {
            Some(pool) if n_edges > 1 => {
                let slots = (
                    (
                        (items_mut(na), items_mut(nb)),
                        (chunks_mut(rows, k), chunks_mut(cols, k)),
                    ),
                    (
                        (chunks_mut(fr, k), chunks_mut(fc, k)),
                        chunks_mut(sub, k * kp),
                    ),
                );
                pool.for_each_piece((chunks(energy, kk), slots), |_, x| edge(x));
            }
            _ => energy
                .chunks(kk)
                .zip(
                    na.iter_mut()
                        .zip(nb.iter_mut())
                        .zip(rows.chunks_mut(k).zip(cols.chunks_mut(k)))
                        .zip(
                            fr.chunks_mut(k)
                                .zip(fc.chunks_mut(k))
                                .zip(sub.chunks_mut(k * kp)),
                        ),
                )
                .for_each(edge),
        }
    }
}

/// `x[i] = row[cols[i]]` for every i, eight at a time with AVX2 gathers
/// where available (one instruction for eight scalar loads and stores).
///
/// # Safety
///
/// Every `cols[i]` must be below `row.len()`, and `x` at least as long as
/// `cols`.
#[inline(always)]
unsafe fn gather_row(row: &[f32], cols: &[u16], x: &mut [f32]) {
    let n = cols.len();
    debug_assert!(x.len() >= n && cols.iter().all(|&b| (b as usize) < row.len()));
    let mut i = 0;
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        // SAFETY: AVX2 is enabled at compile time; the index load reads
        // cols[i..i + 8] and the store writes x[i..i + 8] (i + 8 <= n, both
        // slices at least n long), and the gather reads `row` at those
        // indices, each below row.len() (the caller's contract).
        unsafe {
            while i + 8 <= n {
                let ix = _mm256_cvtepu16_epi32(_mm_loadu_si128(cols.as_ptr().add(i).cast()));
                let v = _mm256_i32gather_ps::<4>(row.as_ptr(), ix);
                _mm256_storeu_ps(x.as_mut_ptr().add(i), v);
                i += 8;
            }
        }
    }
    for (xv, &b) in x[i..n].iter_mut().zip(&cols[i..]) {
        *xv = row[b as usize];
    }
}

/// Minimum of an energy matrix (eight lanes, so it vectorises).
fn min_of(en: &[f32]) -> f32 {
    let mut mn = [f32::INFINITY; 8];
    let chunks = en.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            mn[l] = mn[l].min(c[l]);
        }
    }
    rest.iter().chain(&mn).fold(f32::INFINITY, |a, &b| a.min(b))
}
