//! Stages 1 and 2 of a plan: samples, unaries and ego–actor energies;
//! actor–actor energies, LBP and the objectives.

use super::costs::{WorkCounts, ESTIMATE_SAFETY};
use super::deadline::{nodes_per_poll, now_ns, Guard, SAMPLES_PER_CHECK};
use super::graph::{
    add_interaction_features, build_graph, compute_pairs, fill_plan_energy, plan_params,
    prune_samples,
};
use super::output::cost_of;
use super::scene::legal_reach;
use super::workspace::{Answer, Workspace, MAP_SCRATCH};
use super::Engine;
use crate::energy::{self, NodeBounds, PairGeom};
use crate::lbp::{self, LbpProblem, LbpResult};
use crate::objective::{self};
use crate::params::{LbpSchedule, LbpStop};
use crate::pool::{chunks_mut, items_mut};
use crate::sampler::{self};
use crate::stack::Origin;
use rp_proto::*;

/// Ego candidates per task of the objective's sums over the ego edges.
const OBJECTIVE_ROWS: usize = 16;

/// The LBP inputs of a workspace (field borrows, so the messages stay
/// mutable next to it).
macro_rules! lbp_problem {
    ($ws:expr, $k:expr) => {
        LbpProblem {
            k: $k,
            graph: &$ws.graph,
            unary: &$ws.unary,
            factors: &$ws.factors,
        }
    };
}

/// The settled stop's test after an objective check ([`LbpStop::Settled`]):
/// true when a previous check exists (`checked`) and chose the same plan,
/// and every other candidate's cost gap to the chosen one moved since by
/// less than `nats` or less than its gap / `ratio` (vetoed candidates,
/// which cannot overtake a chosen one that is not, are left out); then
/// stores this check's costs for the next one.
pub(super) fn settle_check(
    ws: &mut Workspace,
    chosen: usize,
    checked: bool,
    nats: f32,
    ratio: f32,
) -> bool {
    let total = &ws.terms.total;
    let vetoed = |a: usize| ws.terms.vetoed.get(a).copied().unwrap_or(false);
    let prev = &mut ws.settle_prev;
    let mut settled = checked && chosen == ws.settle_chosen && prev.len() == total.len();
    if settled {
        let (c_now, c_prev) = (total[chosen], prev[chosen]);
        let free = !vetoed(chosen);
        settled = total
            .iter()
            .zip(prev.iter())
            .enumerate()
            .all(|(a, (&now, &before))| {
                let gap = now - c_now;
                let moved = (gap - (before - c_prev)).abs();
                (free && vetoed(a)) || moved < nats.max(gap / ratio)
            });
    }
    prev.clear();
    prev.extend_from_slice(total);
    ws.settle_chosen = chosen;
    settled
}

impl Engine {
    /// Sampling, unaries, goal and ego–actor energies.
    #[inline(never)] // a frame of its own for instruction counts per stage
    /// Returns false when the guard cut it (the stage is then incomplete
    /// and must not be used). Each phase is measured into its own model.
    pub(super) fn stage1(
        &mut self,
        out: &mut PlanResponse,
        counts: &WorkCounts,
        g: &Guard<'_>,
    ) -> bool {
        let costs = &mut self.costs;
        let ws = &mut self.ws;
        let p = ws.params;
        let (k, t, nodes) = (
            p.model.num_samples as usize,
            p.model.horizon as usize,
            ws.nodes,
        );
        let weights = &self.config.weights;
        let a0 = now_ns();
        ws.samples.reshape(nodes, k, t);
        ws.origin.clear();
        ws.origin.resize(nodes * k, Origin::default());
        {
            let inits = &ws.inits;
            let map = &ws.map;
            let stack = &ws.stack;
            let n_lane = sampler::lane_follow_count(&p, k);
            let bounds = &mut ws.bounds[..nodes];
            type Chunk<'c> = (&'c mut [f32], (&'c mut NodeBounds, &'c mut [Origin]));
            let gr = &g.clock;
            let fill = |(n, (block, (b, origin))): (usize, Chunk<'_>)| {
                if !gr.fits(0.0) {
                    return;
                }
                sampler::engine_node_samples(&inits[n], n, &p, map, (k, t), block);
                if n > 0 {
                    let out = crate::stack::NodeBlock {
                        k,
                        t,
                        dt: p.model.dt,
                        block,
                        origin,
                    };
                    crate::stack::fill(&inits[n], stack.of(n), n_lane, out);
                }
                let view = sampler::Samples::view_of(block, k, t);
                b.compute(&view);
            };
            let bl = ws.samples.block_len();
            let data = ws.samples.data_mut();
            let origin = &mut ws.origin[..];
            let pieces = (
                chunks_mut(data, bl),
                (items_mut(bounds), chunks_mut(origin, k)),
            );
            self.pool.for_each_piece(pieces, |n, x| fill((n, x)));
        }
        let a1 = now_ns();
        out.stage_ns[timing::SAMPLE] = a1 - a0;
        if g.is_cut() {
            return false;
        }
        costs
            .sample_per_unit
            .observe((a1 - a0) as f64 / counts.units(), a1);
        let node_est = costs.unary_ns(counts, 1, a1);
        if !g.poll(node_est) {
            return false;
        }
        ws.unary.clear();
        ws.unary.resize(nodes * k, 0.0);
        {
            let samples = &ws.samples;
            let inits = &ws.inits;
            let map = &ws.map;
            // The ego's hard terms cost the planning γ.
            let pp = plan_params(&p, weights);
            // The ego first: its pass also flags the candidates that touch
            // a boundary (the road veto's).
            let (u0, rest) = ws.unary.split_at_mut(k);
            ws.ego_off_road.clear();
            ws.ego_off_road.resize(k, false);
            MAP_SCRATCH.with(|s| {
                let ms = &mut *s.borrow_mut();
                energy::unary_node(
                    &energy::UnaryInputs {
                        samples: samples.node(0),
                        init: &inits[0],
                        weights: &weights.ego,
                        map,
                        params: &pp,
                        role: energy::NodeRole::of(map, 0),
                    },
                    ms,
                    u0,
                    Some(&mut ws.ego_off_road),
                );
            });
            // The veto: off the road (with the road veto) or breaking a
            // safety rule against the rule planner's forecasts; in batches
            // of ego samples, each with a clock check.
            let road_veto = p.map.road_veto && weights.ego.offroad > 0.0;
            let ego = samples.node(0);
            let fc = ws.rule.forecast_set();
            ws.ego_unsafe.clear();
            ws.ego_unsafe.resize(k, 0);
            ws.ego_vetoed.clear();
            ws.ego_vetoed.resize(k, false);
            let (safety, off_road, gr) = (&ws.safety, &ws.ego_off_road, &g.clock);
            type Checks<'c> = (usize, (&'c mut [u32], &'c mut [bool]));
            let check = |(ci, (masks, vetoed)): Checks<'_>| {
                if !gr.fits(0.0) {
                    return;
                }
                for (o, (m, v)) in masks.iter_mut().zip(vetoed).enumerate() {
                    let a = ci * SAMPLES_PER_CHECK + o;
                    *m = safety.check(map, &ego, a, &fc, off_road[a]).mask;
                    let rules = *m & !crate::safety::bit(safety_rule::BOUNDARY);
                    *v = (p.safety.veto && rules != 0) || (road_veto && off_road[a]);
                }
            };
            let (masks, vetoed) = (&mut ws.ego_unsafe[..], &mut ws.ego_vetoed[..]);
            let pieces = (
                chunks_mut(masks, SAMPLES_PER_CHECK),
                chunks_mut(vetoed, SAMPLES_PER_CHECK),
            );
            self.pool.for_each_piece(pieces, |ci, x| check((ci, x)));
            if g.is_cut() {
                return false;
            }
            let origin = &ws.origin;
            let gr = &g.clock;
            let fill = |(n, u): (usize, &mut [f32])| {
                if !gr.fits(node_est) {
                    return;
                }
                let n = n + 1;
                let w = weights.for_class(Some(inits[n].class));
                let own = &origin[n * k..(n + 1) * k];
                let node = energy::UnaryInputs {
                    samples: samples.node(n),
                    init: &inits[n],
                    weights: w,
                    map,
                    params: &p,
                    role: energy::NodeRole::of(map, n),
                };
                MAP_SCRATCH.with(|s| {
                    let ms = &mut *s.borrow_mut();
                    if own.iter().all(|o| o.mode == 0) {
                        energy::unary_node(&node, ms, u, None);
                    } else {
                        let mut motion = [0.0f32; MAX_SAMPLES];
                        energy::unary_node_features(&node, ms, |a, f| {
                            u[a] = f.energy(w, p.model.gamma);
                            motion[a] = f.motion_energy(w);
                        });
                        crate::stack::weigh(
                            u,
                            &motion[..k],
                            own,
                            weights.w_pred,
                            p.model.stack_own_share,
                        );
                    }
                });
            };
            // In batches of nodes, with a preemption poll between them.
            let workers = self.pool.threads();
            let mean_node = costs.unary_ns(counts, nodes, a1) / nodes as f64;
            let per = nodes_per_poll(mean_node) * workers;
            for (bi, batch) in rest.chunks_mut(per * k).enumerate() {
                if bi > 0 && !g.poll(node_est) {
                    return false;
                }
                self.pool
                    .for_each_piece(chunks_mut(batch, k), |n, u| fill((bi * per + n, u)));
                if g.is_cut() {
                    return false;
                }
            }
        }
        prune_samples(ws);
        ws.goal.clear();
        ws.goal.resize(k, 0.0);
        let cap = legal_reach(&ws.map, &ws.inits[0], &p);
        energy::goal_energy(&ws.samples.node(0), &ws.map, cap, &mut ws.goal);
        let a2 = now_ns();
        out.stage_ns[timing::UNARY] = a2 - a1;
        costs
            .unary
            .observe((a2 - a1) as f64, &counts.unary(nodes), a2);
        // Ego–actor candidate pairs.
        ws.cands.clear();
        for j in 1..nodes {
            let g = PairGeom::new(&ws.inits[0], &ws.inits[j], p.model.d_safe);
            if energy::may_interact(&ws.bounds[0], &ws.bounds[j], g.reach) {
                ws.cands.push((0, j, false));
            }
        }
        let n_ego = ws.cands.len();
        let pair_est = costs.pair_per_unit.at(a2) * (k * k) as f64;
        if !g.poll(pair_est) {
            return false;
        }
        // The objective charges contacts at the planning γ: the ego edges'
        // pass then also writes where the samples collide.
        ws.plan_energy_on = plan_params(&p, weights).model.gamma != p.model.gamma;
        let Some(n_ego) = compute_pairs(ws, self.pool.parallel(), 0, n_ego, g, pair_est) else {
            return false;
        };
        add_interaction_features(ws, &self.config.weights, self.pool.parallel(), 0, n_ego);
        let a3 = now_ns();
        out.stage_ns[timing::EGO_EDGES] = a3 - a2;
        if n_ego > 0 {
            costs
                .pair_per_unit
                .observe((a3 - a2) as f64 / (n_ego * k * k) as f64, a3);
        }
        true
    }

    /// Actor–actor candidate pairs and energies; builds the kept graph.
    #[inline(never)] // a frame of its own for instruction counts per stage
    /// Returns false when the guard cut it (stage 2 is then abandoned).
    pub(super) fn actor_edges(&mut self, g: &Guard<'_>) -> bool {
        let pair_est = self.costs.pair_per_unit.at(now_ns())
            * (self.ws.params.model.num_samples as f64).powi(2);
        let ws = &mut self.ws;
        let p = ws.params;
        let nodes = ws.nodes;
        let start = ws.cands.len();
        for i in 1..nodes {
            for j in i + 1..nodes {
                let g = PairGeom::new(&ws.inits[i], &ws.inits[j], p.model.d_safe);
                if energy::may_interact(&ws.bounds[i], &ws.bounds[j], g.reach) {
                    ws.cands.push((i, j, false));
                }
            }
        }
        let end = ws.cands.len();
        let Some(end) = compute_pairs(ws, self.pool.parallel(), start, end, g, pair_est) else {
            return false;
        };
        add_interaction_features(ws, &self.config.weights, self.pool.parallel(), start, end);
        // Compaction moves up to every matrix: not started unless it fits.
        let units = (end
            * ws.params.model.num_samples as usize
            * ws.params.model.num_samples as usize) as f64;
        if !g.poll(self.costs.graph_per_unit.at(now_ns()) * units) {
            return false;
        }
        build_graph(ws, true);
        true
    }

    /// Stage-1 answer: non-reactive with marginals softmax(−U_i).
    #[inline(never)] // a frame of its own for instruction counts per stage
    pub(super) fn objective_stage1(&mut self) -> Answer {
        let ws = &mut self.ws;
        build_graph(ws, false);
        let p = ws.params;
        let k = p.model.num_samples as usize;
        ws.beliefs.clear();
        ws.beliefs.resize(ws.nodes * k, 0.0);
        for n in 0..ws.nodes {
            let (u, b) = (
                &ws.unary[n * k..(n + 1) * k],
                &mut ws.beliefs[n * k..(n + 1) * k],
            );
            let neg: &mut [f32] = &mut ws.tmp[..k];
            for (x, &v) in neg.iter_mut().zip(u) {
                *x = -v;
            }
            crate::math::softmax_into(neg, b);
        }
        ws.terms
            .reset(&ws.unary[..k], &ws.goal, p.objective.w_goal, &ws.ego_vetoed);
        let planned = fill_plan_energy(ws, &self.config.weights, true);
        for e in 0..ws.n_ego_edges {
            let j = ws.graph.edges[e].j;
            let costs = if planned { &ws.plan_energy } else { &ws.energy };
            ws.terms.add_nonreactive(
                &ws.beliefs[j * k..(j + 1) * k],
                &costs[e * k * k..(e + 1) * k * k],
                p.objective.lambda_b,
            );
        }
        let chosen = ws.terms.finish();
        // Predictions: own-energy marginals.
        ws.pred.clear();
        ws.pred.extend_from_slice(&ws.beliefs);
        Answer {
            stage: 1,
            chosen,
            cost: cost_of(&ws.terms, chosen),
            lbp: LbpResult::default(),
            rule_proposal: false,
        }
    }

    #[inline(never)] // a frame of its own for instruction counts per stage
    pub(super) fn run_lbp(&mut self, g: &Guard<'_>) -> (LbpResult, Option<Answer>) {
        // Factors and messages: one pass over every kept matrix, started
        // only if it fits (else no iteration: the stage-1 answer stands).
        let k = self.ws.params.model.num_samples as usize;
        let units = (self.ws.graph.edges.len() * k * k) as f64;
        let s0 = now_ns();
        if !g.poll(self.costs.graph_per_unit.at(s0) * units + self.costs.finish_ns.at(s0)) {
            let cut = LbpResult {
                iterations: 0,
                residual: f32::INFINITY,
                stop_reason: rp_proto::stop_reason::DEADLINE,
            };
            return (cut, None);
        }
        self.lbp_setup();
        if units > 0.0 {
            let s1 = now_ns();
            self.costs
                .graph_per_unit
                .observe((s1 - s0) as f64 / units, s1);
        }
        if self.ws.graph.is_forest {
            let ws = &mut self.ws;
            let pb = lbp_problem!(ws, ws.params.model.num_samples as usize);
            let res = lbp::run_forest(&pb, &mut ws.logm, &mut ws.msg_scratch[0], &mut ws.tmp);
            self.lbp_outputs();
            return (res, None);
        }
        let p = self.ws.params;
        let (k, n_msgs) = (p.model.num_samples as usize, 2 * self.ws.graph.edges.len());
        let mut res = LbpResult {
            iterations: 0,
            residual: f32::INFINITY,
            stop_reason: rp_proto::stop_reason::CAP,
        };
        let settle = p.lbp.stop == LbpStop::Settled;
        let mut checked = false;
        let mut settled = None;
        let est_iter = (n_msgs * k * k) as f64 * 0.5;
        let mut last_iter = est_iter;
        for _ in 0..p.lbp.max_iters {
            let finish = self.costs.finish_ns.at(now_ns());
            let now = now_ns() as f64;
            if !g.poll(last_iter + finish) {
                res.stop_reason = rp_proto::stop_reason::DEADLINE;
                break;
            }
            let r = self.lbp_iteration();
            let after = now_ns() as f64;
            last_iter = after - now;
            res.iterations += 1;
            res.residual = r;
            if r < p.lbp.tolerance {
                res.stop_reason = rp_proto::stop_reason::CONVERGED;
                break;
            }
            let n = res.iterations;
            let due = settle
                && n >= p.lbp.settle_first
                && (n - p.lbp.settle_first).is_multiple_of(p.lbp.settle_every)
                && n < p.lbp.max_iters;
            // A check costs about one finish (marginals and objective):
            // only when another one and a sweep still fit.
            if due && after + ESTIMATE_SAFETY * (last_iter + 2.0 * finish) <= g.stop_ns() as f64 {
                self.lbp_outputs();
                let a = self.objective_stage2();
                if settle_check(
                    &mut self.ws,
                    a.chosen,
                    checked,
                    p.lbp.settle_nats,
                    p.lbp.settle_ratio,
                ) {
                    res.stop_reason = rp_proto::stop_reason::SETTLED;
                    settled = Some(a);
                    break;
                }
                checked = true;
            }
        }
        if settled.is_none() {
            self.lbp_outputs();
        }
        (res, settled)
    }

    /// Factors and initial messages of the kept graph.
    pub(super) fn lbp_setup(&mut self) {
        let ws = &mut self.ws;
        let p = ws.params;
        let k = p.model.num_samples as usize;
        let n_edges = ws.graph.edges.len();
        let n_msgs = 2 * n_edges;
        // Factors ψ = exp(−(E − min E)) as their non-trivial blocks.
        ws.factors
            .build(&ws.energy, n_edges, k, self.pool.parallel());
        // Grow only: the messages are initialised below, and the second
        // buffer is written before it is read (the sweep's start values,
        // flooding's next messages).
        for v in [&mut ws.logm, &mut ws.logm_next] {
            if v.len() < n_msgs * k {
                v.resize(n_msgs * k, 0.0);
            }
        }
        lbp::init_messages(k, n_msgs, &mut ws.logm);
        ws.lazy.reset(ws.nodes, n_msgs);
    }

    /// One loopy iteration of the configured schedule; its residual.
    pub(super) fn lbp_iteration(&mut self) -> f32 {
        let ws = &mut self.ws;
        let p = ws.params;
        let pb = lbp_problem!(ws, p.model.num_samples as usize);
        match p.lbp.schedule {
            LbpSchedule::Sweep => lbp::sweep_iteration(
                &pb,
                (&mut ws.logm, &mut ws.logm_next),
                lbp::SweepDamping {
                    alpha: p.lbp.damping,
                    alpha_steady: p.lbp.damping_steady,
                    still: p.lbp.tolerance,
                },
                &mut ws.lazy,
                self.pool.parallel(),
                &mut ws.msg_scratch,
            ),
            LbpSchedule::Flood => {
                let r = lbp::flood_iteration(
                    &pb,
                    &ws.logm,
                    &mut ws.logm_next,
                    p.lbp.damping,
                    self.pool.parallel(),
                    &mut ws.msg_scratch,
                );
                std::mem::swap(&mut ws.logm, &mut ws.logm_next);
                r
            }
        }
    }

    /// Beliefs and the ego-conditioned marginals from the current messages.
    pub(super) fn lbp_outputs(&mut self) {
        let ws = &mut self.ws;
        let k = ws.params.model.num_samples as usize;
        let pb = lbp_problem!(ws, k);
        ws.beliefs.clear();
        ws.beliefs.resize(ws.nodes * k, 0.0);
        lbp::beliefs(&pb, &ws.logm, &mut ws.tmp, &mut ws.beliefs);
        // Ego-conditioned marginals for every ego edge.
        // Independent per ego edge: split over the workers in contiguous
        // chunks (identical results for any thread count).
        let kk = k * k;
        let n_ego = ws.n_ego_edges;
        // Grow only: `conditional` writes every entry of its edge's slots.
        if ws.cond.len() < n_ego * kk {
            ws.cond.resize(n_ego * kk, 0.0);
        }
        if ws.cavity.len() < n_ego * k {
            ws.cavity.resize(n_ego * k, 0.0);
        }
        let (cond, cavity) = (&mut ws.cond[..n_ego * kk], &mut ws.cavity[..n_ego * k]);
        let logm = &ws.logm;
        let energy = &ws.energy[..n_ego * kk];
        let per = n_ego.div_ceil(ws.cond_lq.len() / MAX_SAMPLES).max(1);
        type Chunk<'c> = (usize, ((&'c mut [f32], &'c mut [f32]), &'c mut [f32]));
        let chunk = |(ci, ((out, cav), lq)): Chunk<'_>| {
            for (o, (out, cav)) in out.chunks_mut(kk).zip(cav.chunks_mut(k)).enumerate() {
                let e = ci * per + o;
                let en = &energy[e * kk..(e + 1) * kk];
                lbp::conditional(&pb, logm, e, en, lq, (out, cav));
            }
        };
        let pieces = (
            (chunks_mut(cond, per * kk), chunks_mut(cavity, per * k)),
            chunks_mut(&mut ws.cond_lq, MAX_SAMPLES),
        );
        self.pool.for_each_piece(pieces, |ci, x| chunk((ci, x)));
    }

    #[inline(never)] // a frame of its own for instruction counts per stage
    pub(super) fn objective_stage2(&mut self) -> Answer {
        let ws = &mut self.ws;
        let p = ws.params;
        let k = p.model.num_samples as usize;
        let t = p.model.horizon as usize;
        ws.terms
            .reset(&ws.unary[..k], &ws.goal, p.objective.w_goal, &ws.ego_vetoed);
        let kc = (p.objective.k_cond as usize).clamp(1, k);
        if p.mode == mode::INTERPOLATED {
            ws.sets.clear();
            ws.sets.resize(k * kc, 0);
            ws.set_w.clear();
            ws.set_w.resize(k * kc, 0.0);
            let ego = ws.samples.node(0);
            objective::conditioning_sets(
                (ego.x, ego.y),
                (k, t),
                kc,
                &mut ws.set_scratch,
                &mut ws.sets,
            );
            ws.log_b0.clear();
            ws.log_b0.extend(
                ws.beliefs[..k]
                    .iter()
                    .map(|&b| crate::math::fast_ln(b.max(1e-37))),
            );
            objective::set_weights(&ws.log_b0, &ws.sets, k, kc, &mut ws.set_w);
        }
        ws.doubted.clear();
        ws.speedup_slack.clear();
        if p.objective.yield_speedup_mps > 0.0 && p.mode == mode::REACTIVE {
            for e in 0..ws.n_ego_edges {
                let actor = ws.samples.node(ws.graph.edges[e].j);
                let cav = &ws.cavity[e * k..(e + 1) * k];
                ws.speedup_slack.push(p.objective.yield_speedup_mps);
                objective::speedup_doubt(
                    &actor,
                    cav,
                    p.objective.yield_speedup_mps,
                    &mut ws.doubted,
                );
            }
        }
        let planned = fill_plan_energy(ws, &self.config.weights, false);
        ws.cavity_share.clear();
        if (p.objective.yield_doubt_cross > 0.0
            || p.objective.priority_cavity
            || !ws.online.is_empty())
            && p.mode == mode::REACTIVE
        {
            for e in 0..ws.n_ego_edges {
                let j = ws.graph.edges[e].j;
                let crossing = objective::crosses_ego(ws.inits[0].heading, ws.inits[j].heading);
                let cross = if crossing {
                    p.objective.yield_doubt_cross
                } else {
                    0.0
                };
                let priority = p.objective.priority_cavity && ws.safety.has_priority_over_ego(j);
                // What the actor has shown of responding to the ego.
                let unshown = ws.online.get(j).map_or(0.0, |o| o.cavity_share());
                ws.cavity_share
                    .push(if priority { 1.0 } else { cross.max(unshown) });
            }
        }
        // Every edge's terms, in rows of candidates split between threads.
        let costs = if planned { &ws.plan_energy } else { &ws.energy };
        let (edges, cond, unary, beliefs) = (&ws.graph.edges, &ws.cond, &ws.unary, &ws.beliefs);
        let (cavity, doubted, share) = (&ws.cavity, &ws.doubted, &ws.cavity_share);
        let (sets, set_w) = (&ws.sets, &ws.set_w);
        let n_ego = ws.n_ego_edges;
        let weights = (p.objective.lambda_b, p.objective.lambda_c);
        let add_rows = |(ci, (interaction, actor)): (usize, (&mut [f32], &mut [f32]))| {
            let mut rows = objective::TermRows {
                first: ci * OBJECTIVE_ROWS,
                interaction,
                actor,
            };
            for e in 0..n_ego {
                let j = edges[e].j;
                let en = &costs[e * k * k..(e + 1) * k * k];
                let edge = objective::EgoEdge {
                    cond: &cond[e * k * k..(e + 1) * k * k],
                    energy: en,
                    unary_i: &unary[j * k..(j + 1) * k],
                };
                let belief = &beliefs[j * k..(j + 1) * k];
                let cav = || &cavity[e * k..(e + 1) * k];
                match p.mode {
                    mode::NONREACTIVE => rows.add_nonreactive(belief, en, weights.0),
                    mode::INTERPOLATED => rows.add_interpolated(&edge, (sets, set_w), kc, weights),
                    _ => rows.add_reactive(
                        &edge,
                        belief,
                        objective::ResponseDoubts {
                            yield_doubt: p.objective.yield_doubt,
                            speedup: (!doubted.is_empty())
                                .then(|| (&doubted[e * k..(e + 1) * k], cav())),
                            cavity: (!share.is_empty()).then(|| objective::CavityDoubt {
                                cavity: cav(),
                                share: share.get(e).copied().unwrap_or(0.0),
                            }),
                        },
                        weights,
                    ),
                }
            }
        };
        let terms = &mut ws.terms;
        let pieces = (
            chunks_mut(&mut terms.interaction, OBJECTIVE_ROWS),
            chunks_mut(&mut terms.actor, OBJECTIVE_ROWS),
        );
        self.pool.for_each_piece(pieces, |ci, x| add_rows((ci, x)));
        let chosen = ws.terms.finish();
        // Predictions under the chosen plan.
        ws.pred.clear();
        ws.pred.extend_from_slice(&ws.beliefs);
        if p.mode != mode::NONREACTIVE {
            for e in 0..ws.n_ego_edges {
                let j = ws.graph.edges[e].j;
                let dst = &mut ws.pred[j * k..(j + 1) * k];
                let cond = &ws.cond[e * k * k..(e + 1) * k * k];
                if p.mode == mode::INTERPOLATED {
                    dst.fill(0.0);
                    for s in 0..kc {
                        let ap = ws.sets[chosen * kc + s] as usize;
                        let w = ws.set_w[chosen * kc + s];
                        for (d, &c) in dst.iter_mut().zip(&cond[ap * k..(ap + 1) * k]) {
                            *d += w * c;
                        }
                    }
                } else {
                    dst.copy_from_slice(&cond[chosen * k..(chosen + 1) * k]);
                }
            }
        }
        Answer {
            stage: 2,
            chosen,
            cost: cost_of(&ws.terms, chosen),
            lbp: LbpResult::default(),
            rule_proposal: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand values: same plan, every gap moved by less than 0.05 nats or a
    /// quarter of itself → settled; a small gap that moved by 0.3 nats, a
    /// changed plan or no previous check → not.
    #[test]
    fn settle_check_compares_gap_movements() {
        let mut ws = Workspace::new(1);
        let mut check = |total: &[f32], chosen: usize, checked: bool| {
            ws.terms.total.clear();
            ws.terms.total.extend_from_slice(total);
            settle_check(&mut ws, chosen, checked, 0.05, 4.0)
        };
        // Gaps 0 / 1 / 100.
        assert!(!check(&[10.0, 11.0, 110.0], 0, false));
        // Gaps 0 / 1.04 / 81: moved 0.04 (< 0.05) and 19 (< 81 / 4).
        assert!(check(&[10.5, 11.54, 91.5], 0, true));
        // Gap 1.04 → 1.54: 0.5 ≥ max(0.05, 1.54 / 4).
        assert!(!check(&[10.5, 12.04, 91.5], 0, true));
        // Common shift of every cost: gaps unchanged.
        assert!(check(&[13.0, 14.54, 94.0], 0, true));
        // A gap moving 81 → 108, by exactly a quarter of itself: not settled.
        assert!(!check(&[13.0, 14.54, 121.0], 0, true));
        // Another plan chosen.
        assert!(!check(&[14.6, 14.54, 121.0], 1, true));
    }
}
