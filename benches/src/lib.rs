//! Shared pieces of the benchmarks: the seeded scene generator (re-exported
//! from [`rp_testkit::scene`], the one copy), the two baselines the
//! daemon is measured against — a raw iceoryx2 request-response round trip
//! with the same payload types ([`raw`]) and a Unix-domain-socket server
//! with serde + bincode framing ([`uds`]) — process helpers ([`procs`],
//! from the test kit) and the latency report writer ([`report`]).

pub use rp_testkit::procs;
pub mod raw;
pub mod report;
pub mod uds;

pub use rp_testkit::scene::{highway_scene, with_mode, Rng, LANE_WIDTH};

/// The latency harness's scenes (label, actors N, samples K): an empty
/// scene, N = 8 / K = 50, N = 32 / K = 100, N = 64 / K = 100.
pub const HARNESS_SCENES: [(&str, usize, u16); 4] = [
    ("empty", 0, 50),
    ("N8 K50", 8, 50),
    ("N32 K100", 32, 100),
    ("N64 K100", 64, 100),
];

/// A harness scene as the harness sends it: the seeded highway scene with
/// `n` actors, reactive objective, `k` samples per agent.
pub fn harness_scene(n: usize, k: u16) -> rp_proto::Scene {
    with_mode(highway_scene(n, 1), "reactive", k)
}
