//! Unrolled sum-product loopy BP in the log domain (f64), the paper's loss
//! on its beliefs, and hand-written reverse mode through every iteration.
//!
//! Forward, per iteration t and directed message s→r on edge (i, j):
//! `h(a) = −U_s(a) + Σ_{d ∈ in(s), d ≠ r→s} m_t[d](a)`,
//! `n(b) = LSE_a(h(a) − E_sr(a, b))` normalised, and
//! `m_{t+1} = normalise((1 − α)·n + α·m_t)` (damping in the log domain;
//! α = 0 on forests, where flooding is exact after the diameter).
//! Beliefs `log b_n = normalise(−U_n + Σ_{d ∈ in(n)} m_T[d])`, pairwise
//! beliefs on edge (i, j) `log b_ij(a, b) = normalise(h_{i→j}(a) + h_{j→i}(b) − E_ij(a, b))`.
//!
//! Loss (DESIGN §6): per node `−log b(y*) + log Σ_{y ∉ Δ} b(y)` and per
//! edge the same over pairs outside `Δ_i × Δ_j`; Δ = ∅ is plain
//! cross-entropy.

/// LBP settings of the unrolled computation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BpConfig {
    /// Iterations (fixed: the unrolled network's depth).
    pub iters: usize,
    /// Log-domain damping on loopy graphs (forests use 0).
    pub damping: f64,
}

impl Default for BpConfig {
    fn default() -> Self {
        BpConfig {
            iters: 10,
            damping: 0.5,
        }
    }
}

/// A graph over `nodes` nodes with `k` states each.
#[derive(Debug, Clone)]
pub struct BpGraph {
    /// States per node.
    pub k: usize,
    /// Nodes.
    pub nodes: usize,
    /// Edges (i, j).
    pub edges: Vec<(usize, usize)>,
    /// Directed messages into each node (`2e`: i→j, `2e + 1`: j→i).
    pub incoming: Vec<Vec<usize>>,
    /// No cycles.
    pub forest: bool,
}

impl BpGraph {
    /// The graph of `edges`.
    pub fn new(k: usize, nodes: usize, edges: &[(usize, usize)]) -> BpGraph {
        let mut incoming = vec![Vec::new(); nodes];
        for (e, &(i, j)) in edges.iter().enumerate() {
            incoming[j].push(2 * e);
            incoming[i].push(2 * e + 1);
        }
        // Union-find cycle test.
        let mut parent: Vec<usize> = (0..nodes).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        let mut forest = true;
        for &(i, j) in edges {
            let (a, b) = (find(&mut parent, i), find(&mut parent, j));
            if a == b {
                forest = false;
            } else {
                parent[a] = b;
            }
        }
        BpGraph {
            k,
            nodes,
            edges: edges.to_vec(),
            incoming,
            forest,
        }
    }

    fn src(&self, d: usize) -> usize {
        let (i, j) = self.edges[d / 2];
        if d & 1 == 0 {
            i
        } else {
            j
        }
    }
}

/// Forward results kept for the backward pass.
#[derive(Debug, Clone, Default)]
pub struct Tape {
    /// Messages per iteration, `(t·msgs + d)·k + b` (t = 0..=iters).
    pub logm: Vec<f64>,
    /// Normalised new messages before damping, `(t·msgs + d)·k + b`.
    pub newm: Vec<f64>,
    /// Final log-beliefs, `n·k + a`.
    pub logb: Vec<f64>,
    /// Final pairwise log-beliefs, `e·k² + a·k + b`.
    pub logp: Vec<f64>,
    /// Damping used.
    pub alpha: f64,
    /// Iterations run.
    pub iters: usize,
}

fn lse(x: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = x.clone().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + x.map(|v| (v - m).exp()).sum::<f64>().ln()
}

fn normalise(x: &mut [f64]) {
    let z = lse(x.iter().copied());
    for v in x {
        *v -= z;
    }
}

/// Energy of the pair as seen from message `d`'s source state `a` and
/// target state `b`.
#[inline]
fn e_dir(en: &[f64], k: usize, e: usize, d: usize, a: usize, b: usize) -> f64 {
    let base = e * k * k;
    if d & 1 == 0 {
        en[base + a * k + b]
    } else {
        en[base + b * k + a]
    }
}

/// `h` of directed message `d` from messages `m` (len msgs·k).
fn cavity(g: &BpGraph, u: &[f64], m: &[f64], d: usize, h: &mut [f64]) {
    let k = g.k;
    let s = g.src(d);
    for a in 0..k {
        h[a] = -u[s * k + a];
    }
    for &d2 in &g.incoming[s] {
        if d2 != (d ^ 1) {
            for a in 0..k {
                h[a] += m[d2 * k + a];
            }
        }
    }
}

/// Runs the unrolled LBP for unaries `u` (nodes·k) and energies `en`
/// (edges·k²).
pub fn forward(g: &BpGraph, u: &[f64], en: &[f64], cfg: &BpConfig) -> Tape {
    let k = g.k;
    let msgs = 2 * g.edges.len();
    let alpha = if g.forest { 0.0 } else { cfg.damping };
    let iters = if msgs == 0 { 0 } else { cfg.iters };
    let mut logm = vec![-(k as f64).ln(); (iters + 1) * msgs * k];
    let mut newm = vec![0.0; iters * msgs * k];
    let mut h = vec![0.0; k];
    for t in 0..iters {
        let (cur, next) = logm.split_at_mut((t + 1) * msgs * k);
        let cur = &cur[t * msgs * k..];
        for d in 0..msgs {
            let e = d / 2;
            cavity(g, u, cur, d, &mut h);
            let nm = &mut newm[(t * msgs + d) * k..(t * msgs + d + 1) * k];
            for b in 0..k {
                nm[b] = lse((0..k).map(|a| h[a] - e_dir(en, k, e, d, a, b)));
            }
            normalise(nm);
            let out = &mut next[d * k..(d + 1) * k];
            for b in 0..k {
                out[b] = (1.0 - alpha) * nm[b] + alpha * cur[d * k + b];
            }
            normalise(out);
        }
    }
    let last = &logm[iters * msgs * k..];
    let mut logb = vec![0.0; g.nodes * k];
    for n in 0..g.nodes {
        let b = &mut logb[n * k..(n + 1) * k];
        for a in 0..k {
            b[a] = -u[n * k + a];
        }
        for &d in &g.incoming[n] {
            for a in 0..k {
                b[a] += last[d * k + a];
            }
        }
        normalise(b);
    }
    let mut logp = vec![0.0; g.edges.len() * k * k];
    let (mut hi, mut hj) = (vec![0.0; k], vec![0.0; k]);
    for e in 0..g.edges.len() {
        cavity(g, u, last, 2 * e, &mut hi);
        cavity(g, u, last, 2 * e + 1, &mut hj);
        let p = &mut logp[e * k * k..(e + 1) * k * k];
        for a in 0..k {
            for b in 0..k {
                p[a * k + b] = hi[a] + hj[b] - en[e * k * k + a * k + b];
            }
        }
        normalise(p);
    }
    Tape {
        logm,
        newm,
        logb,
        logp,
        alpha,
        iters,
    }
}

/// Which loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LossKind {
    /// Ignore set Δ of the `ignore_k` samples nearest the truth (paper).
    Ignore,
    /// Plain cross-entropy (Δ = ∅).
    Plain,
}

/// Targets of the loss: the true state per node, its ignore set, and the
/// weight of the pairwise terms.
pub struct Target<'a> {
    /// True state per node.
    pub truth: usize,
    /// Ignore sets, `n·ignore_k + r`.
    pub ignore: &'a [u16],
    /// Ignore-set size.
    pub ignore_k: usize,
    /// Weight of the pairwise terms.
    pub pair_weight: f64,
    /// Which loss.
    pub kind: LossKind,
}

/// Mask of the states outside Δ of node n.
fn outside(tg: &Target<'_>, n: usize, k: usize) -> Vec<bool> {
    let mut m = vec![true; k];
    if tg.kind == LossKind::Ignore {
        for &a in &tg.ignore[n * tg.ignore_k..(n + 1) * tg.ignore_k] {
            m[a as usize] = false;
        }
    }
    m
}

/// The loss and its gradient with respect to the final log-beliefs and
/// pairwise log-beliefs.
pub fn loss(g: &BpGraph, tape: &Tape, tg: &Target<'_>) -> (f64, Vec<f64>, Vec<f64>) {
    let k = g.k;
    let mut l = 0.0;
    let mut dlogb = vec![0.0; g.nodes * k];
    let mut dlogp = vec![0.0; g.edges.len() * k * k];
    let masks: Vec<Vec<bool>> = (0..g.nodes).map(|n| outside(tg, n, k)).collect();
    for n in 0..g.nodes {
        let b = &tape.logb[n * k..(n + 1) * k];
        let m = &masks[n];
        let z = lse((0..k).filter(|&a| m[a]).map(|a| b[a]));
        l += -b[tg.truth] + z;
        let db = &mut dlogb[n * k..(n + 1) * k];
        db[tg.truth] -= 1.0;
        for a in 0..k {
            if m[a] {
                db[a] += (b[a] - z).exp();
            }
        }
    }
    if tg.pair_weight != 0.0 {
        for (e, &(i, j)) in g.edges.iter().enumerate() {
            let p = &tape.logp[e * k * k..(e + 1) * k * k];
            let (mi, mj) = (&masks[i], &masks[j]);
            let inside = |q: usize| mi[q / k] && mj[q % k];
            let z = lse((0..k * k).filter(|&q| inside(q)).map(|q| p[q]));
            let gt = tg.truth * k + tg.truth;
            l += tg.pair_weight * (-p[gt] + z);
            let dp = &mut dlogp[e * k * k..(e + 1) * k * k];
            dp[gt] -= tg.pair_weight;
            for q in 0..k * k {
                if inside(q) {
                    dp[q] += tg.pair_weight * (p[q] - z).exp();
                }
            }
        }
    }
    (l, dlogb, dlogp)
}

/// Backward of `y = normalise(x)` given `y` and `dy`: returns `dx`.
fn normalise_back(y: &[f64], dy: &[f64], dx: &mut [f64]) {
    let s: f64 = dy.iter().sum();
    for i in 0..y.len() {
        dx[i] = dy[i] - y[i].exp() * s;
    }
}

/// Reverse mode: gradients of the loss with respect to the unaries
/// (nodes·k) and the energies (edges·k²), given the loss's gradients on
/// the beliefs.
pub fn backward(
    g: &BpGraph,
    u: &[f64],
    en: &[f64],
    tape: &Tape,
    dlogb: &[f64],
    dlogp: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let k = g.k;
    let msgs = 2 * g.edges.len();
    let iters = tape.iters;
    let alpha = tape.alpha;
    let mut du = vec![0.0; g.nodes * k];
    let mut de = vec![0.0; g.edges.len() * k * k];
    // dL/dm_t for the current t.
    let mut gm = vec![0.0; msgs * k];
    let last = &tape.logm[iters * msgs * k..(iters + 1) * msgs * k];
    let mut tmp = vec![0.0; k * k];
    // Beliefs.
    for n in 0..g.nodes {
        let y = &tape.logb[n * k..(n + 1) * k];
        normalise_back(y, &dlogb[n * k..(n + 1) * k], &mut tmp[..k]);
        for a in 0..k {
            du[n * k + a] -= tmp[a];
        }
        for &d in &g.incoming[n] {
            for a in 0..k {
                gm[d * k + a] += tmp[a];
            }
        }
    }
    // Pairwise beliefs.
    let mut dh = vec![0.0; k];
    for (e, _) in g.edges.iter().enumerate() {
        let y = &tape.logp[e * k * k..(e + 1) * k * k];
        let dy = &dlogp[e * k * k..(e + 1) * k * k];
        if dy.iter().all(|&v| v == 0.0) {
            continue;
        }
        normalise_back(y, dy, &mut tmp);
        for (dir, d) in [(0, 2 * e), (1, 2 * e + 1)] {
            for x in 0..k {
                dh[x] = (0..k)
                    .map(|o| {
                        if dir == 0 {
                            tmp[x * k + o]
                        } else {
                            tmp[o * k + x]
                        }
                    })
                    .sum();
            }
            cavity_back(g, d, &dh, &mut du, &mut gm);
        }
        for q in 0..k * k {
            de[e * k * k + q] -= tmp[q];
        }
    }
    let _ = last;
    // Iterations, newest first.
    let mut h = vec![0.0; k];
    let mut w = vec![0.0; k];
    let mut dz = vec![0.0; k];
    let mut dn = vec![0.0; k];
    for t in (0..iters).rev() {
        let cur = &tape.logm[t * msgs * k..(t + 1) * msgs * k];
        let next = &tape.logm[(t + 1) * msgs * k..(t + 2) * msgs * k];
        let mut gprev = vec![0.0; msgs * k];
        for d in 0..msgs {
            let e = d / 2;
            let gy = &gm[d * k..(d + 1) * k];
            if gy.iter().all(|&v| v == 0.0) {
                continue;
            }
            // m_{t+1} = normalise(z), z = (1 − α) n + α m_t.
            normalise_back(&next[d * k..(d + 1) * k], gy, &mut dz);
            for b in 0..k {
                gprev[d * k + b] += alpha * dz[b];
            }
            let nm = &tape.newm[(t * msgs + d) * k..(t * msgs + d + 1) * k];
            for b in 0..k {
                dz[b] *= 1.0 - alpha;
            }
            // n = normalise(raw).
            normalise_back(nm, &dz, &mut dn);
            // raw(b) = LSE_a(h(a) − E(a, b)).
            cavity(g, u, cur, d, &mut h);
            dh.iter_mut().for_each(|x| *x = 0.0);
            for b in 0..k {
                if dn[b] == 0.0 {
                    continue;
                }
                for a in 0..k {
                    w[a] = h[a] - e_dir(en, k, e, d, a, b);
                }
                let z = lse(w.iter().copied());
                for a in 0..k {
                    let p = (w[a] - z).exp() * dn[b];
                    dh[a] += p;
                    let q = if d & 1 == 0 { a * k + b } else { b * k + a };
                    de[e * k * k + q] -= p;
                }
            }
            cavity_back(g, d, &dh, &mut du, &mut gprev);
        }
        gm = gprev;
    }
    (du, de)
}

/// Backward of [`cavity`]: `dh` into the unaries and the incoming messages.
fn cavity_back(g: &BpGraph, d: usize, dh: &[f64], du: &mut [f64], gm: &mut [f64]) {
    let k = g.k;
    let s = g.src(d);
    for a in 0..k {
        du[s * k + a] -= dh[a];
    }
    for &d2 in &g.incoming[s] {
        if d2 != (d ^ 1) {
            for a in 0..k {
                gm[d2 * k + a] += dh[a];
            }
        }
    }
}

/// Ego-conditioned marginal of the actor on ego edge `e` (edge (0, j)):
/// `p(y_j = b | y_0 = a) ∝ exp(h_{j→0}(b) − E_0j(a, b))`, as log-probabilities.
pub fn conditional(
    g: &BpGraph,
    u: &[f64],
    en: &[f64],
    tape: &Tape,
    e: usize,
    a: usize,
) -> Vec<f64> {
    let k = g.k;
    let msgs = 2 * g.edges.len();
    let last = &tape.logm[tape.iters * msgs * k..(tape.iters + 1) * msgs * k];
    let mut h = vec![0.0; k];
    cavity(g, u, last, 2 * e + 1, &mut h);
    let mut out: Vec<f64> = (0..k).map(|b| h[b] - en[e * k * k + a * k + b]).collect();
    normalise(&mut out);
    out
}
