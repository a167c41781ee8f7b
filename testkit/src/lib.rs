//! Test support for the workspace, in one crate (not published):
//!
//! * [`scene`]: the seeded highway bench scene ([`highway_scene`],
//!   [`dense_scene`], [`with_mode`]), the one generator behind every
//!   "N = 32, K = 100" figure.
//! * [`procs`]: locating sibling binaries, pinning to cores, and
//!   [`ChildGuard`], which stops and always reaps a child process.
//! * [`daemon`]: [`DaemonProc`], a real `plannerd serve` on a service of
//!   its own, with signals, restarts and its log; fixtures and helpers of
//!   the integration tests.
//! * [`alloc`]: [`CountingAllocator`], the global allocator of the
//!   "no allocation after warm-up" tests.
//! * [`csv`]: the simulator's `episodes.csv` without its wall-clock column,
//!   to compare runs.

pub mod alloc;
pub mod csv;
pub mod daemon;
pub mod procs;
pub mod scene;

pub use alloc::{mark_this_thread, CountingAllocator, Scope};
pub use daemon::*;
pub use procs::ChildGuard;
pub use scene::{dense_scene, highway_scene, with_mode, Rng, LANE_WIDTH};
