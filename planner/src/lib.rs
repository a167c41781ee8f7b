//! The joint structured reactive planning engine ("Deep Structured Reactive
//! Planning", Liu et al.), pure computation with no IPC.
//!
//! One [`Engine`] owns a preallocated workspace and plans one snapshot at a
//! time: sample K trajectories per agent, score them with actor-specific
//! and interaction energies, run loopy belief propagation for marginals and
//! ego-conditioned marginals, evaluate the reactive / non-reactive /
//! interpolated objective and answer with the argmin, predictions and
//! timings, honouring the request deadline with anytime stages, the first
//! of which is a rule-based planner.
//!
//! What a user calls is at the root: [`Engine`], [`EngineConfig`],
//! [`ModelParams`], [`Weights`] and [`Explanation`] (the dump of one
//! problem, in [`explain`]). The building blocks (sampler, energies,
//! geometry, the rule planner) are reachable under [`details`] for the
//! trainer, the benches and tests that check them against their
//! definitions; they are not a stable interface.

// Numeric kernels index several parallel arrays with one counter.
#![allow(clippy::needless_range_loop)]

mod energy;
mod engine;
pub mod explain;
mod geometry;
mod interaction;
mod lbp;
mod map;
mod math;
mod motion;
mod objective;
pub mod online;
mod params;
mod pool;
mod rule;
mod safety;
mod sampler;
mod stack;

pub use engine::{CostEstimates, Engine, Estimator, PreemptHook, Request, WorkCounts};
pub use explain::Explanation;
pub use online::{OnlineCalibration, OnlineParams};
pub use params::{
    EngineConfig, ExplicitParams, InteractionWeights, JointModelParams, LbpParams, LbpSchedule,
    LbpStop, MapParams, ModelParams, ObjectiveParams, ParamsError, RuleParams, SafetyParams,
    UnaryWeights, Weights,
};

/// The engine's building blocks, for the trainer (`rp-train`), benches and
/// tests that check them against their definitions. Not a stable
/// interface: what a planner user needs is at the crate root.
pub mod details {
    /// Per-sample energies: unaries and their features, the interaction
    /// matrix and its reference definition, sample bounds.
    pub mod energy {
        pub use crate::energy::{
            beyond_lane_end, goal_energy, interaction_matrix, interaction_matrix_kept, lane_probes,
            may_interact, pair_energy, unary_node, unary_node_features, MapContext, MapScratch,
            NodeBounds, NodeRole, PairGeom, PairScratch, PairSide, UnaryFeatures, UnaryInputs,
            LANE_DIRECTION_COS, LANE_EDGE_SLACK_M, LANE_OFFSET_CAP_M,
        };
        pub use crate::map::LaneSeg;
    }
    /// The trajectory sampler and agent start states.
    pub mod sampler {
        pub use crate::motion::AgentInit;
        pub use crate::sampler::{
            engine_node_samples, lane_follow_samples, node_seed, sample_node, Samples, CHANNELS,
        };
    }
    /// The "who reacts to whom" interaction features.
    pub mod interaction {
        pub use crate::interaction::{pair_features, PairFeatures, SamplePair};
    }
    /// Boxes, the separating-axis test, frames.
    pub mod geometry {
        pub use crate::geometry::{obb_overlap, point_segment_distance_sq, Obb};
    }
    /// The rule-based planner (stage 0 and mode `rule`).
    pub mod rule {
        pub use crate::rule::RulePlanner;
    }
    /// The ego's safety envelope and the validator's checks.
    pub mod safety {
        pub use crate::safety::rule_names;
    }
    /// A scene set up as the engine plans it ([`crate::Engine::scene_inputs`]).
    pub mod engine {
        pub use crate::engine::SceneInputs;
    }
}
