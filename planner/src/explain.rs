//! The full problem and solution of one plan, for checking the maths
//! outside the program (`plannerd explain --dump`). Coordinates are in the
//! world frame; energies and probabilities exactly as the engine used them.

use crate::engine::Engine;
use crate::geometry::Frame;
use crate::lbp::Graph;
use crate::objective::ObjectiveTerms;
use crate::params::ModelParams;
use crate::sampler::{AgentInit, Samples};
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// Effective parameters of the run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainParams {
    /// Mode name.
    pub mode: String,
    /// Conditioning-set size k.
    pub k: u16,
    /// λ_b.
    pub lambda_b: f32,
    /// λ_c the plan used: the request's, else the weights file's
    /// `lambda_c`, else the configuration's.
    pub lambda_c: f32,
    /// λ_d.
    pub lambda_d: f32,
    /// γ.
    pub gamma: f32,
    /// The planner's own collision cost (the weights' `plan_gamma`, else γ).
    #[serde(default)]
    pub plan_gamma: f32,
    /// w_s.
    pub w_s: f32,
    /// d_safe, m.
    pub d_safe: f32,
    /// w_goal.
    pub w_goal: f32,
    /// Yield doubt ε of the reactive objective (0 = the paper's).
    #[serde(default)]
    pub yield_doubt: f32,
    /// Rear blindness of the reactive objective (false = the paper's).
    #[serde(default)]
    pub rear_blind: bool,
    /// Speed-up slack s of the reactive objective's speed-up doubt, m/s
    /// (0 = off, the paper's).
    #[serde(default)]
    pub yield_speedup_mps: f32,
    /// Speed-up slack for actors heading more than 60° from the ego, m/s
    /// (0 = they use `yield_speedup_mps`).
    #[serde(default)]
    pub yield_speedup_cross_mps: f32,
    /// Yield shift cap of the reactive objective, m/s (0 = off): the
    /// expected slow-down under candidate a is at most this much.
    #[serde(default)]
    pub yield_shift_cap_mps: f32,
    /// Cavity doubt of actors heading more than 60° from the ego (0 = off).
    #[serde(default)]
    pub yield_doubt_cross: f32,
    /// Weight of the route distance in a point goal's energy (0 = the
    /// point distance alone).
    #[serde(default)]
    pub point_goal_route: f32,
    /// Samples per node K.
    #[serde(rename = "K")]
    pub num_samples: u16,
    /// Horizon T.
    #[serde(rename = "T")]
    pub horizon: u16,
    /// Step, s.
    pub dt: f32,
    /// LBP damping (of oscillating messages with the sweep schedule).
    pub damping: f32,
    /// LBP damping of a message until it oscillates (sweep schedule).
    #[serde(default)]
    pub damping_steady: f32,
    /// LBP tolerance.
    pub tolerance: f32,
    /// LBP iteration cap.
    pub cap: u32,
    /// LBP schedule on loopy graphs (`sweep` or `flood`).
    pub schedule: String,
    /// Seed.
    pub seed: u64,
    /// Hard speed term's tolerance above the limit, m/s.
    #[serde(default)]
    pub speed_tolerance: f32,
    /// Cap of one step's deviation from the previous plan, m.
    #[serde(default)]
    pub consistency_cap_m: f32,
    /// Fraction of K that follows lane paths.
    #[serde(default)]
    pub lane_follow_fraction: f32,
    /// Unary mass left out per actor in approximate mode (0 = exact).
    #[serde(default)]
    pub prune_mass: f32,
    /// LBP stop rule (`converged`, or the approximate `settled`).
    #[serde(default)]
    pub lbp_stop: String,
    /// The ego's weights of the map terms (offroad and speed_hard × γ).
    #[serde(default)]
    pub ego_map_weights: MapWeights,
    /// Road veto (see `ModelParams::road_veto`); on only where the ego's
    /// offroad weight is positive.
    #[serde(default)]
    pub road_veto: bool,
}

/// The weights of the map terms of an energy.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct MapWeights {
    /// Boundary contact, × γ.
    pub offroad: f32,
    /// Boundary clearance violation², 1/m².
    pub boundary: f32,
    /// Clearance wanted from boundaries, m.
    pub boundary_clearance: f32,
    /// Speed above limit + tolerance while not braking, × γ.
    pub speed_hard: f32,
    /// Distance beyond one's lane edge², 1/m².
    pub out_of_lane: f32,
    /// Deviation from the previous plan², 1/m².
    pub consistency: f32,
}

/// The weighted map terms inside one ego candidate's U_0 (their sum is
/// what the map adds to the version-1 energy).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct ExplainMapTerms {
    /// γ · w · 1[touches a boundary].
    pub offroad: f32,
    /// w · mean boundary-clearance violation².
    pub boundary: f32,
    /// γ · w · 1[over limit + tolerance, not braking].
    pub speed_hard: f32,
    /// w · mean out-of-lane distance².
    pub out_of_lane: f32,
    /// w · mean deviation² from the previous plan (capped per step).
    pub consistency: f32,
}

/// One node (0 = ego).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainNode {
    /// Track id.
    pub id: u32,
    /// Box length, m.
    pub length: f32,
    /// Box width, m.
    pub width: f32,
    /// [K][T][x, y, heading, speed] over the future steps.
    pub samples: Vec<Vec<[f32; 4]>>,
    /// U_i per sample.
    pub unary: Vec<f32>,
    /// Node 0 only: unweighted goal energy G per sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<Vec<f32>>,
}

/// One kept edge.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainEdge {
    /// Lower node.
    pub i: usize,
    /// Higher node.
    pub j: usize,
    /// E_ij as K×K, row = sample of i.
    pub energy: Vec<Vec<f32>>,
    /// Ego edges, when the weights' planning γ differs from the model's:
    /// the objective's cost K×K (E_0j with contacts at the planning γ);
    /// otherwise the objective uses `energy`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_energy: Option<Vec<Vec<f32>>>,
}

/// p(y_i | y_0 = a) of one ego edge.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainConditional {
    /// Actor node.
    pub i: usize,
    /// K×K, row = ego sample a, each row summing to 1.
    pub p: Vec<Vec<f32>>,
    /// With `rear_blind` only: per ego sample a, whether the actor reacts
    /// to it (else the objective uses `cavity` for that row).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reacts: Option<Vec<bool>>,
    /// With `rear_blind` or the speed-up doubt only: the actor's cavity
    /// distribution [K] (as if it ignored the ego).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cavity: Option<Vec<f32>>,
    /// With the speed-up doubt only: per actor sample b, the share δ(b)
    /// of p(b | a) the objective moves to `cavity` (recomputable from the
    /// samples' speeds and `cavity`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub doubted: Option<Vec<f32>>,
    /// With the speed-up doubt only: this actor's slack s, m/s
    /// (`objective::speedup_slack`; 0 = not doubted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speedup_slack: Option<f32>,
    /// With the crossing actors' cavity doubt only: this actor's share η
    /// of the interaction expected under `cavity` for every candidate
    /// (`ModelParams::yield_doubt_cross` if it heads more than 60° from
    /// the ego, else 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cavity_share: Option<f32>,
}

/// Objective terms of one ego candidate.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainCandidate {
    /// U_0.
    pub unary: f32,
    /// w_goal · G.
    pub goal: f32,
    /// λ_b term.
    pub interaction: f32,
    /// λ_c term.
    pub actor: f32,
    /// Sum.
    pub total: f32,
    /// The map terms inside `unary`.
    #[serde(default)]
    pub map: ExplainMapTerms,
    /// Whether the road veto holds this candidate back (its box touches a
    /// boundary; false when the veto is off): the chosen candidate is the
    /// cheapest `total` among those not flagged, if any, else among all.
    #[serde(default)]
    pub off_road: bool,
}

/// LBP summary.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainLbp {
    /// Iterations.
    pub iterations: u32,
    /// Residual.
    pub residual: f32,
    /// Stopped at the tolerance (or solved exactly on a forest).
    pub converged: bool,
    /// Stop reason name.
    pub stop_reason: String,
}

/// Everything `plannerd explain --dump` writes.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Explanation {
    /// Stage reached.
    pub stage: u8,
    /// Effective parameters.
    pub params: ExplainParams,
    /// Nodes, 0 = ego.
    pub nodes: Vec<ExplainNode>,
    /// Kept edges.
    pub edges: Vec<ExplainEdge>,
    /// Node beliefs [N+1][K].
    pub beliefs: Vec<Vec<f32>>,
    /// Ego-conditioned marginals per ego edge.
    pub conditional: Vec<ExplainConditional>,
    /// Objective terms per ego sample.
    pub candidates: Vec<ExplainCandidate>,
    /// Chosen ego sample.
    pub chosen: usize,
    /// LBP summary.
    pub lbp: ExplainLbp,
}

/// Borrowed engine state after a run.
pub(crate) struct View<'a> {
    pub params: &'a ModelParams,
    pub frame: &'a Frame,
    pub inits: &'a [AgentInit],
    pub samples: &'a Samples,
    pub unary: &'a [f32],
    pub goal: &'a [f32],
    pub graph: &'a Graph,
    pub energy: &'a [f32],
    pub plan_energy: Option<&'a [f32]>,
    pub plan_gamma: f32,
    pub beliefs: &'a [f32],
    pub cond: &'a [f32],
    pub reacts: &'a [bool],
    pub cavity: &'a [f32],
    pub doubted: &'a [f32],
    pub speedup_slack: &'a [f32],
    pub cavity_share: &'a [f32],
    pub n_ego_edges: usize,
    pub terms: &'a ObjectiveTerms,
    pub map: &'a crate::map::MapContext,
    pub ego_weights: &'a crate::params::UnaryWeights,
}

fn rows(v: &[f32], k: usize) -> Vec<Vec<f32>> {
    v.chunks(k).map(|r| r.to_vec()).collect()
}

/// Builds the explanation from the engine's last (undeadlined) run.
pub(crate) fn build_from(
    v: View<'_>,
    stage: u8,
    chosen: usize,
    lbp: (u32, f32, u8),
) -> Explanation {
    let p = v.params;
    let (k, t) = (p.num_samples as usize, p.horizon as usize);
    let nodes = (0..v.inits.len())
        .map(|n| {
            let ns = v.samples.node(n);
            let samples = (0..k)
                .map(|a| {
                    (0..t)
                        .map(|s| {
                            let i = s * k + a;
                            let q = v.frame.to_world(Vec2::new(ns.x[i], ns.y[i]));
                            [q.x, q.y, ns.heading[i] + v.frame.heading, ns.v[i]]
                        })
                        .collect()
                })
                .collect();
            ExplainNode {
                id: v.inits[n].id,
                length: v.inits[n].length,
                width: v.inits[n].width,
                samples,
                unary: v.unary[n * k..(n + 1) * k].to_vec(),
                goal: (n == 0).then(|| v.goal.to_vec()),
            }
        })
        .collect();
    let edges = v
        .graph
        .edges
        .iter()
        .enumerate()
        .map(|(e, ed)| ExplainEdge {
            i: ed.i,
            j: ed.j,
            energy: rows(&v.energy[e * k * k..(e + 1) * k * k], k),
            plan_energy: v
                .plan_energy
                .filter(|_| e < v.n_ego_edges)
                .map(|pe| rows(&pe[e * k * k..(e + 1) * k * k], k)),
        })
        .collect();
    let conditional = (0..v.n_ego_edges)
        .map(|e| ExplainConditional {
            i: v.graph.edges[e].j,
            p: rows(&v.cond[e * k * k..(e + 1) * k * k], k),
            reacts: v
                .params
                .rear_blind
                .then(|| v.reacts[e * k..(e + 1) * k].to_vec()),
            cavity: (v.params.rear_blind
                || !v.doubted.is_empty()
                || !v.cavity_share.is_empty()
                || v.params.yield_shift_cap_mps > 0.0)
                .then(|| v.cavity[e * k..(e + 1) * k].to_vec()),
            doubted: (!v.doubted.is_empty()).then(|| v.doubted[e * k..(e + 1) * k].to_vec()),
            speedup_slack: v.speedup_slack.get(e).copied(),
            cavity_share: v.cavity_share.get(e).copied(),
        })
        .collect();
    let tr = v.terms;
    let mut feats = vec![crate::energy::UnaryFeatures::default(); k];
    let mut scratch = crate::energy::MapScratch::with_capacity(
        rp_proto::MAX_LANES * rp_proto::MAX_LANE_POINTS,
        rp_proto::MAX_OBSTACLES,
        rp_proto::MAX_BOUNDARIES * rp_proto::MAX_BOUNDARY_POINTS,
    );
    let ew = v.ego_weights;
    crate::energy::unary_node_features(
        &v.samples.node(0),
        &v.inits[0],
        ew,
        v.map,
        p,
        &v.map.prev_at,
        true,
        &mut scratch,
        |a, f| feats[a] = *f,
    );
    let candidates = (0..k)
        .map(|a| {
            let f = &feats[a];
            ExplainCandidate {
                unary: tr.unary[a],
                goal: tr.goal[a],
                interaction: tr.interaction[a],
                actor: tr.actor[a],
                total: tr.total[a],
                map: ExplainMapTerms {
                    offroad: v.plan_gamma * ew.offroad * f.offroad,
                    boundary: ew.boundary * f.boundary,
                    speed_hard: v.plan_gamma * ew.speed_hard * f.speed_hard,
                    out_of_lane: ew.out_of_lane * f.out_of_lane,
                    consistency: ew.consistency * f.consistency,
                },
                off_road: tr.off_road[a],
            }
        })
        .collect();
    use rp_proto::stop_reason as sr;
    Explanation {
        stage,
        params: ExplainParams {
            mode: rp_proto::mode::name(p.mode)
                .unwrap_or("unknown")
                .to_string(),
            k: p.k_cond,
            lambda_b: p.lambda_b,
            lambda_c: p.lambda_c,
            lambda_d: p.lambda_d,
            gamma: p.gamma,
            plan_gamma: v.plan_gamma,
            w_s: p.w_s,
            d_safe: p.d_safe,
            w_goal: p.w_goal,
            yield_doubt: p.yield_doubt,
            rear_blind: p.rear_blind,
            yield_speedup_mps: p.yield_speedup_mps,
            yield_speedup_cross_mps: p.yield_speedup_cross_mps,
            yield_shift_cap_mps: p.yield_shift_cap_mps,
            yield_doubt_cross: p.yield_doubt_cross,
            point_goal_route: p.point_goal_route,
            num_samples: p.num_samples,
            horizon: p.horizon,
            dt: p.dt,
            damping: p.damping,
            damping_steady: p.damping_steady,
            tolerance: p.tolerance,
            cap: p.max_iters,
            schedule: p.schedule.name().to_string(),
            seed: p.seed,
            speed_tolerance: p.speed_tolerance,
            consistency_cap_m: p.consistency_cap_m,
            lane_follow_fraction: p.lane_follow_fraction,
            prune_mass: p.prune_mass,
            lbp_stop: rp_proto::lbp_stop::name(p.lbp_stop.code())
                .unwrap_or("converged")
                .to_string(),
            ego_map_weights: MapWeights {
                offroad: ew.offroad,
                boundary: ew.boundary,
                boundary_clearance: ew.boundary_clearance,
                speed_hard: ew.speed_hard,
                out_of_lane: ew.out_of_lane,
                consistency: ew.consistency,
            },
            road_veto: p.road_veto,
        },
        nodes,
        edges,
        beliefs: rows(&v.beliefs[..v.inits.len() * k], k),
        conditional,
        candidates,
        chosen,
        lbp: ExplainLbp {
            iterations: lbp.0,
            residual: lbp.1,
            converged: lbp.2 == sr::CONVERGED || lbp.2 == sr::EXACT_TREE,
            stop_reason: sr::name(lbp.2).to_string(),
        },
    }
}

/// Builds the explanation of the engine's last run.
pub(crate) fn build(engine: &Engine, plan: &rp_proto::Plan) -> Explanation {
    let code = match plan.lbp.stop_reason.as_str() {
        "converged" => rp_proto::stop_reason::CONVERGED,
        "cap" => rp_proto::stop_reason::CAP,
        "deadline" => rp_proto::stop_reason::DEADLINE,
        "exact_tree" => rp_proto::stop_reason::EXACT_TREE,
        "settled" => rp_proto::stop_reason::SETTLED,
        _ => rp_proto::stop_reason::NOT_RUN,
    };
    build_from(
        engine.ws_view(),
        plan.stage,
        plan.chosen_index as usize,
        (plan.lbp.iterations, plan.lbp.residual, code),
    )
}
