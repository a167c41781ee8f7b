//! Wire protocol of the reactive planner service.
//!
//! * [`wire`]: the `#[repr(C)]` shared-memory types ([`SceneSnapshot`],
//!   [`PlanResponse`]) with fixed capacities and versioned iceoryx2 type names.
//! * [`validate`](mod@validate): checks an untrusted snapshot; failures are
//!   [`Rejection`]s with a reason code, a field code and an index.
//! * [`scene`]: owned serde twins ([`Scene`], [`Plan`]) for files and
//!   in-process use.
//! * [`record`], recordings of scenes with the agents' true futures
//!   (versioned bincode-2 frames) and their reader.
//! * [`monotonic_ns`]: the shared clock of all processes on a host.

pub mod names;
pub mod record;
pub mod scene;
// The seeded bench scenes of `rp-testkit` (which depends on this crate, so
// it cannot be a dev-dependency of these unit tests): the same file,
// compiled in. It names the crate `rp_proto`.
#[cfg(test)]
extern crate self as rp_proto;
#[cfg(test)]
#[allow(dead_code)]
#[path = "../../testkit/src/scene.rs"]
mod testscene;
pub mod validate;
pub mod wire;

pub use scene::*;
pub use validate::{
    check_stamp_near, copy_validated, field, reason, validate, validate_detailed, Rejection,
    MAX_STAMP_AGE_NS, MAX_STAMP_AHEAD_NS,
};
pub use wire::*;

/// CLOCK_MONOTONIC now, in nanoseconds (the time base of stamps and deadlines).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer we pass.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
