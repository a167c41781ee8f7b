//! Shared assertions.

use rp_planner::{Engine, EngineConfig};
use rp_proto::{PlanResponse, SceneSnapshot};

/// Plans `snap` in-process with the daemon's default engine configuration.
pub fn in_process(snap: &SceneSnapshot) -> Box<PlanResponse> {
    let mut engine = Engine::new(EngineConfig::default()).unwrap();
    let mut out = PlanResponse::new_boxed();
    engine.plan(snap, &mut out);
    out
}

/// The plan parts of two responses are identical (timings excluded).
pub fn assert_same_plan(daemon: &PlanResponse, local: &PlanResponse) {
    assert_eq!(daemon.status, local.status, "status");
    assert_eq!(daemon.stage, local.stage, "stage");
    assert_eq!(daemon.mode, local.mode, "mode");
    assert_eq!(daemon.stop_reason, local.stop_reason, "stop reason");
    assert_eq!(daemon.chosen_index, local.chosen_index, "chosen index");
    assert_eq!(
        daemon.lbp_iterations, local.lbp_iterations,
        "lbp iterations"
    );
    assert_eq!(daemon.cost, local.cost, "cost");
    assert_eq!(daemon.waypoints(), local.waypoints(), "waypoints");
    assert_eq!(daemon.predictions(), local.predictions(), "predictions");
    assert_eq!(
        (daemon.edges_kept, daemon.edges_total, daemon.ego_edges),
        (local.edges_kept, local.edges_total, local.ego_edges),
        "edges"
    );
}
