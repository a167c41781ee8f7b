//! Gradients through the unrolled LBP equal central finite differences on
//! small random problems (trees and loopy graphs, both losses, pairwise
//! terms on and off), over every weight of the table: the map terms
//! (boundary, out-of-lane, consistency) and the γ-charged hard terms
//! included, with a fixed energy part on the ego.

use rp_train::bp::{BpConfig, LossKind};
use rp_train::fit::{scene_loss, LossOptions};
use rp_train::problem::{Problem, NP};
use rp_train::table;

struct Lcg(u64);
impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A random problem: `nodes` nodes, `k` states (the last is the truth),
/// the given edges with every sample pair carrying random features.
fn random_problem(seed: u64, nodes: usize, k: usize, edges: &[(usize, usize)]) -> Problem {
    let mut r = Lcg(seed);
    let s = table::unary_slots();
    let ux = (0..nodes * k * s)
        .map(|_| (3.0 * r.unit()) as f32)
        .collect();
    // The fixed part (the ego's hard terms at a planning γ).
    let uconst = (0..nodes * k)
        .map(|i| if i < k { (2.0 * r.unit()) as f32 } else { 0.0 })
        .collect();
    let (mut pstart, mut pidx, mut pval) = (vec![0], Vec::new(), Vec::new());
    for _ in edges {
        for q in 0..k * k {
            if r.unit() < 0.7 {
                pidx.push(q as u32);
                let mut x = [0.0f32; NP];
                for v in x.iter_mut() {
                    *v = if r.unit() < 0.5 { 0.0 } else { r.unit() as f32 };
                }
                pval.push(x);
            }
        }
        pstart.push(pidx.len());
    }
    let ignore_k = 1;
    Problem {
        k,
        gt: Some(k - 1),
        nodes,
        group: (0..nodes).map(|n| table::class_group(n, 0)).collect(),
        ux,
        uconst,
        edges: edges.to_vec(),
        pstart,
        pidx,
        pval,
        ignore: (0..nodes).map(|n| (n % (k - 1)) as u16).collect(),
        ignore_k,
        nearest: vec![0; nodes],
        ade: vec![0.0; nodes * k],
        fde: vec![0.0; nodes * k],
        mean_speed: vec![0.0; nodes * k],
    }
}

fn random_theta(seed: u64) -> Vec<f64> {
    let mut r = Lcg(seed ^ 0xABCD);
    (0..table::num_params())
        .map(|_| 0.2 + 0.8 * r.unit())
        .collect()
}

fn check(pb: &Problem, theta: &[f64], o: &LossOptions) -> f64 {
    let (_, g) = scene_loss(pb, theta, o, true);
    let mut worst: f64 = 0.0;
    for p in 0..theta.len() {
        let h = 1e-5;
        let (mut tp, mut tm) = (theta.to_vec(), theta.to_vec());
        tp[p] += h;
        tm[p] -= h;
        let fd = (scene_loss(pb, &tp, o, false).0 - scene_loss(pb, &tm, o, false).0) / (2.0 * h);
        let err = (g[p] - fd).abs() / g[p].abs().max(fd.abs()).max(1e-6);
        // Entries whose gradient is ~0 in both are compared absolutely.
        let err = if g[p].abs().max(fd.abs()) < 1e-7 {
            0.0
        } else {
            err
        };
        assert!(
            err <= 1e-3,
            "param {} ({}): analytic {} vs finite difference {fd} (rel {err:e})",
            p,
            table::names()[p],
            g[p]
        );
        worst = worst.max(err);
    }
    worst
}

fn opts(kind: LossKind, pair_weight: f64, iters: usize) -> LossOptions {
    LossOptions {
        kind,
        pair_weight,
        bp: BpConfig {
            iters,
            damping: 0.5,
        },
    }
}

#[test]
fn tree_gradients_match_finite_differences() {
    // A star around the ego plus a chain: a tree.
    let edges = [(0, 1), (0, 2), (2, 3), (3, 4)];
    for seed in 1..4 {
        let pb = random_problem(seed, 5, 4, &edges);
        for kind in [LossKind::Ignore, LossKind::Plain] {
            for pw in [0.0, 1.0] {
                check(&pb, &random_theta(seed), &opts(kind, pw, 6));
            }
        }
    }
}

#[test]
fn loopy_gradients_match_finite_differences() {
    // Two cycles sharing the ego.
    let edges = [(0, 1), (1, 2), (0, 2), (0, 3), (3, 4), (2, 4)];
    for seed in 10..13 {
        let pb = random_problem(seed, 5, 4, &edges);
        for kind in [LossKind::Ignore, LossKind::Plain] {
            check(&pb, &random_theta(seed), &opts(kind, 1.0, 8));
        }
        check(&pb, &random_theta(seed), &opts(LossKind::Ignore, 0.5, 1));
    }
}

#[test]
fn tree_beliefs_are_exact() {
    // On a tree the unrolled LBP (undamped there) gives the brute-force
    // marginals of the joint distribution.
    let edges = [(0, 1), (1, 2), (1, 3)];
    let pb = random_problem(7, 4, 3, &edges);
    let theta = random_theta(7);
    let (mut u, mut en) = (Vec::new(), Vec::new());
    pb.unary_energies(&theta, &mut u);
    pb.pair_energies(&theta, &mut en);
    let g = rp_train::bp::BpGraph::new(3, 4, &edges);
    let tape = rp_train::bp::forward(
        &g,
        &u,
        &en,
        &BpConfig {
            iters: 5,
            damping: 0.5,
        },
    );
    let k = 3;
    let mut marg = vec![0.0f64; 4 * k];
    let mut z = 0.0;
    for s in 0..k.pow(4) {
        let y = [s % k, (s / k) % k, (s / 9) % k, (s / 27) % k];
        let mut c: f64 = (0..4).map(|n| u[n * k + y[n]]).sum();
        for (e, &(i, j)) in edges.iter().enumerate() {
            c += en[e * k * k + y[i] * k + y[j]];
        }
        let p = (-c).exp();
        z += p;
        for n in 0..4 {
            marg[n * k + y[n]] += p;
        }
    }
    for (i, m) in marg.iter().enumerate() {
        let b = tape.logb[i].exp();
        assert!(
            (b - m / z).abs() < 1e-9,
            "node {} state {}: {b} vs {}",
            i / k,
            i % k,
            m / z
        );
    }
}
