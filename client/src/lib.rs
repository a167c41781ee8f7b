//! Client library for `plannerd`, the reactive planner daemon.
//!
//! A [`PlannerClient`] talks to the daemon over an iceoryx2 `ipc`
//! request-response service (request [`SceneSnapshot`], response
//! [`PlanResponse`], both from `rp-proto`) plus two event services so that
//! neither side spins (see [`names`]):
//!
//! * [`PlannerClient::plan`]: convenience, an owned [`Scene`] in, an owned
//!   [`Plan`] out.
//! * Zero copy: [`PlannerClient::loan`] hands out a `&mut SceneSnapshot` that
//!   lives in shared memory, [`Loan::send`] returns a [`PendingPlan`], and
//!   [`PendingPlan::wait`] gives a [`Reply`] that borrows the response in
//!   shared memory. Nothing is serialised or copied on the client side.
//!
//! Responses are matched to requests by `seq` (the client stamps `seq` and
//! `client_id` into the header on send). Failures are typed
//! ([`ConnectError`], [`PlanError`]): daemon absent, daemon gone while
//! waiting, timeout, rejected (with reason codes), expired. After the daemon
//! died or restarted, the next call reconnects.
//!
//! One `PlannerClient` per thread (it is `!Sync`); many clients per process
//! and many processes per daemon are fine.
//!
//! ```no_run
//! use rp_client::PlannerClient;
//! use rp_proto::Scene;
//! use std::time::Duration;
//!
//! let scene = Scene::from_json(&std::fs::read_to_string("scene.json").unwrap()).unwrap();
//! let client = PlannerClient::connect("rp/plan").unwrap();
//! let plan = client.plan(&scene, Duration::from_millis(50)).unwrap();
//! println!("stage {} with {} waypoints", plan.stage, plan.waypoints.len());
//! ```

mod client;
mod error;

/// The service names (defined in `rp-proto` with the wire types).
pub use rp_proto::names;

pub use client::{write_minimal, ClientOptions, Loan, PendingPlan, PlannerClient, Reply};
pub use error::{ConnectError, PlanError};
pub use rp_proto::{Plan, PlanResponse, Scene, SceneSnapshot};

/// Sets the iceoryx2 log level from `IOX2_LOG_LEVEL`, or to `Error` when it
/// is unset (iceoryx2 logs process-wide; call this once in `main`).
pub fn init_iceoryx2_logging() {
    iceoryx2_log::set_log_level_from_env_or(iceoryx2_log::LogLevel::Error);
}
