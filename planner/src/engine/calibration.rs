//! The online calibration's two hooks in a plan: temperatures before
//! the objective, predictions recorded after it.

use super::workspace::{Answer, Workspace};
use crate::online::{self, OnlineCalibration};
use glam::Vec2;
use rp_proto::*;

/// Divides each actor's unary by its track's temperature (a surprising
/// actor's predictions spread; [`crate::online`]).
pub(super) fn apply_temperature(ws: &mut Workspace) {
    let k = ws.params.model.num_samples as usize;
    for (n, o) in ws.online.iter().enumerate().skip(1) {
        if o.temperature > 1.0 {
            for u in &mut ws.unary[n * k..(n + 1) * k] {
                *u /= o.temperature;
            }
        }
    }
}

/// Stores in the stream what a reactive stage-2 answer predicts for each
/// actor with an ego edge [`online::LOOKAHEAD_S`] ahead: under the chosen
/// plan, under its cavity and under its belief. Nothing when the answer is
/// another stage, another mode or a rule-planner proposal.
pub(super) fn record_predictions(
    ws: &Workspace,
    ans: &Answer,
    snap: &SceneSnapshot,
    st: &mut OnlineCalibration,
) {
    let p = &ws.params;
    if ans.stage != 2 || ans.rule_proposal || p.mode != mode::REACTIVE {
        return;
    }
    let k = p.model.num_samples as usize;
    let t = p.model.horizon as usize;
    // Samples are at (step + 1)·dt.
    let step = ((online::LOOKAHEAD_S / p.model.dt).round() as usize).clamp(1, t) - 1;
    let ahead_ns = ((step + 1) as f64 * p.model.dt as f64 * 1e9) as u64;
    let at_ns = online::scene_time_ns(snap).saturating_add(ahead_ns);
    for e in 0..ws.n_ego_edges {
        let j = ws.graph.edges[e].j;
        let node = ws.samples.node(j);
        let pos = |b: usize| {
            let i = step * node.k + b;
            ws.frame.to_world(Vec2::new(node.x[i], node.y[i]))
        };
        let cond = &ws.cond[e * k * k + ans.chosen * k..e * k * k + (ans.chosen + 1) * k];
        let ego = ws.samples.node(0);
        let ego_i = step * ego.k + ans.chosen;
        let prediction = online::Prediction {
            ego_at: ws.frame.to_world(Vec2::new(ego.x[ego_i], ego.y[ego_i])),
            conditional: online::Moments::of(cond, pos),
            cavity: online::Moments::of(&ws.cavity[e * k..(e + 1) * k], pos),
            belief: online::Moments::of(&ws.beliefs[j * k..(j + 1) * k], pos),
        };
        st.record(ws.inits[j].id, at_ns, prediction);
    }
}
