//! Learning the joint model's energies from recordings, as the paper
//! trains it: the ground truth inserted as a sample, the ignore-set
//! cross-entropy of the loopy-BP marginals, gradients by hand-written
//! reverse mode through the unrolled iterations, Adam.
//!
//! * [`table`]: the parameter vector θ, one entry per weight of the
//!   weights file, and the features each multiplies.
//! * [`problem`]: a recorded frame → samples + truth + features (computed
//!   once: the energies are linear in θ).
//! * [`bp`]: unrolled log-domain LBP, the loss, reverse mode.
//! * [`fit`]: loading, batches, Adam, the loss curve.
//! * [`eval`]: held-out prediction metrics.
//! * [`join`]: futures for a recorded snapshot stream from its later
//!   snapshots.

// The message kernels index several parallel arrays with one state counter.
#![allow(clippy::needless_range_loop)]

pub mod bp;
pub mod eval;
pub mod fit;
pub mod join;
pub mod problem;
pub mod table;
