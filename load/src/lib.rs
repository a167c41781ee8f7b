//! The load generator behind `planner-load`, as a library so the latency
//! harness in `rp-bench` measures the daemon with exactly the same loop.
//! It drives `plannerd` through [`rp_client`] (the zero-copy loan path).
//!
//! * [`scene`]: a request template built once from a [`rp_proto::Scene`]
//!   and copied into each loaned snapshot (no allocation per request).
//! * [`stats`]: counters and HDR latency histograms (client round trip,
//!   daemon queue time, daemon compute time).
//! * [`run`]: the two load modes, ping-pong (one outstanding request, back
//!   to back) and rate (C clients, each open loop at R Hz).
//! * [`cpu`]: CPU time of this process and of the daemon.
//! * [`report`]: the human table and the JSON object.

pub mod cpu;
pub mod report;
pub mod run;
pub mod scene;
pub mod stats;

pub use report::Report;
pub use run::{ping_pong, rate, Limits, RunConfig, HARD_MAX_COUNT, HARD_MAX_DURATION};
pub use scene::Template;
pub use stats::{LatencyHist, Percentiles, RunStats};
