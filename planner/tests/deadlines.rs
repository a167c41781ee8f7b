//! Deadlines inside the engine: the cost model sees what costs, a plan cut
//! at a preemption point answers with its last complete stage, and a
//! deadline too near for stage 0 still gets the cheapest safe plan.

use rp_planner::{Engine, EngineConfig, Request};
use rp_proto::*;
use std::path::Path;

fn fixture() -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/deadline_overrun_boundaries.json");
    Scene::read_json_file(&p).unwrap()
}

fn without_boundaries() -> Scene {
    let mut s = fixture();
    s.boundaries.clear();
    s
}

fn snapshot(s: &Scene, window_ns: u64) -> Box<SceneSnapshot> {
    let now = monotonic_ns();
    s.to_snapshot(now, now + window_ns).unwrap()
}

/// Stage 1's measured phases, ns.
fn stage1_ns(p: &Plan) -> u64 {
    ["sample", "unary", "ego_edges"]
        .iter()
        .map(|k| p.timings_ns[*k])
        .sum()
}

#[test]
fn the_stage1_estimate_covers_a_boundary_heavy_scene() {
    // Calibrated on the scene without boundaries (the terms it has), the
    // estimate for the boundary-heavy one must still cover its cost: the
    // boundary term is a term of its own.
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    let light = without_boundaries();
    for _ in 0..2 {
        e.plan_scene(&light, None).unwrap();
    }
    let heavy = fixture();
    let now = monotonic_ns();
    let est_light = e.estimator().stage1_ns(&snapshot(&light, 1 << 40), now);
    let est_heavy = e.estimator().stage1_ns(&snapshot(&heavy, 1 << 40), now);
    let measured = stage1_ns(&e.plan_scene(&heavy, None).unwrap());
    assert!(
        est_heavy >= measured,
        "estimate {est_heavy} ns below the measured {measured} ns"
    );
    // 2048 boundary segments: several times the same scene without them.
    assert!(est_heavy > 3 * est_light, "{est_heavy} vs {est_light}");
}

#[test]
fn a_preempted_plan_answers_with_its_last_complete_stage() {
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    let scene = without_boundaries();
    // Unhurried: stage 2.
    let full = e.plan_scene(&scene, None).unwrap();
    assert_eq!(full.stage, 2);
    let full_stage1 = stage1_ns(&full);
    // Preempted at the 4th preemption point (inside stage 1): stop now.
    let snap = snapshot(&scene, 60_000_000_000);
    let mut out = PlanResponse::new_boxed();
    let (mut calls, mut asked_at) = (0, 0u64);
    e.plan_validated_preemptible(&snap, &mut out, &mut |_, now| {
        calls += 1;
        if calls >= 4 {
            if asked_at == 0 {
                asked_at = now;
            }
            now
        } else {
            u64::MAX
        }
    });
    let returned = monotonic_ns();
    assert!(calls >= 4, "only {calls} preemption points");
    assert_eq!(out.status, status::OK);
    assert_eq!(out.stage, 0, "an incomplete stage 1 is never the answer");
    assert_eq!(out.degrade_reason, degrade_reason::STAGE1_SKIPPED);
    assert_eq!(
        out.num_waypoints as usize,
        scene.params.horizon.unwrap_or(50) as usize
    );
    // Stopped within a small part of what stage 1 takes here.
    assert!(
        returned - asked_at < full_stage1 / 4,
        "took {} ns after the stop; stage 1 takes {full_stage1} ns",
        returned - asked_at
    );
}

#[test]
fn no_time_for_stage0_gets_the_hard_stop() {
    // A margin longer than the request's window: no time left to plan,
    // but the deadline itself has not passed.
    let cfg = EngineConfig {
        margin_ns: 200_000_000,
        ..Default::default()
    };
    let mut e = Engine::new(cfg).unwrap();
    let scene = rp_testkit::scene::highway_scene(8, 1);
    let snap = snapshot(&scene, 100_000_000);
    let mut out = PlanResponse::new_boxed();
    e.plan_validated(&snap, &mut out);
    assert_eq!(out.status, status::OK);
    assert_eq!(out.stage, 0);
    assert_eq!(out.degrade_reason, degrade_reason::STAGE1_SKIPPED);
    let wps = out.waypoints();
    assert!(!wps.is_empty());
    let ego = &snap.ego.history[snap.ego.history_len as usize - 1];
    // Decelerating from the ego's state to a stop, never backwards.
    assert!(wps[0].speed <= ego.speed + 1e-3);
    for w in wps.windows(2) {
        assert!(w[1].speed <= w[0].speed && w[1].speed >= 0.0);
        let fwd = (w[1].x - w[0].x) * ego.heading.cos() + (w[1].y - w[0].y) * ego.heading.sin();
        assert!(fwd >= -1e-3);
    }
    assert!(wps.last().unwrap().speed < wps[0].speed, "braking");
}

#[test]
fn expired_means_the_deadline_had_passed_at_intake() {
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    let scene = rp_testkit::scene::highway_scene(8, 1);
    let now = monotonic_ns();
    // A 1 ms window that has already passed when planning starts.
    let snap = scene.to_snapshot(now - 2_000_000, now - 1_000_000).unwrap();
    let mut out = PlanResponse::new_boxed();
    // Taken in before its deadline: owed the cheapest safe plan, late.
    let before = Request {
        snap: &snap,
        received_ns: now - 1_500_000,
        stream: None,
    };
    e.plan_request(before, &mut out, &mut |_, _| u64::MAX);
    assert_eq!(out.status, status::OK);
    assert_eq!(
        (out.stage, out.degrade_reason),
        (0, degrade_reason::STAGE1_SKIPPED)
    );
    assert!(out.num_waypoints > 0);
    let skips = e.cost_estimates().stage1_skips;
    // Taken in after it: expired, no plan.
    let after = Request {
        snap: &snap,
        received_ns: now - 500_000,
        stream: None,
    };
    e.plan_request(after, &mut out, &mut |_, _| u64::MAX);
    assert_eq!(out.status, status::EXPIRED);
    assert_eq!(out.num_waypoints, 0);
    assert_eq!(
        e.cost_estimates().stage1_skips,
        skips,
        "an expired request is not a skip"
    );
}
