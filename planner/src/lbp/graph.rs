//! The kept-edge graph, its message ids and forest schedule, and the
//! factors ψ of its edges (dense, or sparse CSR of ψ − 1).

use super::*;
use crate::math::fast_exp;
use rayon::prelude::*;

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
    pub(super) sparse: Vec<bool>,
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
                let mut push = |n: &mut usize, b: usize, x: f32| {
                    col[*n] = b as u16;
                    let v = fast_exp(-x);
                    val[*n] = if v < PSI_FLOOR { 0.0 } else { v };
                    *n += 1;
                };
                for (a, row) in en.chunks_exact(k).enumerate() {
                    rp[a] = (base + n) as u32;
                    // The positive entries in increasing b, found eight at a
                    // time from a comparison mask.
                    let blocks = row.chunks_exact(8);
                    let rest = blocks.remainder();
                    for (blk, c) in blocks.enumerate() {
                        let mut m = crate::math::lt_mask(&[0.0; 8], c.try_into().unwrap());
                        while m != 0 {
                            let b = blk * 8 + m.trailing_zeros() as usize;
                            push(&mut n, b, row[b]);
                            m &= m - 1;
                        }
                    }
                    for (i, &x) in rest.iter().enumerate() {
                        if x > 0.0 {
                            push(&mut n, k - rest.len() + i, x);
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
pub(super) fn min_and_nonzeros(en: &[f32]) -> (f32, usize) {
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
