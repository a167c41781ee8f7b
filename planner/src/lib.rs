//! The joint structured reactive planning engine ("Deep Structured Reactive
//! Planning", Liu et al.), pure computation with no IPC.
//!
//! One [`Engine`] owns a preallocated workspace and plans one snapshot at a
//! time: sample K trajectories per agent ([`sampler`]), score them with
//! actor-specific and interaction energies ([`energy`], [`geometry`]), run
//! loopy belief propagation for marginals and ego-conditioned marginals
//! ([`lbp`]), evaluate the reactive / non-reactive / interpolated objective
//! ([`objective`]) and answer with the argmin, predictions and timings,
//! honouring the request deadline with anytime stages ([`engine`]), the
//! first of which is a rule-based planner ([`rule`]).

// Numeric kernels take many scalar arguments on purpose (no struct packing
// in the inner loops) and index several parallel arrays with one counter.
#![allow(clippy::too_many_arguments, clippy::needless_range_loop)]

pub mod energy;
pub mod engine;
pub mod explain;
pub mod geometry;
pub mod interaction;
pub mod lbp;
pub mod map;
pub mod math;
pub mod objective;
pub mod params;
pub mod rule;
pub mod sampler;

pub use engine::{CostEstimates, Engine};
pub use explain::Explanation;
pub use params::{
    EngineConfig, InteractionWeights, LbpSchedule, ModelParams, ParamsError, UnaryWeights, Weights,
};
pub use rule::RuleParams;
