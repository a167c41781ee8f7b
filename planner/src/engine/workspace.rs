//! The preallocated per-engine workspace and the answer it produces.

use crate::energy::{MapContext, MapScratch, NodeBounds, PairScratch};
use crate::geometry::Frame;
use crate::lbp::{self, Graph, LbpResult, MsgScratch};
use crate::objective::ObjectiveTerms;
use crate::online::TrackEstimate;
use crate::params::ModelParams;
use crate::rule::RulePlanner;
use crate::safety::{SafetyContext, ValidatorOutcome};
use crate::sampler::{AgentInit, Samples};
use crate::stack::{Origin, StackModes};
use glam::Vec2;
use rp_proto::*;
use std::cell::RefCell;

/// Largest number of nodes (ego + actors).
pub const MAX_NODES: usize = MAX_ACTORS + 1;

/// What the chosen answer is made of (written to the response once).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Answer {
    pub(super) stage: u8,
    pub(super) chosen: usize,
    pub(super) cost: CostBreakdown,
    pub(super) lbp: LbpResult,
    /// `chosen` is a rule-planner proposal (the validator's replacement,
    /// or stage 0's own choice).
    pub(super) rule_proposal: bool,
}

/// The preallocated per-engine workspace (reused for every request).
pub(super) struct Workspace {
    pub(super) frame: Frame,
    pub(super) params: ModelParams,
    pub(super) nodes: usize,
    pub(super) inits: Vec<AgentInit>,
    pub(super) map: MapContext,
    pub(super) samples: Samples,
    /// Stage 0's chosen plan over the horizon (one sample, for its model
    /// cost).
    pub(super) stage0: Samples,
    pub(super) rule: RulePlanner,
    pub(super) bounds: Vec<NodeBounds>,
    pub(super) unary: Vec<f32>,
    pub(super) unary0: Vec<f32>,
    pub(super) goal: Vec<f32>,
    /// Candidate pairs (i, j) and whether their energy is non-zero.
    pub(super) cands: Vec<(usize, usize, bool)>,
    pub(super) energy: Vec<f32>,
    /// Ego-edge costs of the objective when the planning γ differs from
    /// the model's ([`fill_plan_energy`]).
    pub(super) plan_energy: Vec<f32>,
    /// Whether the planning γ differs from the model's, so the objective
    /// uses `plan_energy` (set before the ego edges' pass).
    pub(super) plan_energy_on: bool,
    /// Per kept ego edge, K×K: 1 where the samples collide (the kernel's
    /// contacts), read when `plan_energy_on`.
    pub(super) ego_contacts: Vec<u8>,
    pub(super) factors: lbp::Factors,
    pub(super) graph: Graph,
    pub(super) n_ego_edges: usize,
    pub(super) logm: Vec<f32>,
    pub(super) logm_next: Vec<f32>,
    pub(super) lazy: lbp::LazySweep,
    pub(super) beliefs: Vec<f32>,
    pub(super) log_b0: Vec<f32>,
    pub(super) cond: Vec<f32>,
    pub(super) sets: Vec<u16>,
    pub(super) set_w: Vec<f32>,
    pub(super) set_scratch: Vec<(f32, u16)>,
    pub(super) terms: ObjectiveTerms,
    /// Per ego candidate: whether its box touches a boundary.
    pub(super) ego_off_road: Vec<bool>,
    /// Per ego candidate: the safety rules it breaks.
    pub(super) ego_unsafe: Vec<u32>,
    /// Per ego candidate: vetoed (off the road under the road veto, or
    /// breaking a safety rule).
    pub(super) ego_vetoed: Vec<bool>,
    /// The safety envelope of the request.
    pub(super) safety: SafetyContext,
    /// The stack's predicted modes of the request.
    pub(super) stack: StackModes,
    /// Per node and sample: where it came from (the sampler or a mode).
    pub(super) origin: Vec<Origin>,
    /// The validator's decision on the last answer.
    pub(super) validator: ValidatorOutcome,
    pub(super) msg_scratch: Vec<MsgScratch>,
    /// Per worker: scratch of the ego-conditioned marginals (K each).
    pub(super) cond_lq: Vec<f32>,
    pub(super) tmp: Vec<f32>,
    /// Per actor node: prediction distribution under the chosen plan.
    pub(super) pred: Vec<f32>,
    /// Per ego edge, per actor sample: the speed-up doubt δ(b)
    /// (`objective::speedup_doubt`); empty when it is off.
    pub(super) doubted: Vec<f32>,
    /// Per ego edge: the share of the interaction expected under the
    /// cavity (`ObjectiveParams::yield_doubt_cross`); empty when it is off.
    pub(super) cavity_share: Vec<f32>,
    /// Per ego edge: the speed-up doubt's slack (`objective::speedup_slack`;
    /// 0: none); empty when the doubt is off.
    pub(super) speedup_slack: Vec<f32>,
    /// Per ego edge: the actor's cavity distribution (as if it ignored the
    /// ego), len K each.
    pub(super) cavity: Vec<f32>,
    /// Approximate mode: per node and sample, 1.0 if kept, 0.0 if pruned
    /// (all 1.0 when pruning is off).
    pub(super) keep: Vec<f32>,
    /// Scratch for ranking one node's samples by unary energy.
    pub(super) prune_order: Vec<(f32, u16)>,
    /// Settled LBP stop: the previous check's total cost per candidate.
    pub(super) settle_prev: Vec<f32>,
    /// Settled LBP stop: the previous check's chosen candidate.
    pub(super) settle_chosen: usize,
    /// Per node: the stream's online estimates of its track (empty when
    /// the request has no stream state or the calibration is off).
    pub(super) online: Vec<TrackEstimate>,
}

impl Workspace {
    pub(super) fn new(threads: usize) -> Workspace {
        let k = MAX_SAMPLES;
        let t = MAX_WAYPOINTS;
        Workspace {
            frame: Frame::new(Vec2::ZERO, 0.0),
            params: ModelParams::default(),
            nodes: 0,
            inits: Vec::with_capacity(MAX_NODES),
            map: MapContext::with_capacity(MAX_NODES),
            samples: Samples::with_capacity(MAX_NODES, 100, 30),
            stage0: Samples::with_capacity(1, 1, t),
            rule: RulePlanner::new(),
            bounds: (0..MAX_NODES)
                .map(|_| NodeBounds::with_capacity(k, t))
                .collect(),
            unary: Vec::with_capacity(MAX_NODES * k),
            unary0: Vec::with_capacity(1),
            goal: Vec::with_capacity(k),
            cands: Vec::with_capacity(MAX_NODES * MAX_ACTORS / 2),
            energy: Vec::new(),
            plan_energy: Vec::new(),
            plan_energy_on: false,
            ego_contacts: Vec::new(),
            factors: lbp::Factors::default(),
            graph: Graph::with_capacity(MAX_NODES, MAX_NODES * MAX_ACTORS / 2),
            n_ego_edges: 0,
            logm: Vec::new(),
            logm_next: Vec::new(),
            lazy: lbp::LazySweep::with_capacity(MAX_NODES, MAX_NODES * (MAX_NODES - 1) / 2),
            beliefs: Vec::with_capacity(MAX_NODES * k),
            log_b0: Vec::with_capacity(k),
            cond: Vec::new(),
            sets: Vec::with_capacity(k * k),
            set_w: Vec::with_capacity(k * k),
            set_scratch: Vec::with_capacity(k),
            terms: ObjectiveTerms::with_capacity(k),
            ego_off_road: Vec::with_capacity(k),
            ego_unsafe: Vec::with_capacity(k),
            ego_vetoed: Vec::with_capacity(k),
            safety: SafetyContext::new(),
            stack: StackModes::new(),
            origin: Vec::with_capacity(MAX_NODES * k),
            validator: ValidatorOutcome::default(),
            msg_scratch: (0..threads.max(1)).map(|_| MsgScratch::new(k)).collect(),
            cond_lq: vec![0.0; threads.max(1) * k],
            tmp: vec![0.0; k],
            pred: Vec::with_capacity(MAX_NODES * k),
            doubted: Vec::with_capacity(MAX_ACTORS * k),
            speedup_slack: Vec::with_capacity(MAX_ACTORS),
            cavity_share: Vec::with_capacity(MAX_ACTORS),
            cavity: Vec::with_capacity(MAX_ACTORS * k),
            keep: Vec::with_capacity(MAX_NODES * k),
            prune_order: Vec::with_capacity(k),
            settle_prev: Vec::with_capacity(k),
            settle_chosen: 0,
            online: Vec::with_capacity(MAX_NODES),
        }
    }
}

// Per-thread scratch: pair energies and the unary pass's map lists.
thread_local! {
    pub(super) static PAIR_SCRATCH: RefCell<PairScratch> = RefCell::new(PairScratch::with_capacity(MAX_SAMPLES));
    pub(super) static MAP_SCRATCH: RefCell<MapScratch> = RefCell::new(MapScratch::with_capacity(
        MAX_LANES * MAX_LANE_POINTS,
        MAX_OBSTACLES,
        MAX_BOUNDARIES * MAX_BOUNDARY_POINTS,
    ));
}
