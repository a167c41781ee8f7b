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
/// (row = ego sample a, each summing to 1) into `out`; `energy` is E_0i;
/// `lq` is scratch (len K).
/// Also writes the cavity `φ_i(b) Π_{k∈N(i)\0} m_{k→i}(b)`, normalised,
/// into `cavity` (len K): the actor's distribution as if it ignored the
/// ego, which is what a row of `out` equals where E_0i(a, ·) is zero.
pub fn conditional(
    pb: &LbpProblem<'_>,
    logm: &[f32],
    e: usize,
    energy: &[f32],
    lq: &mut [f32],
    (out, cavity): (&mut [f32], &mut [f32]),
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
    // Rows of an ego sample that does not interact with the actor (E_0i(a,
    // ·) all zero) are the same operations on the same inputs: computed
    // once, copied after.
    let mut zero_row = None;
    for a in 0..k {
        let er = &energy[a * k..(a + 1) * k];
        let zero = er.iter().fold(true, |z, &v| z & (v == 0.0));
        if zero {
            if let Some(z) = zero_row {
                out.copy_within(z * k..(z + 1) * k, a * k);
                continue;
            }
            zero_row = Some(a);
        }
        let row = &mut out[a * k..(a + 1) * k];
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every row computed as its own softmax of `log q − E(a, ·)`: the
    /// definition the zero-row copy must reproduce.
    fn conditional_by_rows(lq: &[f32], energy: &[f32], k: usize) -> Vec<f32> {
        let mut out = vec![0.0; k * k];
        for a in 0..k {
            let row = &mut out[a * k..(a + 1) * k];
            let mut mx = f32::NEG_INFINITY;
            for b in 0..k {
                row[b] = lq[b] - energy[a * k + b];
                mx = mx.max(row[b]);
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
        out
    }

    /// An ego edge (0, 1) and an actor–actor edge (1, 2) so the actor has
    /// an incoming message besides the ego's; rows of E_01 all zero (also
    /// −0.0), partly zero and dense: the result equals the row-by-row
    /// definition bit for bit, and the zero rows equal the cavity's
    /// distribution to rounding.
    #[test]
    fn zero_rows_are_copies_of_the_definition() {
        for k in [3usize, 8, 50, 100] {
            let mut state = 0x5eed_0000_0000_0000u64 ^ k as u64;
            let mut next = || {
                state = crate::math::splitmix64(state);
                (state >> 40) as f32 / (1u64 << 24) as f32
            };
            let mut graph = Graph::with_capacity(3, 2);
            graph.nodes = 3;
            graph.edges.push(Edge { i: 0, j: 1 });
            graph.edges.push(Edge { i: 1, j: 2 });
            graph.finish(3);
            let unary: Vec<f32> = (0..3 * k).map(|_| 5.0 * next()).collect();
            let logm: Vec<f32> = (0..4 * k).map(|_| -3.0 * next()).collect();
            let mut energy = vec![0.0f32; k * k];
            for a in 0..k {
                for b in 0..k {
                    energy[a * k + b] = match a % 4 {
                        0 => 0.0,
                        1 => -0.0,
                        2 if b % 3 == 0 => 100.0 * next(),
                        2 => 0.0,
                        _ => 20.0 * next(),
                    };
                }
            }
            let pb = LbpProblem {
                k,
                graph: &graph,
                unary: &unary,
                factors: &Factors::default(),
            };
            let (mut lq, mut out, mut cav) = (vec![0.0; k], vec![0.0; k * k], vec![0.0; k]);
            conditional(&pb, &logm, 0, &energy, &mut lq, (&mut out, &mut cav));
            // log q: the actor's unary and the message from node 2 (id 3).
            let q: Vec<f32> = (0..k).map(|b| -unary[k + b] + logm[3 * k + b]).collect();
            let want = conditional_by_rows(&q, &energy, k);
            for (i, (x, y)) in out.iter().zip(&want).enumerate() {
                assert_eq!(x.to_bits(), y.to_bits(), "k = {k}, entry {i}");
            }
            for a in (0..k).filter(|a| a % 4 < 2) {
                for b in 0..k {
                    assert!((out[a * k + b] - cav[b]).abs() < 1e-5, "k = {k} row {a}");
                }
            }
        }
    }
}
