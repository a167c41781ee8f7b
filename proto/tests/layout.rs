//! Pins the wire layout: sizes, alignments and field offsets are a public
//! contract (the Python mirror and C users depend on them).

use rp_proto::*;
use std::mem::{align_of, offset_of, size_of};

#[test]
fn sizes_and_alignments() {
    assert_eq!((size_of::<Pose>(), align_of::<Pose>()), (24, 8));
    assert_eq!(
        (size_of::<AgentState>(), align_of::<AgentState>()),
        (256, 8)
    );
    assert_eq!((size_of::<Point2>(), align_of::<Point2>()), (8, 4));
    assert_eq!(size_of::<Lane>(), 548);
    assert_eq!(size_of::<Boundary>(), 516);
    assert_eq!(size_of::<Route>(), 20);
    assert_eq!(size_of::<Obstacle>(), 20);
    assert_eq!(size_of::<Goal>(), 516);
    assert_eq!((size_of::<PlanParams>(), align_of::<PlanParams>()), (40, 8));
    assert_eq!(size_of::<Waypoint>(), 28);
    assert_eq!(size_of::<PreviousPlan>(), 1416);
    assert_eq!(size_of::<SceneHeader>(), 72);
    assert_eq!(
        (size_of::<PredictedMode>(), align_of::<PredictedMode>()),
        (616, 4)
    );
    assert_eq!(
        (size_of::<SceneSnapshot>(), align_of::<SceneSnapshot>()),
        (157200, 8)
    );
    assert_eq!(size_of::<CostBreakdown>(), 24);
    assert_eq!(size_of::<ActorPrediction>(), 1228);
    assert_eq!(
        (size_of::<PlanResponse>(), align_of::<PlanResponse>()),
        (80224, 8)
    );
    assert_eq!(
        (size_of::<DaemonStatus>(), align_of::<DaemonStatus>()),
        (416, 8)
    );
}

#[test]
fn field_offsets() {
    assert_eq!(offset_of!(AgentState, history_len), 5);
    assert_eq!(offset_of!(AgentState, length), 8);
    assert_eq!(offset_of!(AgentState, history), 16);
    assert_eq!(offset_of!(PlanParams, k_cond), 6);
    assert_eq!(offset_of!(PlanParams, lambda_b), 12);
    assert_eq!(offset_of!(PlanParams, seed), 32);
    assert_eq!(offset_of!(SceneHeader, deadline_ns), 32);
    assert_eq!(offset_of!(SceneHeader, flags), 40);
    assert_eq!(offset_of!(SceneHeader, num_actors), 44);
    assert_eq!(offset_of!(SceneHeader, num_boundaries), 48);
    assert_eq!(offset_of!(SceneSnapshot, params), 72);
    assert_eq!(offset_of!(SceneSnapshot, ego), 112);
    assert_eq!(offset_of!(SceneSnapshot, actors), 368);
    assert_eq!(offset_of!(SceneSnapshot, goal), 16752);
    assert_eq!(offset_of!(SceneSnapshot, lanes), 17268);
    assert_eq!(offset_of!(SceneSnapshot, obstacles), 43572);
    assert_eq!(offset_of!(SceneSnapshot, boundaries), 43892);
    assert_eq!(offset_of!(SceneSnapshot, route), 76916);
    assert_eq!(offset_of!(SceneSnapshot, prev_plan), 76936);
    assert_eq!(offset_of!(SceneSnapshot, modes), 78352);
    assert_eq!(offset_of!(SceneHeader, num_modes), 50);
    assert_eq!(offset_of!(SceneHeader, episode), 56);
    assert_eq!(offset_of!(SceneHeader, scene_time_ns), 64);
    assert_eq!(offset_of!(Lane, width), 8);
    assert_eq!(offset_of!(Lane, successors), 12);
    assert_eq!(offset_of!(Lane, predecessors), 16);
    assert_eq!(offset_of!(Lane, yield_to), 20);
    assert_eq!(offset_of!(Lane, num_yield_to), 24);
    assert_eq!(offset_of!(Lane, stop_kind), 25);
    assert_eq!(offset_of!(Lane, signal), 26);
    assert_eq!(offset_of!(Lane, stop_s), 28);
    assert_eq!(offset_of!(Lane, signal_age_s), 32);
    assert_eq!(offset_of!(Lane, points), 36);
    assert_eq!(offset_of!(PredictedMode, probability), 4);
    assert_eq!(offset_of!(PredictedMode, dt), 8);
    assert_eq!(offset_of!(PredictedMode, has_std), 12);
    assert_eq!(offset_of!(PredictedMode, points), 16);
    assert_eq!(offset_of!(PredictedMode, std), 416);
    assert_eq!(offset_of!(PreviousPlan, num_waypoints), 8);
    assert_eq!(offset_of!(PreviousPlan, waypoints), 16);
    assert_eq!(offset_of!(PlanResponse, status), 24);
    assert_eq!(offset_of!(PlanResponse, reject_reason), 28);
    assert_eq!(offset_of!(PlanResponse, lbp_iterations), 40);
    assert_eq!(offset_of!(PlanResponse, degrade_reason), 64);
    assert_eq!(offset_of!(PlanResponse, validator), 65);
    assert_eq!(offset_of!(PlanResponse, validator_rule), 66);
    assert_eq!(offset_of!(PlanResponse, violations), 68);
    assert_eq!(offset_of!(PlanResponse, skipped_estimate_ns), 72);
    assert_eq!(offset_of!(PlanResponse, stamp_ns), 80);
    assert_eq!(offset_of!(PlanResponse, stage_ns), 112);
    assert_eq!(offset_of!(PlanResponse, cost), 208);
    assert_eq!(offset_of!(PlanResponse, waypoints), 232);
    assert_eq!(offset_of!(PlanResponse, predictions), 1632);
    assert_eq!(offset_of!(ActorPrediction, from_stack), 5);
    assert_eq!(offset_of!(ActorPrediction, probability), 16);
    assert_eq!(offset_of!(ActorPrediction, trajectories), 28);
    assert_eq!(offset_of!(DaemonStatus, started_ns), 8);
    assert_eq!(offset_of!(DaemonStatus, queue_len), 96);
    assert_eq!(offset_of!(DaemonStatus, window_ns), 104);
    assert_eq!(offset_of!(DaemonStatus, max_ns), 144);
    assert_eq!(offset_of!(DaemonStatus, est_stage1_unit_ns), 152);
    assert_eq!(offset_of!(DaemonStatus, stage2_skips), 184);
    assert_eq!(offset_of!(DaemonStatus, validator_replacements), 192);
    assert_eq!(offset_of!(DaemonStatus, validator_no_safe_plan), 200);
    assert_eq!(offset_of!(DaemonStatus, online_streams), 208);
    assert_eq!(offset_of!(DaemonStatus, online_mean_responds), 220);
    assert_eq!(offset_of!(DaemonStatus, online_resets), 232);
    assert_eq!(offset_of!(DaemonStatus, weights_signals), 240);
    assert_eq!(offset_of!(DaemonStatus, weights_reloads), 248);
    assert_eq!(offset_of!(DaemonStatus, weights_rejects), 256);
    assert_eq!(offset_of!(DaemonStatus, weights_fingerprint), 264);
    assert_eq!(offset_of!(DaemonStatus, weights_loaded_ns), 272);
    assert_eq!(offset_of!(DaemonStatus, weights_from_file), 280);
    assert_eq!(offset_of!(DaemonStatus, weights_error_kind), 281);
    assert_eq!(offset_of!(DaemonStatus, weights_error), 288);
    assert_eq!(size_of::<StatusText>(), STATUS_TEXT_LEN);
}

#[test]
fn type_names_carry_the_version() {
    use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
    // SAFETY: type_name only returns the static name set by the derive.
    let (s, p) = unsafe { (SceneSnapshot::type_name(), PlanResponse::type_name()) };
    assert_eq!(s, SCENE_TYPE_NAME);
    assert_eq!(p, PLAN_TYPE_NAME);
    // SAFETY: as above.
    assert_eq!(unsafe { DaemonStatus::type_name() }, STATUS_TYPE_NAME);
    assert!(s.ends_with(&format!("v{WIRE_VERSION}")));
}
