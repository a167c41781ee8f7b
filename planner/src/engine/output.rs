//! Writing the answer: the chosen plan, its costs and the predictions
//! into the response; the fallback and rejection answers.

use super::workspace::{Answer, Workspace};
use crate::objective::ObjectiveTerms;
use crate::params::ModelParams;
use crate::sampler::{self};
use glam::Vec2;
use rp_proto::*;

pub(super) fn cost_of(terms: &ObjectiveTerms, a: usize) -> CostBreakdown {
    CostBreakdown {
        unary: terms.unary[a],
        goal: terms.goal[a],
        interaction: terms.interaction[a],
        actor: terms.actor[a],
        total: terms.total[a],
        ..CostBreakdown::default()
    }
}

/// Writes a rejection into a response.
pub fn write_rejection(out: &mut PlanResponse, r: &Rejection) {
    out.status = status::REJECTED;
    out.reject_reason = r.reason;
    out.reject_field = r.field;
    out.reject_index = r.index;
}

/// Writes the chosen answer (plan waypoints in the world frame, checks,
/// predictions) into the response.
#[inline(never)] // a frame of its own for instruction counts per stage
pub(super) fn write_answer(ws: &Workspace, ans: &Answer, out: &mut PlanResponse) {
    let p = &ws.params;
    let t = p.model.horizon as usize;
    let (ego, k) = if ans.rule_proposal {
        let v = ws.rule.proposals_view();
        (v, v.k)
    } else {
        (ws.samples.node(0), p.model.num_samples as usize)
    };
    let mut chosen = ans.chosen.min(k - 1);
    if !plan_ok(&ego, chosen, p) {
        chosen = 2.min(k - 1);
    }
    out.status = status::OK;
    out.stage = ans.stage;
    out.chosen_index = chosen as u16;
    out.cost = ans.cost;
    out.lbp_iterations = ans.lbp.iterations;
    out.lbp_residual = ans.lbp.residual;
    out.stop_reason = ans.lbp.stop_reason;
    out.num_waypoints = t as u16;
    let f = &ws.frame;
    for step in 0..t {
        let i = step * k + chosen;
        let q = f.to_world(Vec2::new(ego.x[i], ego.y[i]));
        out.waypoints[step] = Waypoint {
            t: (step + 1) as f32 * p.model.dt,
            x: q.x,
            y: q.y,
            heading: ego.heading[i] + f.heading,
            speed: ego.v[i],
            accel: ego.accel[i],
            curvature: ego.curv[i],
        };
    }
    // Predictions (of the model's samples from stage 1 on, even when the
    // validator sent a rule-planner proposal).
    let ks = p.model.num_samples as usize;
    let n_act = ws.nodes - 1;
    out.num_predictions = n_act as u16;
    for a in 0..n_act {
        let node = a + 1;
        let pr = &mut out.predictions[a];
        pr.id = ws.inits[node].id;
        pr.num_steps = t as u16;
        pr.from_stack = 0;
        pr._pad2 = 0;
        let (ns, top): (_, [(usize, f32); TOP_PREDICTIONS]) = if ans.stage == 0 {
            // The actor's forecasts, equally likely.
            let (f0, n) = ws.rule.forecasts_of(node);
            let mut top = [(usize::MAX, 0.0); TOP_PREDICTIONS];
            for (j, slot) in top.iter_mut().enumerate().take(n.min(TOP_PREDICTIONS)) {
                *slot = (f0 + j, 1.0 / n as f32);
            }
            (ws.rule.forecasts_view(), top)
        } else {
            (
                ws.samples.node(node),
                top3(&ws.pred[node * ks..(node + 1) * ks]),
            )
        };
        let mut n = 0;
        for (slot, &(idx, prob)) in top.iter().enumerate() {
            if idx == usize::MAX {
                continue;
            }
            n = slot + 1;
            if ans.stage > 0 && ws.origin.get(node * ks + idx).is_some_and(|o| o.mode > 0) {
                pr.from_stack |= 1 << slot;
            }
            pr.sample_index[slot] = idx as u16;
            pr.probability[slot] = prob;
            for step in 0..t {
                let i = step * ns.k + idx;
                let q = f.to_world(Vec2::new(ns.x[i], ns.y[i]));
                pr.trajectories[slot][step] = Point2 { x: q.x, y: q.y };
            }
        }
        pr.num_trajectories = n as u8;
    }
}

/// The cheapest safe answer, for a request whose deadline leaves no time
/// for set-up and stage 0: the ego's hard stop (the fallback
/// [`write_answer`] sends when a plan fails its check; the sampler's
/// sample 2) at its current curvature, from its last observed state, with
/// no predictions. Costs a few µs: nothing but the ego's history is read.
pub(super) fn write_fallback(snap: &SceneSnapshot, p: &ModelParams, out: &mut PlanResponse) {
    let e = &snap.ego;
    let n = (e.history_len as usize).clamp(1, MAX_HISTORY);
    let last = e.history[n - 1];
    let mut hist = [(0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32); MAX_HISTORY];
    for (h, q) in hist.iter_mut().zip(&e.history[..n]) {
        let t = (q.stamp_ns as i128 - last.stamp_ns as i128) as f64 * 1e-9;
        *h = (t as f32, q.x - last.x, q.y - last.y, q.heading, q.speed);
    }
    let init = sampler::estimate_state(&hist[..n], e.length, e.width, e.class, e.id);
    let t = (p.model.horizon as usize).clamp(1, MAX_WAYPOINTS);
    let mut v = init.speed.max(0.0);
    let kappa = if v > 0.5 {
        (init.yaw_rate / v).clamp(-p.model.kappa_max, p.model.kappa_max)
    } else {
        0.0
    };
    let (mut x, mut y, mut h) = (last.x as f64, last.y as f64, last.heading as f64);
    out.status = status::OK;
    out.stage = 0;
    out.chosen_index = 2;
    out.num_waypoints = t as u16;
    out.num_predictions = 0;
    for step in 0..t {
        let v1 = (v + sampler::HARD_DECEL * p.model.dt).max(0.0);
        let accel = (v1 - v) / p.model.dt;
        let ds = 0.5 * (v + v1) * p.model.dt;
        h += (kappa * ds) as f64;
        x += ds as f64 * h.cos();
        y += ds as f64 * h.sin();
        v = v1;
        out.waypoints[step] = Waypoint {
            t: (step + 1) as f32 * p.model.dt,
            x: x as f32,
            y: y as f32,
            heading: h as f32,
            speed: v,
            accel,
            curvature: if v > 0.0 { kappa } else { 0.0 },
        };
    }
}

/// The three most likely indices (ties to the lower index).
pub(super) fn top3(p: &[f32]) -> [(usize, f32); TOP_PREDICTIONS] {
    let mut best = [(usize::MAX, f32::NEG_INFINITY); TOP_PREDICTIONS];
    for (i, &v) in p.iter().enumerate() {
        for s in 0..TOP_PREDICTIONS {
            if v > best[s].1 {
                best.copy_within(s..TOP_PREDICTIONS - 1, s + 1);
                best[s] = (i, v);
                break;
            }
        }
    }
    best
}

/// Plan check before sending: finite, speed ≥ 0, within the ego's
/// acceleration and curvature limits.
pub(super) fn plan_ok(ego: &sampler::NodeSamples<'_>, a: usize, p: &ModelParams) -> bool {
    (0..ego.t).all(|step| {
        let i = step * ego.k + a;
        let vals = [
            ego.x[i],
            ego.y[i],
            ego.heading[i],
            ego.v[i],
            ego.accel[i],
            ego.curv[i],
        ];
        vals.iter().all(|v| v.is_finite())
            && ego.v[i] >= 0.0
            && ego.accel[i] >= p.model.ego_accel[0].min(sampler::HARD_DECEL) - 1e-3
            && ego.accel[i] <= p.model.ego_accel[1].max(sampler::MAX_SAMPLE_ACCEL) + 1e-3
            && ego.curv[i].abs() <= p.model.kappa_max + 1e-5
    })
}
