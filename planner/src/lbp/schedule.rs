//! The schedules: exact two-pass on forests, flooding, and block
//! Gauss–Seidel sweeps that skip messages which stopped moving.

use super::*;
use crate::pool::{chunks_mut, items_mut, WorkPool};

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
    pool: Option<&WorkPool>,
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
            let residual = std::sync::Mutex::new(0.0f32);
            let pieces = (chunks_mut(next, per * k), items_mut(scratch));
            pool.for_each_piece(pieces, |ci, (chunk, sc)| {
                let r = flood_edges(pb, &view, ci * per / 2, chunk, alpha, sc);
                let mut m = residual.lock().unwrap_or_else(|e| e.into_inner());
                *m = m.max(r);
            });
            residual.into_inner().unwrap_or_else(|e| e.into_inner())
        }
        _ => flood_edges(pb, &view, 0, next, alpha, &mut scratch[0]),
    }
}

/// Both messages of the edges from `e0` on into `chunk` (two messages per
/// edge); returns their max residual.
pub(super) fn flood_edges(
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
        let (r0, r1) = compute_pair(pb, view, e0 + off, (alpha, alpha), sc, (o0, o1));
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
    pub(super) res: Vec<f32>,
    pub(super) acc: Vec<f32>,
    /// Per directed message: its residual has failed to shrink to
    /// [`OSC_SHRINK`] of the previous one (damped by `damping` from then on).
    pub(super) osc: Vec<bool>,
    /// Node changes of the previous sweep: (largest, its source, second).
    pub(super) prev: Vec<(f32, u32, f32)>,
    /// Node changes of this sweep, per block (merged after the sweep).
    pub(super) next: [Vec<(f32, u32, f32)>; SWEEP_BLOCKS],
}

impl LazySweep {
    /// Storage for up to `nodes` nodes and `edges` edges.
    pub fn with_capacity(nodes: usize, edges: usize) -> LazySweep {
        LazySweep {
            res: Vec::with_capacity(2 * edges),
            acc: Vec::with_capacity(2 * edges),
            osc: Vec::with_capacity(2 * edges),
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
        self.osc.clear();
        self.osc.resize(n_msgs, false);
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
pub(super) fn note_change(slot: &mut (f32, u32, f32), r: f32, from: usize) {
    if r > slot.0 {
        *slot = (r, from as u32, slot.0);
    } else if r > slot.2 {
        slot.2 = r;
    }
}

/// The damping of a sweep's messages and when a message counts as still.
#[derive(Debug, Clone, Copy)]
pub struct SweepDamping {
    /// Damping of a message's first computation and, once it oscillates,
    /// of every later one (`LbpParams::damping`).
    pub alpha: f32,
    /// Damping of a message that converges steadily
    /// (`LbpParams::damping_steady`).
    pub alpha_steady: f32,
    /// A message whose own last residual and accumulated input change are
    /// both below this is not recomputed (probability units).
    pub still: f32,
}

/// The messages of one block: ids `lo..hi`, stored in `region`.
pub(super) struct Block<'a> {
    pub(super) region: &'a mut [f32],
    pub(super) lo: usize,
    pub(super) hi: usize,
}

/// One block's share of the lazy sweep's state ([`LazySweep`]).
pub(super) struct BlockLazy<'a> {
    /// Per message of the block: last residual.
    pub(super) res: &'a mut [f32],
    /// Per message of the block: input change since it was computed.
    pub(super) acc: &'a mut [f32],
    /// Per message of the block: whether it has oscillated.
    pub(super) osc: &'a mut [bool],
    /// Per node: the last sweep's largest changes of its inputs.
    pub(super) prev: &'a [(f32, u32, f32)],
    /// Per node: this sweep's, from this block.
    pub(super) next: &'a mut [(f32, u32, f32)],
}

/// Messages of a block updated in place in id order, each from the newest
/// messages of its own block and the iteration-start values of the
/// others, `snap` (holding messages from `snap_lo` on); a still message
/// ([`SweepDamping::still`]) is left as it is. Returns the block's max
/// residual over the messages computed.
pub(super) fn sweep_block(
    pb: &LbpProblem<'_>,
    block: Block<'_>,
    (snap, snap_lo): (&[f32], usize),
    damping: SweepDamping,
    lazy: BlockLazy<'_>,
    sc: &mut MsgScratch,
) -> f32 {
    let Block { region, lo, hi } = block;
    let BlockLazy {
        res,
        acc,
        osc,
        prev,
        next,
    } = lazy;
    let SweepDamping {
        alpha,
        alpha_steady,
        still,
    } = damping;
    let k = pb.k;
    let edges = &pb.graph.edges;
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
            rest_lo: snap_lo,
            k,
        };
        // Everything the messages read from the current ones is read here,
        // so each result is then written straight over its old value.
        let [d0, d1] = &mut sc.dirs;
        if n0 {
            prepare_message(pb, &view, d, d0);
        }
        if n1 {
            prepare_message(pb, &view, d + 1, d1);
        }
        match (n0, n1) {
            (true, true) => pair_kernel(pb, d / 2, d0, d1),
            (true, false) => message_kernel(pb, d, d0),
            (false, true) => message_kernel(pb, d + 1, d1),
            (false, false) => {}
        }
        for (dd, need, ds) in [(d, n0, d0), (d + 1, n1, d1)] {
            if !need {
                continue;
            }
            let i = dd - lo;
            // The first computation (from the initial residual, infinite)
            // and every one after the message has oscillated: `alpha`.
            let damping = if osc[i] || !res[i].is_finite() {
                alpha
            } else {
                alpha_steady
            };
            let rd = finish_message(damping, ds, &mut region[i * k..(i + 1) * k]);
            // A residual that does not shrink by OSC_SHRINK marks an
            // oscillating message (the first one, against infinity, never).
            osc[i] |= rd > OSC_SHRINK * res[i];
            res[i] = rd;
            acc[i] = 0.0;
            let (u, v) = (msg_from(edges, dd), msg_to(edges, dd));
            note_change(&mut next[v], rd, u);
            r = r.max(rd);
        }
        d += if pair { 2 } else { 1 };
    }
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
/// `logm` holds the messages, `snap` receives their start-of-sweep copy.
pub fn sweep_iteration(
    pb: &LbpProblem<'_>,
    (logm, snap): (&mut [f32], &mut [f32]),
    damping: SweepDamping,
    lazy: &mut LazySweep,
    pool: Option<&WorkPool>,
    scratch: &mut [MsgScratch],
) -> f32 {
    let k = pb.k;
    let n_msgs = 2 * pb.graph.edges.len();
    let (logm, snap) = (&mut logm[..n_msgs * k], &mut snap[..n_msgs * k]);
    let mid = n_msgs.div_ceil(SWEEP_BLOCKS);
    let parallel = pool.is_some() && scratch.len() >= 2 && n_msgs >= 8;
    // In parallel both blocks read the other's start values from a copy;
    // one after the other, the first block reads the second's in place
    // (they change only after it) and only the first block is copied.
    if parallel {
        snap.copy_from_slice(logm);
    } else {
        snap[..mid * k].copy_from_slice(&logm[..mid * k]);
    }
    let snap = &*snap;
    let (r0, r1) = logm.split_at_mut(mid * k);
    let (res0, res1) = lazy.res[..n_msgs].split_at_mut(mid);
    let (acc0, acc1) = lazy.acc[..n_msgs].split_at_mut(mid);
    let (osc0, osc1) = lazy.osc[..n_msgs].split_at_mut(mid);
    let prev = &lazy.prev[..];
    let [n0, n1] = &mut lazy.next;
    for n in [&mut *n0, &mut *n1] {
        n.fill((0.0, u32::MAX, 0.0));
    }
    let whole = (snap, 0);
    let lazy0 = BlockLazy {
        res: res0,
        acc: acc0,
        osc: osc0,
        prev,
        next: n0,
    };
    let lazy1 = BlockLazy {
        res: res1,
        acc: acc1,
        osc: osc1,
        prev,
        next: n1,
    };
    let first = Block {
        region: r0,
        lo: 0,
        hi: mid,
    };
    let (a, b) = match (pool, scratch) {
        (Some(pool), [s0, s1, ..]) if parallel => pool.join(
            || sweep_block(pb, first, whole, damping, lazy0, s0),
            || {
                let second = Block {
                    region: r1,
                    lo: mid,
                    hi: n_msgs,
                };
                sweep_block(pb, second, whole, damping, lazy1, s1)
            },
        ),
        (_, [s0, ..]) => {
            // The first block reads the second's start values in place.
            let a = sweep_block(pb, first, (&*r1, mid), damping, lazy0, s0);
            let second = Block {
                region: r1,
                lo: mid,
                hi: n_msgs,
            };
            let b = sweep_block(pb, second, whole, damping, lazy1, s0);
            (a, b)
        }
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

/// A message whose residual is above this fraction of its previous one
/// is taken to oscillate, and damped by the full `damping` for the rest of
/// the run; default 0.7 (of 0.5 / 0.6 / 0.7 / 0.8 / 0.9 / 1.0 with
/// `damping_steady` 0.1, the only one that needed no more sweeps than
/// plain damping on any bench or example scene, docs/history/engine.md).
pub const OSC_SHRINK: f32 = 0.7;

/// Fixed number of blocks of [`sweep_iteration`] (not the thread count,
/// so that plans are identical for any number of threads).
pub const SWEEP_BLOCKS: usize = 2;
