//! Helpers for the integration tests: the test kit (`rp-testkit`: the real
//! `plannerd` as a child process, fixtures, seeded scenes, the counting
//! allocator) re-exported, the fuzz harness and the wire layout table.

pub mod fuzz;
pub mod layout;

pub use rp_testkit::*;
