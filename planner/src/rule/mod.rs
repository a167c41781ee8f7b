//! The rule-based planner (PDM-Closed in spirit: Dauner et al., "Parting
//! with Misconceptions about Learning-based Vehicle Motion Planning"): the
//! engine's stage 0 and the `rule` request mode (docs/rule-planner.md).
//!
//! 1. **Forecasts.** Every actor keeps its speed: along its lane path when
//!    it is on a lane (both branches at a fork), straight to the first
//!    point of a lane it is heading for and then along it, else along its
//!    heading (CV). Static obstacles stand still.
//! 2. **Proposals.** The keep-speed, comfortable-stop and hard-stop
//!    samples of the sampler (indices 0, 1, 2), and IDM longitudinal
//!    profiles with target speeds at fractions of the speed limit along
//!    the route's centreline (without a route the ego's lane path, without
//!    lanes a straight line) at a few lateral offsets, plus the same
//!    speeds along the ego's lane change towards the route or goal (or,
//!    without a route, a fork's other branch). IDM reacts, step by step,
//!    to the nearest forecast agent or obstacle in the proposal's corridor
//!    and to a boundary crossing the path.
//! 3. **Rollout.** Each proposal is simulated over [`crate::params::RuleParams::horizon_s`]
//!    with a kinematic path-following model: arc length from the IDM
//!    speed, the start's lateral offset blending into the proposal's,
//!    heading from the motion, curvature clamped to κ_max.
//! 4. **Scoring** (multiplicative, then weighted, as PDM-Closed): no
//!    at-fault collision with a forecast agent or obstacle (being
//!    rear-ended by a follower, or by a car running the ego's way that had
//!    time to brake, is not at fault), no boundary contact, no leaving
//!    every lane near the ego, no driving against the traffic (1 below 2 m
//!    of wrong-way travel, 0.5 below 6 m, else 0), no speeding that is not
//!    being corrected; then weighted progress along the route (relative to
//!    the best valid proposal), time-to-collision above 1 s, speed-limit
//!    compliance and comfort. When every proposal has a zero multiplier
//!    the one whose first violation comes latest (then slowest) wins.
//!
//! Everything lives in buffers sized for the wire capacities at
//! construction: a plan allocates nothing, and any validated scene plans.

mod forecasts;
mod nearby;
mod paths;
mod proposals;
mod rollout;
mod scoring;

use crate::map::LaneSeg;
use crate::map::MapContext;
use crate::params::{ModelParams, N_FRACTIONS, N_OFFSETS};
use crate::safety::{ForecastSet, SafetyContext};
use crate::sampler::{AgentInit, NodeSamples, Samples};
use glam::Vec2;
use paths::PathRefs;
use rp_proto::{MAX_ACTORS, MAX_OBSTACLES, MAX_WAYPOINTS};

/// The sampler's fixed candidates kept as proposals 0, 1, 2 (keep speed,
/// comfortable stop, hard stop).
pub const N_FIXED: usize = 3;
/// Most proposals of one plan.
pub const MAX_PROPOSALS: usize = N_FIXED + N_FRACTIONS * N_OFFSETS + N_FRACTIONS;
/// Most forecasts: one per lane path of an actor (a fork's branches) and
/// one per obstacle.
pub const MAX_FORECASTS: usize = crate::map::MAX_BRANCHES * MAX_ACTORS + MAX_OBSTACLES;
/// Steps of a collision-culling chunk.
const CHUNK: usize = 8;
const MAX_CHUNKS: usize = MAX_WAYPOINTS.div_ceil(CHUNK);

/// What a proposal is.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Proposal {
    /// Lane path followed (0 or 1), or `None` for the sampler's fixed
    /// candidates (keep speed, comfortable stop, hard stop).
    pub path: Option<u8>,
    /// Lateral offset from the path, m (left positive).
    pub offset_m: f32,
    /// IDM target speed as a fraction of the limit (0 for fixed ones).
    pub speed_fraction: f32,
}

/// The score of one proposal and its parts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProposalScore {
    /// Product of the multiplicative terms (0, 0.5 or 1).
    pub multiplier: f32,
    /// Hits a forecast agent or obstacle and is at fault.
    pub at_fault_collision: bool,
    /// Touches a drivable-area boundary.
    pub offroad: bool,
    /// Leaves every lane within [`RuleParams::lane_check_m`] of the ego.
    pub off_lanes: bool,
    /// Distance driven against the traffic, m.
    pub wrong_way_m: f32,
    /// Exceeds the limit + tolerance without slowing down.
    pub speeding: bool,
    /// The safety rules it breaks (`crate::safety::Verdict::mask`).
    pub safety: u32,
    /// Progress along the route (or path, goal, heading), m.
    pub progress_m: f32,
    /// Progress score in [0, 1].
    pub progress: f32,
    /// TTC score (0 or 1).
    pub ttc: f32,
    /// Speed-limit score in [0, 1].
    pub speed: f32,
    /// Comfort score (0 or 1).
    pub comfort: f32,
    /// First step with a multiplicative violation (the rollout length if
    /// none).
    pub first_violation: usize,
    /// The final score (< 0 when the multiplier is 0: the fallback order).
    pub score: f32,
}

/// One forecast trajectory's owner and box.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Forecast {
    /// Half length, half width, m.
    hl: f32,
    hw: f32,
    /// Follows the ego in its lane at the start (its contacts from behind
    /// are not the ego's fault).
    follower: bool,
}

/// An actor's position relative to a lane path at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Proj {
    s: f32,
    d: f32,
    v_along: f32,
    hl: f32,
    hw: f32,
    valid: bool,
}

/// Indices of what lies near one chunk of a proposal's rollout: boundary
/// segments, lane segments and near forecasts (indices into `near`).
#[derive(Debug, Default)]
struct ChunkLists {
    segs: Vec<usize>,
    lanes: Vec<usize>,
    fc: Vec<usize>,
}

/// The rule-based planner with its preallocated workspace.
#[derive(Debug)]
pub struct RulePlanner {
    props: Samples,
    kinds: Vec<Proposal>,
    scores: Vec<ProposalScore>,
    fc: Samples,
    fc_meta: Vec<Forecast>,
    /// Per forecast: half length and half width (for the safety checks).
    fc_dims: Vec<(f32, f32)>,
    /// Forecasts of actors (the rest are static obstacles).
    fc_actors: usize,
    /// Per node: first forecast index and count (node 0: none).
    fc_of: Vec<(usize, usize)>,
    near: Vec<usize>,
    /// Per forecast and chunk: AABB [min x, min y, max x, max y] of its
    /// centres over the chunk and the TTC lookahead, grown by its radius.
    fc_box: Vec<[f32; 4]>,
    proj: Vec<Proj>,
    /// Per path and time index: the projections that may be IDM leaders
    /// (ahead, laterally within reach of some proposal), ranges
    /// `lead_off[j]..lead_off[j + 1]`.
    lead: Vec<Proj>,
    lead_off: Vec<usize>,
    /// Per chunk: near forecasts (indices into `near`) whose box meets any
    /// proposal's; per proposal chunk, those meeting its own.
    union_fc: Vec<usize>,
    union_fc_off: [usize; MAX_CHUNKS + 1],
    segs: Vec<(Vec2, Vec2)>,
    seg_box: Vec<[f32; 4]>,
    lane_segs: Vec<LaneSeg>,
    /// Per lane segment: AABB grown by its half width + 0.5 m.
    lane_box: Vec<[f32; 4]>,
    /// Per proposal chunk: the boundary / lane segments and forecasts
    /// near it.
    chunk: ChunkLists,
    /// Per chunk, the boundary / lane segments near any proposal in it
    /// (ranges `*_off[c]..*_off[c + 1]`).
    union_segs: Vec<usize>,
    union_seg_off: [usize; MAX_CHUNKS + 1],
    union_lanes: Vec<usize>,
    union_lane_off: [usize; MAX_CHUNKS + 1],
    /// Per path: where a boundary first crosses it ahead, m (∞ if none).
    stop_s: [f32; 2],
    n_paths: usize,
    refs: PathRefs,
    tr: usize,
    chosen: usize,
}

impl Default for RulePlanner {
    fn default() -> Self {
        Self::new()
    }
}

impl RulePlanner {
    /// A planner with buffers for the wire capacities.
    pub fn new() -> RulePlanner {
        let nodes = MAX_ACTORS + 1;
        RulePlanner {
            props: Samples::with_capacity(1, MAX_PROPOSALS, MAX_WAYPOINTS),
            kinds: Vec::with_capacity(MAX_PROPOSALS),
            scores: Vec::with_capacity(MAX_PROPOSALS),
            fc: Samples::with_capacity(1, MAX_FORECASTS, MAX_WAYPOINTS),
            fc_meta: Vec::with_capacity(MAX_FORECASTS),
            fc_dims: Vec::with_capacity(MAX_FORECASTS),
            fc_actors: 0,
            fc_of: Vec::with_capacity(nodes),
            near: Vec::with_capacity(MAX_FORECASTS),
            fc_box: Vec::with_capacity(MAX_FORECASTS * MAX_CHUNKS),
            proj: Vec::with_capacity(2 * (MAX_WAYPOINTS + 1) * MAX_FORECASTS),
            lead: Vec::with_capacity(2 * (MAX_WAYPOINTS + 1) * MAX_FORECASTS),
            lead_off: Vec::with_capacity(2 * (MAX_WAYPOINTS + 1) + 1),
            union_fc: Vec::with_capacity(MAX_CHUNKS * MAX_FORECASTS),
            union_fc_off: [0; MAX_CHUNKS + 1],
            segs: Vec::with_capacity(rp_proto::MAX_BOUNDARIES * rp_proto::MAX_BOUNDARY_POINTS),
            seg_box: Vec::with_capacity(rp_proto::MAX_BOUNDARIES * rp_proto::MAX_BOUNDARY_POINTS),
            lane_segs: Vec::with_capacity(rp_proto::MAX_LANES * rp_proto::MAX_LANE_POINTS),
            lane_box: Vec::with_capacity(rp_proto::MAX_LANES * rp_proto::MAX_LANE_POINTS),
            chunk: ChunkLists {
                segs: Vec::with_capacity(rp_proto::MAX_BOUNDARIES * rp_proto::MAX_BOUNDARY_POINTS),
                lanes: Vec::with_capacity(rp_proto::MAX_LANES * rp_proto::MAX_LANE_POINTS),
                fc: Vec::with_capacity(MAX_FORECASTS),
            },
            union_segs: Vec::with_capacity(
                MAX_CHUNKS * rp_proto::MAX_BOUNDARIES * rp_proto::MAX_BOUNDARY_POINTS,
            ),
            union_seg_off: [0; MAX_CHUNKS + 1],
            union_lanes: Vec::with_capacity(
                MAX_CHUNKS * rp_proto::MAX_LANES * rp_proto::MAX_LANE_POINTS,
            ),
            union_lane_off: [0; MAX_CHUNKS + 1],
            stop_s: [f32::INFINITY; 2],
            n_paths: 0,
            refs: PathRefs::new(),
            tr: 0,
            chosen: 0,
        }
    }

    /// Steps of the rollout for these parameters: the horizon T or the
    /// rule horizon, whichever is longer (at most the wire's waypoints).
    pub fn rollout_steps(p: &ModelParams) -> usize {
        let t = p.model.horizon as usize;
        let tr = (p.rule.horizon_s / p.model.dt).round() as usize;
        tr.max(t).clamp(1, MAX_WAYPOINTS)
    }

    /// Plans: forecasts, proposals, rollouts, scores; returns the chosen
    /// proposal. `inits[0]` is the ego at the origin heading +x (the
    /// engine's planning frame), `map` the request's map in that frame.
    pub fn plan(
        &mut self,
        inits: &[AgentInit],
        map: &MapContext,
        p: &ModelParams,
        safety: &SafetyContext,
    ) -> usize {
        let tr = Self::rollout_steps(p);
        self.tr = tr;
        let Some(ego) = inits.first() else {
            self.kinds.clear();
            self.scores.clear();
            self.chosen = 0;
            return 0;
        };
        self.forecast(inits, map, p, tr);
        self.proposals(ego, map, p, tr);
        self.gather_map(ego, map, p, tr, safety);
        self.project_forecasts(ego, map, p, tr);
        self.compact_leaders(ego, p, tr);
        self.rollout(ego, map, p, tr);
        self.score(ego, map, p, tr, safety);
        self.chosen
    }

    /// The chosen proposal of the last plan.
    pub fn chosen(&self) -> usize {
        self.chosen
    }

    /// The proposals' rollouts of the last plan (K = proposals, T =
    /// rollout steps), in the planning frame.
    pub fn proposals_view(&self) -> NodeSamples<'_> {
        self.props.node(0)
    }

    /// What each proposal of the last plan is.
    pub fn kinds(&self) -> &[Proposal] {
        &self.kinds
    }

    /// Each proposal's score of the last plan.
    pub fn scores(&self) -> &[ProposalScore] {
        &self.scores
    }

    /// The forecasts of the last plan (K = forecasts, T = rollout steps).
    pub fn forecasts_view(&self) -> NodeSamples<'_> {
        self.fc.node(0)
    }

    /// The forecasts with their boxes, for the safety checks.
    pub fn forecast_set(&self) -> ForecastSet<'_> {
        ForecastSet {
            view: self.fc.node(0),
            dims: &self.fc_dims,
            actors: self.fc_actors,
        }
    }

    /// Forecast indices of node `n` (an actor, 1..): first and count.
    pub fn forecasts_of(&self, n: usize) -> (usize, usize) {
        self.fc_of.get(n).copied().unwrap_or((0, 0))
    }
}
