//! Shared pieces of the benchmarks: the seeded scene generator (re-exported
//! from [`rp_proto::testscene`], the one copy), the two baselines the
//! daemon is measured against — a raw iceoryx2 request-response round trip
//! with the same payload types ([`raw`]) and a Unix-domain-socket server
//! with serde + bincode framing ([`uds`]) — process helpers ([`procs`]) and
//! the latency report writer ([`report`]).

pub mod procs;
pub mod raw;
pub mod report;
pub mod uds;

pub use rp_proto::testscene::{highway_scene, with_mode, Rng, LANE_WIDTH};
