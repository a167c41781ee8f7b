//! Service names derived from the planner's base service name.
//!
//! The daemon, the Rust client and the Python client must agree on these
//! (they are part of the protocol, like the wire types);
//! `client/python/reactive_planner/names.py` mirrors them.

/// Default base service name.
pub const DEFAULT_SERVICE: &str = "rp/plan";

/// Request-response service: request `SceneSnapshot`, response `PlanResponse`.
pub fn request_response(service: &str) -> String {
    service.to_string()
}

/// Event service clients notify after sending a request (the daemon
/// sleeps on its listener unless it spins).
pub fn request_event(service: &str) -> String {
    format!("{service}/request")
}

/// Per-client event service the daemon notifies when that client's response
/// is written; `client_port_id` is the iceoryx2 `UniqueClientId` value.
pub fn client_event(service: &str, client_port_id: u128) -> String {
    format!("{service}/client/{client_port_id:032x}")
}

/// Publish-subscribe service of the daemon's status counters.
pub fn status(service: &str) -> String {
    format!("{service}/status")
}
