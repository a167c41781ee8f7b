//! Stage 0: the rule-based planner's plan and its model cost.

use super::graph::plan_params;
use super::scene::legal_reach;
use super::workspace::{Answer, Workspace, MAP_SCRATCH};
use crate::energy::{self, PairGeom};
use crate::lbp::LbpResult;
use crate::params::EngineConfig;
use rp_proto::*;

/// Stage 0: the rule-based planner's choice, with the model's cost of it
/// (unary, goal and interaction energies against the actors' forecasts)
/// in the response's cost fields.
#[inline(never)] // a frame of its own for instruction counts per stage
pub(super) fn stage0(ws: &mut Workspace, cfg: &EngineConfig) -> Answer {
    // A planning-only stage: every collision costs the planning γ.
    let p = plan_params(&ws.params, &cfg.weights);
    let t = p.model.horizon as usize;
    let nodes = ws.nodes;
    let chosen = ws.rule.plan(&ws.inits[..nodes], &ws.map, &p, &ws.safety);
    // The chosen rollout's first T steps as a one-sample node.
    let props = ws.rule.proposals_view();
    ws.stage0.reshape(1, 1, t);
    {
        let block = ws.stage0.block_mut(0);
        let chans = [
            props.x,
            props.y,
            props.c,
            props.s,
            props.v,
            props.heading,
            props.accel,
            props.curv,
        ];
        for (ch, src) in chans.iter().enumerate() {
            for step in 0..t.min(props.t) {
                block[ch * t + step] = src[step * props.k + chosen];
            }
        }
    }
    let ego = ws.stage0.node(0);
    ws.unary0.clear();
    ws.unary0.resize(1, 0.0);
    MAP_SCRATCH.with(|s| {
        let ms = &mut *s.borrow_mut();
        energy::unary_node(
            &energy::UnaryInputs {
                samples: ego,
                init: &ws.inits[0],
                weights: &cfg.weights.ego,
                map: &ws.map,
                params: &p,
                role: energy::NodeRole::of(&ws.map, 0),
            },
            ms,
            &mut ws.unary0,
            Some(&mut [false]),
        );
    });
    let mut goal = [0.0f32; 1];
    let cap = legal_reach(&ws.map, &ws.inits[0], &p);
    energy::goal_energy(&ego, &ws.map, cap, &mut goal);
    let fc = ws.rule.forecasts_view();
    let mut inter = 0.0;
    for j in 1..nodes {
        let (f0, n) = ws.rule.forecasts_of(j);
        if n == 0 {
            continue;
        }
        let g = PairGeom::new(&ws.inits[0], &ws.inits[j], p.model.d_safe);
        // Expected over the actor's forecasts (equally likely).
        let mut e = 0.0;
        for f in f0..f0 + n {
            e += energy::pair_energy(&ego, 0, &fc, f, &g, &p);
        }
        inter += e / n as f32;
    }
    let total = ws.unary0[0] + p.objective.w_goal * goal[0] + p.objective.lambda_b * inter;
    Answer {
        stage: 0,
        chosen,
        cost: CostBreakdown {
            unary: ws.unary0[0],
            goal: p.objective.w_goal * goal[0],
            interaction: p.objective.lambda_b * inter,
            actor: 0.0,
            total,
            ..CostBreakdown::default()
        },
        lbp: LbpResult::default(),
        rule_proposal: true,
    }
}
