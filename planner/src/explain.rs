//! The full problem and solution of one plan, for checking the maths
//! outside the program (`plannerd explain --dump`). Coordinates are in the
//! world frame; energies and probabilities exactly as the engine used them.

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
    /// Speed-up slack s of the reactive objective's speed-up doubt, m/s
    /// (0 = off, the paper's).
    #[serde(default)]
    pub yield_speedup_mps: f32,
    /// Cavity doubt of actors heading more than 60° from the ego (0 = off).
    #[serde(default)]
    pub yield_doubt_cross: f32,
    /// Whether actors with right of way over the ego are expected under
    /// their cavity (`ObjectiveParams::priority_cavity`).
    #[serde(default)]
    pub priority_cavity: bool,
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
    /// Road veto (see `MapParams::road_veto`); on only where the ego's
    /// offroad weight is positive.
    #[serde(default)]
    pub road_veto: bool,
    /// w_pred: weight of −ln p(mode) in the unary of the stack's samples.
    #[serde(default)]
    pub w_pred: f32,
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
    /// \[K\]\[T\][x, y, heading, speed] over the future steps.
    pub samples: Vec<Vec<[f32; 4]>>,
    /// U_i per sample.
    pub unary: Vec<f32>,
    /// Node 0 only: unweighted goal energy G per sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<Vec<f32>>,
    /// Per sample: 0 when the planner drew it, m + 1 when it is the
    /// stack's predicted mode m (or a jittered copy of it); its unary
    /// includes −w_pred · ln p(mode).
    #[serde(default)]
    pub from_stack: Vec<u8>,
    /// Per sample: the probability of its stack mode (0 for own samples).
    #[serde(default)]
    pub stack_probability: Vec<f32>,
    /// Actors: the line ahead the map says the actor must stop at; a
    /// sample passing it faster than 1.5 m/s has γ in its U_i.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_line: Option<ExplainStopLine>,
}

/// A line an actor must stop at (`crate::map::StopAhead`), world frame.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct ExplainStopLine {
    /// Centre of the line on the lane's centreline, m.
    pub x: f32,
    /// Centre of the line on the lane's centreline, m.
    pub y: f32,
    /// The lane's heading at the line, rad.
    pub heading: f32,
    /// Half the lane's width, m.
    pub half_width: f32,
    /// Distance along the lanes from the actor, m.
    pub distance: f32,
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
    /// With the speed-up doubt or a cavity share: the actor's cavity
    /// distribution \[K\] (as if it ignored the ego).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cavity: Option<Vec<f32>>,
    /// With the speed-up doubt only: per actor sample b, the share δ(b)
    /// of p(b | a) the objective moves to `cavity` (recomputable from the
    /// samples' speeds and `cavity`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub doubted: Option<Vec<f32>>,
    /// With the speed-up doubt only: this actor's slack s, m/s
    /// (`ObjectiveParams::yield_speedup_mps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speedup_slack: Option<f32>,
    /// With the crossing actors' cavity doubt or the priority cavity: this
    /// actor's share η of the interaction expected under `cavity` for
    /// every candidate (1 when it has right of way over the ego and
    /// `ObjectiveParams::priority_cavity` is on; else
    /// `ObjectiveParams::yield_doubt_cross` if it heads more than 60° from the
    /// ego, else 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cavity_share: Option<f32>,
    /// With a stream's online calibration: what this actor's track has
    /// shown ([`crate::online`]); `cavity_share` is then at least its
    /// `TrackEstimate::cavity_share()`, and the actor's `unary` is divided by
    /// `temperature`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online: Option<crate::online::TrackEstimate>,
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
    /// Whether its box touches a drivable-area boundary.
    #[serde(default)]
    pub off_road: bool,
    /// The safety rules it breaks (`rp_proto::safety_rule` names).
    #[serde(default)]
    pub safety: Vec<String>,
    /// Whether the objective holds it back (off the road under the road
    /// veto, or breaking a safety rule under the safety veto): the chosen
    /// candidate is the cheapest `total` among those not vetoed, if any,
    /// else among all.
    #[serde(default)]
    pub vetoed: bool,
}

/// The validator's decision on the plan.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainValidator {
    /// `passed`, `replaced` or `no_safe_plan`.
    pub verdict: String,
    /// The objective's own choice (an ego sample; `chosen` above).
    pub own_choice: usize,
    /// The rules that choice breaks.
    pub own_rules: Vec<String>,
    /// The rule-planner proposal sent instead, if any (an index of
    /// `safety.proposals`).
    pub sent_proposal: Option<usize>,
    /// The rules the sent plan breaks (empty unless `no_safe_plan`).
    pub sent_rules: Vec<String>,
}

/// What the safety checks read: their limits, the route's stop lines and
/// conflict zones, the arrivals of actors with right of way, the actors'
/// forecasts and the rule planner's proposals with the rules each breaks.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainSafety {
    /// The limits.
    pub params: crate::params::SafetyParams,
    /// The ego's arc length on the route, m (stop lines and zones are on
    /// the same scale).
    pub route_s0: f32,
    /// Stop lines ahead: route arc length, kind, signal names.
    pub stops: Vec<ExplainStop>,
    /// Conflict zones ahead.
    pub zones: Vec<ExplainZone>,
    /// When actors with right of way occupy the zones the ego gives way in.
    pub arrivals: Vec<ExplainArrival>,
    /// The forecasts checked against: per forecast, the actor's track id
    /// (None: a static obstacle) and its [x, y, heading, speed] per step
    /// (world frame).
    pub forecasts: Vec<ExplainForecast>,
    /// The rule planner's proposals: [x, y, heading, speed] per step and
    /// the rules each breaks.
    pub proposals: Vec<ExplainProposal>,
}

/// A stop line on the route.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainStop {
    /// Route arc length, m.
    pub s: f32,
    /// `stop`, `yield` or `signal`.
    pub kind: String,
    /// `red`, `amber`, `green`, `unknown` or `none`.
    pub signal: String,
}

/// A conflict zone on the route.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainZone {
    /// Route arc lengths it covers, m.
    pub lo: f32,
    /// End.
    pub hi: f32,
    /// The crossing lane's index.
    pub lane: usize,
    /// Whether the ego gives way to it.
    pub yields: bool,
    /// Whether a queued vehicle past it leaves the ego no room.
    pub blocked: bool,
    /// Whether the lane joins the route there (a merge).
    pub join: bool,
}

/// When an actor with right of way occupies a zone.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainArrival {
    /// Zone index.
    pub zone: usize,
    /// The actor's track id.
    pub id: u32,
    /// Its front enters, s.
    pub t_in: f32,
    /// Its rear leaves, s.
    pub t_out: f32,
}

/// One forecast trajectory.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainForecast {
    /// Track id (None: a static obstacle).
    pub id: Option<u32>,
    /// Half length and half width, m.
    pub half_extent: [f32; 2],
    /// [x, y, heading, speed] per step.
    pub states: Vec<[f32; 4]>,
}

/// One rule-planner proposal.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExplainProposal {
    /// [x, y, heading, speed] per step.
    pub states: Vec<[f32; 4]>,
    /// The rules it breaks.
    pub safety: Vec<String>,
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
    /// Node beliefs [N+1]\[K\].
    pub beliefs: Vec<Vec<f32>>,
    /// Ego-conditioned marginals per ego edge.
    pub conditional: Vec<ExplainConditional>,
    /// Objective terms per ego sample.
    pub candidates: Vec<ExplainCandidate>,
    /// Chosen ego sample (the objective's argmin under the veto).
    pub chosen: usize,
    /// LBP summary.
    pub lbp: ExplainLbp,
    /// The validator's decision.
    #[serde(default)]
    pub validator: Option<ExplainValidator>,
    /// What the safety checks read.
    #[serde(default)]
    pub safety: Option<ExplainSafety>,
}

/// What an explanation reads: the engine's workspace after a run,
/// borrowed (the engine fills it; this module knows nothing of the engine).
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
    pub cavity: &'a [f32],
    pub doubted: &'a [f32],
    pub speedup_slack: &'a [f32],
    pub cavity_share: &'a [f32],
    pub online: &'a [crate::online::TrackEstimate],
    pub n_ego_edges: usize,
    pub terms: &'a ObjectiveTerms,
    pub map: &'a crate::map::MapContext,
    pub ego_weights: &'a crate::params::UnaryWeights,
    pub ego_off_road: &'a [bool],
    pub origin: &'a [crate::stack::Origin],
    pub w_pred: f32,
    pub ego_unsafe: &'a [u32],
    pub safety: &'a crate::safety::SafetyContext,
    pub rule: &'a crate::rule::RulePlanner,
    pub validator: crate::safety::ValidatorOutcome,
}

fn names(mask: u32) -> Vec<String> {
    crate::safety::rule_names(mask)
        .map(str::to_string)
        .collect()
}

fn states_of(ns: &crate::sampler::NodeSamples<'_>, i: usize, f: &Frame) -> Vec<[f32; 4]> {
    (0..ns.t)
        .map(|s| {
            let j = s * ns.k + i;
            let q = f.to_world(Vec2::new(ns.x[j], ns.y[j]));
            [q.x, q.y, ns.heading[j] + f.heading, ns.v[j]]
        })
        .collect()
}

fn safety_of(v: &View<'_>) -> ExplainSafety {
    let sc = v.safety;
    let fc = v.rule.forecast_set();
    let mut owner = vec![None; fc.view.k];
    for n in 1..v.inits.len() {
        let (f0, c) = v.rule.forecasts_of(n);
        for o in owner.iter_mut().skip(f0).take(c) {
            *o = Some(v.inits[n].id);
        }
    }
    let props = v.rule.proposals_view();
    let scores = v.rule.scores();
    ExplainSafety {
        params: *sc.params(),
        route_s0: sc.route_s0(),
        stops: sc
            .stops()
            .iter()
            .map(|st| ExplainStop {
                s: st.s,
                kind: rp_proto::stop_kind::name(st.kind)
                    .unwrap_or("none")
                    .to_string(),
                signal: rp_proto::signal::name(st.signal)
                    .unwrap_or("none")
                    .to_string(),
            })
            .collect(),
        zones: sc
            .zones()
            .iter()
            .map(|z| ExplainZone {
                lo: z.lo,
                hi: z.hi,
                lane: z.lane,
                yields: z.yields,
                blocked: z.blocked,
                join: z.join,
            })
            .collect(),
        arrivals: sc
            .arrivals()
            .iter()
            .map(|a| ExplainArrival {
                zone: a.zone,
                id: v.inits[a.node].id,
                t_in: a.t_in,
                t_out: a.t_out,
            })
            .collect(),
        forecasts: (0..fc.view.k.min(fc.dims.len()))
            .map(|f| ExplainForecast {
                id: if f < fc.actors { owner[f] } else { None },
                half_extent: [fc.dims[f].0, fc.dims[f].1],
                states: states_of(&fc.view, f, v.frame),
            })
            .collect(),
        proposals: (0..props.k.min(scores.len()))
            .map(|i| ExplainProposal {
                states: states_of(&props, i, v.frame),
                safety: names(scores[i].safety),
            })
            .collect(),
    }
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
    let (k, t) = (p.model.num_samples as usize, p.model.horizon as usize);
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
                from_stack: v.origin[n * k..(n + 1) * k]
                    .iter()
                    .map(|o| o.mode)
                    .collect(),
                stack_probability: v.origin[n * k..(n + 1) * k]
                    .iter()
                    .map(|o| o.probability)
                    .collect(),
                stop_line: v.map.stop_ahead.get(n).copied().flatten().map(|st| {
                    let at = v.frame.to_world(st.at);
                    ExplainStopLine {
                        x: at.x,
                        y: at.y,
                        heading: st.dir.y.atan2(st.dir.x) + v.frame.heading,
                        half_width: st.half_width,
                        distance: st.distance,
                    }
                }),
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
            cavity: (!v.doubted.is_empty() || !v.cavity_share.is_empty())
                .then(|| v.cavity[e * k..(e + 1) * k].to_vec()),
            doubted: (!v.doubted.is_empty()).then(|| v.doubted[e * k..(e + 1) * k].to_vec()),
            speedup_slack: v.speedup_slack.get(e).copied(),
            cavity_share: v.cavity_share.get(e).copied(),
            online: v.online.get(v.graph.edges[e].j).copied(),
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
        &crate::energy::UnaryInputs {
            samples: v.samples.node(0),
            init: &v.inits[0],
            weights: ew,
            map: v.map,
            params: p,
            role: crate::energy::NodeRole::of(v.map, 0),
        },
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
                off_road: v.ego_off_road.get(a).copied().unwrap_or(false),
                safety: names(v.ego_unsafe.get(a).copied().unwrap_or(0)),
                vetoed: tr.vetoed[a],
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
            k: p.objective.k_cond,
            lambda_b: p.objective.lambda_b,
            lambda_c: p.objective.lambda_c,
            gamma: p.model.gamma,
            plan_gamma: v.plan_gamma,
            w_s: p.model.w_s,
            d_safe: p.model.d_safe,
            w_goal: p.objective.w_goal,
            yield_doubt: p.objective.yield_doubt,
            yield_speedup_mps: p.objective.yield_speedup_mps,
            yield_doubt_cross: p.objective.yield_doubt_cross,
            priority_cavity: p.objective.priority_cavity,
            point_goal_route: p.map.point_goal_route,
            num_samples: p.model.num_samples,
            horizon: p.model.horizon,
            dt: p.model.dt,
            damping: p.lbp.damping,
            damping_steady: p.lbp.damping_steady,
            tolerance: p.lbp.tolerance,
            cap: p.lbp.max_iters,
            schedule: p.lbp.schedule.name().to_string(),
            seed: p.model.seed,
            speed_tolerance: p.map.speed_tolerance,
            consistency_cap_m: p.objective.consistency_cap_m,
            lane_follow_fraction: p.model.lane_follow_fraction,
            prune_mass: p.lbp.prune_mass,
            lbp_stop: rp_proto::lbp_stop::name(p.lbp.stop.code())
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
            road_veto: p.map.road_veto,
            w_pred: v.w_pred,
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
        validator: Some(ExplainValidator {
            verdict: rp_proto::validator::name(v.validator.verdict).to_string(),
            own_choice: v.validator.own_choice,
            own_rules: names(v.validator.own_mask),
            sent_proposal: v.validator.sent_proposal,
            sent_rules: names(v.validator.sent_mask),
        }),
        safety: Some(safety_of(&v)),
    }
}

/// Builds the explanation of a run from its workspace `view` and its plan.
pub(crate) fn build(view: View<'_>, plan: &rp_proto::Plan) -> Explanation {
    let code = match plan.lbp.stop_reason.as_str() {
        "converged" => rp_proto::stop_reason::CONVERGED,
        "cap" => rp_proto::stop_reason::CAP,
        "deadline" => rp_proto::stop_reason::DEADLINE,
        "exact_tree" => rp_proto::stop_reason::EXACT_TREE,
        "settled" => rp_proto::stop_reason::SETTLED,
        _ => rp_proto::stop_reason::NOT_RUN,
    };
    // The objective's own choice (the plan may be the validator's
    // replacement).
    let chosen = view.validator.own_choice;
    build_from(
        view,
        plan.stage,
        chosen,
        (plan.lbp.iterations, plan.lbp.residual, code),
    )
}
