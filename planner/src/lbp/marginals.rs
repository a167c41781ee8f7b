//! Node beliefs and the ego-conditioned marginals p(y_i | y_0).

use super::*;
use crate::math::fast_exp;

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
