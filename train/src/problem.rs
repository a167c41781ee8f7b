//! One training problem per recorded frame: the engine's own samples of
//! every agent (same seed, same sampler) with the ground-truth future
//! inserted as one more sample, and the features the energies are linear
//! in, computed once: per sample the unary features, per kept edge and
//! sample pair the interaction features.

use crate::table::{self, CLASSES, PAIR, UNARY, UNARY_SHARED};
use glam::Vec2;
use rp_planner::details::energy::{self, MapScratch, NodeBounds, PairGeom};
use rp_planner::details::interaction::{pair_features, SamplePair};
use rp_planner::details::sampler::{self, Samples};
use rp_planner::Engine;
use rp_proto::record::RecordFrame;
use rp_proto::PoseSpec;

/// Interaction feature slots per sample pair.
pub const NP: usize = PAIR.len();

/// Features of one scene with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Samples per node, the ground truth included.
    pub k: usize,
    /// Index of the ground-truth sample in every node (`None`: not inserted).
    pub gt: Option<usize>,
    /// Nodes (ego = 0).
    pub nodes: usize,
    /// Class group of each node ([`table::class_group`]).
    pub group: Vec<usize>,
    /// Unary feature slots, `(n·k + a)·unary_slots() + f`.
    pub ux: Vec<f32>,
    /// Per node and sample, the part of the unary energy that no learned
    /// weight scales (the ego's hard terms at the planning γ when the
    /// weights set one; empty when there is none).
    pub uconst: Vec<f32>,
    /// Kept edges (i < j).
    pub edges: Vec<(usize, usize)>,
    /// Per edge, the start of its entries in `pidx` (len edges + 1).
    pub pstart: Vec<usize>,
    /// Sample pair `a·k + b` of each non-zero entry.
    pub pidx: Vec<u32>,
    /// Its [`NP`] interaction features.
    pub pval: Vec<[f32; NP]>,
    /// Per node, the `ignore_k` samples nearest the ground truth (other
    /// than it), `n·ignore_k + r`.
    pub ignore: Vec<u16>,
    /// Ignore-set size.
    pub ignore_k: usize,
    /// Per node, the sample (other than the ground truth) nearest to it.
    pub nearest: Vec<u16>,
    /// Per node and sample: mean displacement from the ground truth, m.
    pub ade: Vec<f32>,
    /// Per node and sample: final displacement, m.
    pub fde: Vec<f32>,
    /// Per node and sample: mean speed over the horizon, m/s (the
    /// ground truth's included).
    pub mean_speed: Vec<f32>,
}

impl Problem {
    /// The same scene without the ground-truth sample (the K samples the
    /// planner sees), for top-k displacement metrics.
    pub fn without_gt(&self) -> Problem {
        let Some(g) = self.gt else {
            return self.clone();
        };
        let (k, k2, s) = (self.k, self.k - 1, table::unary_slots());
        let keep = |a: usize| a != g;
        let map = |a: usize| if a > g { a - 1 } else { a };
        let mut ux = Vec::with_capacity(self.nodes * k2 * s);
        let (mut ade, mut fde) = (Vec::new(), Vec::new());
        let mut mean_speed = Vec::new();
        let mut uconst = Vec::new();
        for n in 0..self.nodes {
            for a in (0..k).filter(|&a| keep(a)) {
                ux.extend_from_slice(&self.ux[(n * k + a) * s..(n * k + a + 1) * s]);
                if !self.uconst.is_empty() {
                    uconst.push(self.uconst[n * k + a]);
                }
                ade.push(self.ade[n * k + a]);
                fde.push(self.fde[n * k + a]);
                mean_speed.push(self.mean_speed[n * k + a]);
            }
        }
        let (mut pstart, mut pidx, mut pval) = (vec![0], Vec::new(), Vec::new());
        for e in 0..self.edges.len() {
            for q in self.pstart[e]..self.pstart[e + 1] {
                let (a, b) = (self.pidx[q] as usize / k, self.pidx[q] as usize % k);
                if keep(a) && keep(b) {
                    pidx.push((map(a) * k2 + map(b)) as u32);
                    pval.push(self.pval[q]);
                }
            }
            pstart.push(pidx.len());
        }
        Problem {
            k: k2,
            gt: None,
            nodes: self.nodes,
            group: self.group.clone(),
            ux,
            uconst,
            edges: self.edges.clone(),
            pstart,
            pidx,
            pval,
            ignore: self
                .ignore
                .iter()
                .map(|&a| map(a as usize) as u16)
                .collect(),
            ignore_k: self.ignore_k,
            nearest: self
                .nearest
                .iter()
                .map(|&a| map(a as usize) as u16)
                .collect(),
            ade,
            fde,
            mean_speed,
        }
    }

    /// Unary energies for θ into `u` (nodes·k).
    pub fn unary_energies(&self, theta: &[f64], u: &mut Vec<f64>) {
        let s = table::unary_slots();
        let shared: Vec<usize> = UNARY_SHARED
            .iter()
            .map(|(n, _)| table::pair_index_of(n))
            .collect();
        u.clear();
        for n in 0..self.nodes {
            let c = self.group[n];
            for a in 0..self.k {
                let x = &self.ux[(n * self.k + a) * s..(n * self.k + a + 1) * s];
                let mut e = 0.0;
                for f in 0..UNARY.len() {
                    e += theta[table::unary_index(c, f)] * x[f] as f64;
                }
                for (j, &p) in shared.iter().enumerate() {
                    e += theta[p] * x[UNARY.len() + j] as f64;
                }
                if let Some(&c) = self.uconst.get(n * self.k + a) {
                    e += c as f64;
                }
                u.push(e);
            }
        }
    }

    /// Dense interaction energies of every edge for θ into `en` (edges·k²).
    pub fn pair_energies(&self, theta: &[f64], en: &mut Vec<f64>) {
        let kk = self.k * self.k;
        en.clear();
        en.resize(self.edges.len() * kk, 0.0);
        let w: Vec<f64> = (0..NP).map(|p| theta[table::pair_index(p)]).collect();
        for e in 0..self.edges.len() {
            for q in self.pstart[e]..self.pstart[e + 1] {
                let x = &self.pval[q];
                let mut v = 0.0;
                for p in 0..NP {
                    v += w[p] * x[p] as f64;
                }
                en[e * kk + self.pidx[q] as usize] = v;
            }
        }
    }

    /// Accumulates `dθ` from energy gradients `du` (nodes·k) and `de`
    /// (edges·k²), the energies being linear in θ.
    pub fn chain(&self, du: &[f64], de: &[f64], dtheta: &mut [f64]) {
        let s = table::unary_slots();
        let shared: Vec<usize> = UNARY_SHARED
            .iter()
            .map(|(n, _)| table::pair_index_of(n))
            .collect();
        for n in 0..self.nodes {
            let c = self.group[n];
            for a in 0..self.k {
                let g = du[n * self.k + a];
                if g == 0.0 {
                    continue;
                }
                let x = &self.ux[(n * self.k + a) * s..(n * self.k + a + 1) * s];
                for f in 0..UNARY.len() {
                    dtheta[table::unary_index(c, f)] += g * x[f] as f64;
                }
                for (j, &p) in shared.iter().enumerate() {
                    dtheta[p] += g * x[UNARY.len() + j] as f64;
                }
            }
        }
        let kk = self.k * self.k;
        for e in 0..self.edges.len() {
            for q in self.pstart[e]..self.pstart[e + 1] {
                let g = de[e * kk + self.pidx[q] as usize];
                for p in 0..NP {
                    dtheta[table::pair_index(p)] += g * self.pval[q][p] as f64;
                }
            }
        }
    }
}

/// Samples of one node with the ground truth appended as sample K.
fn with_truth(
    block: &[f32],
    (k, t): (usize, usize),
    init: &sampler::AgentInit,
    truth: &[(Vec2, f32, f32)],
    dt: f32,
    out: &mut Vec<f32>,
) {
    let k1 = k + 1;
    out.clear();
    out.resize(sampler::CHANNELS * k1 * t, 0.0);
    for ch in 0..sampler::CHANNELS {
        for step in 0..t {
            let src = &block[ch * k * t + step * k..ch * k * t + (step + 1) * k];
            out[ch * k1 * t + step * k1..ch * k1 * t + step * k1 + k].copy_from_slice(src);
        }
    }
    let (mut v_prev, mut h_prev) = (init.speed.max(0.0), init.heading);
    for (step, &(p, h, v)) in truth.iter().enumerate().take(t) {
        // Unwrap the heading against the previous step.
        let mut h = h;
        while h - h_prev > std::f32::consts::PI {
            h -= std::f32::consts::TAU;
        }
        while h - h_prev < -std::f32::consts::PI {
            h += std::f32::consts::TAU;
        }
        let v = v.max(0.0);
        let ds = 0.5 * (v + v_prev) * dt;
        let curv = if ds > 1e-3 { (h - h_prev) / ds } else { 0.0 };
        let vals = [p.x, p.y, h.cos(), h.sin(), v, h, (v - v_prev) / dt, curv];
        for (ch, &x) in vals.iter().enumerate() {
            out[ch * k1 * t + step * k1 + k] = x;
        }
        v_prev = v;
        h_prev = h;
    }
}

/// Builds the problem of one recorded frame with `engine`'s parameters
/// (the scene's overrides applied: K, T, sampler seed). `None` when the
/// frame lacks a complete future of T steps for some agent; an error when
/// the scene does not validate.
pub fn build(
    engine: &mut Engine,
    frame: &RecordFrame,
    ignore_k: usize,
) -> Result<Option<Problem>, String> {
    let weights = engine.config().weights;
    let inputs = engine
        .scene_inputs(&frame.scene)
        .map_err(|r| format!("scene rejected: {r:?}"))?;
    let p = inputs.params;
    let (k, t) = (p.model.num_samples as usize, p.model.horizon as usize);
    if frame.min_future_len() < t || frame.futures.len() != frame.scene.actors.len() {
        return Ok(None);
    }
    let nodes = inputs.inits.len();
    let frame_tf = inputs.frame;
    let to_local = |ps: &[PoseSpec]| -> Vec<(Vec2, f32, f32)> {
        ps.iter()
            .take(t)
            .map(|q| {
                (
                    frame_tf.to_local(Vec2::new(q.x, q.y)),
                    q.heading - frame_tf.heading,
                    q.speed,
                )
            })
            .collect()
    };
    let mut truths = Vec::with_capacity(nodes);
    truths.push(to_local(&frame.ego_future));
    for (n, init) in inputs.inits.iter().enumerate().skip(1) {
        let f = frame
            .futures
            .iter()
            .find(|f| f.id == init.id)
            .ok_or_else(|| format!("no future for actor id {} (node {n})", init.id))?;
        truths.push(to_local(&f.poses));
    }
    let k1 = k + 1;
    let mut samples = Samples::with_capacity(1, k, t);
    samples.reshape(1, k, t);
    let mut blocks: Vec<Vec<f32>> = Vec::with_capacity(nodes);
    for (n, init) in inputs.inits.iter().enumerate() {
        // The planner's own samples: the paper's sampler and the
        // lane-following ones along the node's lane paths.
        sampler::engine_node_samples(init, n, &p, inputs.map, (k, t), samples.block_mut(0));
        let mut b = Vec::new();
        with_truth(
            samples.block_mut(0),
            (k, t),
            init,
            &truths[n],
            p.model.dt,
            &mut b,
        );
        blocks.push(b);
    }
    let view = |n: usize| Samples::view_of(&blocks[n], k1, t);
    // Unary features.
    let slots = table::unary_slots();
    let mut ux = vec![0.0f32; nodes * k1 * slots];
    let mut group = Vec::with_capacity(nodes);
    let mut scratch = MapScratch::with_capacity(
        rp_proto::MAX_LANES * rp_proto::MAX_LANE_POINTS,
        rp_proto::MAX_OBSTACLES,
        rp_proto::MAX_BOUNDARIES * rp_proto::MAX_BOUNDARY_POINTS,
    );
    // With a planning γ the ego's γ-charged terms cost it, not the model's γ.
    let plan_gamma = weights.interaction.plan_gamma;
    let mut uconst = if plan_gamma.is_some() {
        vec![0.0f32; nodes * k1]
    } else {
        Vec::new()
    };
    for (n, init) in inputs.inits.iter().enumerate() {
        let c = table::class_group(n, init.class);
        group.push(c);
        let class_weights = *(CLASSES[c].1)(&weights);
        energy::unary_node_features(
            &energy::UnaryInputs {
                samples: view(n),
                init,
                weights: &class_weights,
                map: inputs.map,
                params: &p,
                role: energy::NodeRole::of(inputs.map, n),
            },
            &mut scratch,
            |a, f| {
                let x = &mut ux[(n * k1 + a) * slots..(n * k1 + a + 1) * slots];
                for (s, u) in UNARY.iter().enumerate() {
                    x[s] = (u.feature)(f);
                }
                for (s, (_, feat)) in UNARY_SHARED.iter().enumerate() {
                    let v = feat(f, &class_weights);
                    match plan_gamma {
                        Some(gp) if n == 0 => uconst[a] += gp * v,
                        _ => x[UNARY.len() + s] = v,
                    }
                }
            },
        );
    }
    // Edges: the engine's candidate test, then every sample pair.
    let mut bounds: Vec<NodeBounds> = (0..nodes)
        .map(|_| NodeBounds::with_capacity(k1, t))
        .collect();
    for (n, b) in bounds.iter_mut().enumerate() {
        b.compute(&view(n));
    }
    let (mut edges, mut pstart, mut pidx, mut pval) = (Vec::new(), vec![0], Vec::new(), Vec::new());
    for i in 0..nodes {
        for j in i + 1..nodes {
            let g = PairGeom::new(&inputs.inits[i], &inputs.inits[j], p.model.d_safe);
            if !energy::may_interact(&bounds[i], &bounds[j], g.reach) {
                continue;
            }
            let pair = SamplePair {
                i: view(i),
                j: view(j),
                geom: g,
                d_safe: p.model.d_safe,
                dt: p.model.dt,
            };
            let start = pidx.len();
            for a in 0..k1 {
                for b in 0..k1 {
                    let f = pair_features(&pair, a, b);
                    if f.collision > 0.0 || f.safety > 0.0 {
                        let mut x = [0.0f32; NP];
                        for (s, e) in PAIR.iter().enumerate() {
                            x[s] = (e.feature)(&f, i == 0);
                        }
                        pidx.push((a * k1 + b) as u32);
                        pval.push(x);
                    }
                }
            }
            if pidx.len() > start {
                edges.push((i, j));
                pstart.push(pidx.len());
            }
        }
    }
    // Distances to the truth, ignore sets, nearest samples.
    let ignore_k = ignore_k.min(k.saturating_sub(1));
    let (mut ade, mut fde) = (vec![0.0f32; nodes * k1], vec![0.0f32; nodes * k1]);
    let mut mean_speed = vec![0.0f32; nodes * k1];
    let (mut ignore, mut nearest) = (Vec::with_capacity(nodes * ignore_k), Vec::new());
    for n in 0..nodes {
        let v = view(n);
        let mut d2 = vec![0.0f32; k1];
        for a in 0..k1 {
            let (mut s2, mut s1) = (0.0f32, 0.0f32);
            for step in 0..t {
                let (i, g) = (step * k1 + a, step * k1 + k);
                let d = (v.x[i] - v.x[g]).hypot(v.y[i] - v.y[g]);
                s2 += d * d;
                s1 += d;
                if step == t - 1 {
                    fde[n * k1 + a] = d;
                }
            }
            d2[a] = s2;
            ade[n * k1 + a] = s1 / t as f32;
            mean_speed[n * k1 + a] = (0..t).map(|step| v.v[step * k1 + a]).sum::<f32>() / t as f32;
        }
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &b| d2[a].total_cmp(&d2[b]).then(a.cmp(&b)));
        nearest.push(order[0] as u16);
        ignore.extend(order[..ignore_k].iter().map(|&a| a as u16));
    }
    Ok(Some(Problem {
        k: k1,
        gt: Some(k),
        nodes,
        group,
        ux,
        uconst,
        edges,
        pstart,
        pidx,
        pval,
        ignore,
        ignore_k,
        nearest,
        ade,
        fde,
        mean_speed,
    }))
}
