//! Whole-engine behaviour: invariance to moving the scene, bit-identical
//! replay, degenerate scenes, hostile snapshots, and the paper's merge.

mod common;
use common::*;
use proptest::prelude::*;
use rp_planner::{Engine, EngineConfig, Weights};
use rp_proto::*;

fn engine(threads: usize) -> Engine {
    Engine::new(EngineConfig {
        threads,
        ..Default::default()
    })
    .unwrap()
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn moving_the_whole_scene_changes_nothing() {
    let mut e = engine(1);
    for name in ["lane_merge.json", "unprotected_left.json"] {
        let s = example(name);
        let base = e.plan_scene(&s, None).unwrap();
        for (th, dx, dy) in [
            (0.0, 500.0, -300.0),
            (1.3, -40.0, 75.0),
            (-2.7, 2000.0, 1500.0),
        ] {
            let moved = e.plan_scene(&transform(&s, th, dx, dy), None).unwrap();
            assert_eq!(moved.chosen_index, base.chosen_index, "{name} {th}");
            let (c0, c1) = (base.cost, moved.cost);
            for (a, b) in [
                (c0.unary, c1.unary),
                (c0.goal, c1.goal),
                (c0.interaction, c1.interaction),
                (c0.actor, c1.actor),
                (c0.total, c1.total),
            ] {
                assert!(close(a, b, 2e-3), "{name}: {a} vs {b}");
            }
            // The plan moves with the scene.
            let w0 = base.waypoints.last().unwrap();
            let w1 = moved.waypoints.last().unwrap();
            let (sn, cs) = th.sin_cos();
            assert!((cs * w0.x - sn * w0.y + dx - w1.x).abs() < 0.05);
            assert!((sn * w0.x + cs * w0.y + dy - w1.y).abs() < 0.05);
        }
    }
}

#[test]
fn same_snapshot_and_seed_give_bit_identical_plans() {
    let s = example("lane_merge.json");
    // A dense loopy scene too (parallel LBP sweeps, parallel pair energies).
    let mut dense = example("highway_cruise_32.json");
    dense.params.samples = Some(40);
    for scene in [&s, &dense] {
        let snap = scene.to_snapshot(FILE_STAMP_NS, u64::MAX / 2).unwrap();
        let mut outs = Vec::new();
        for threads in [1, 2, 1] {
            let mut e = engine(threads);
            let mut out = PlanResponse::new_boxed();
            e.plan(&snap, &mut out);
            outs.push(out);
        }
        assert_eq!(outs[0].stage, 2);
        for o in &outs[1..] {
            assert_eq!(o.chosen_index, outs[0].chosen_index);
            assert_eq!(o.waypoints(), outs[0].waypoints());
            assert_eq!(o.cost, outs[0].cost);
            assert_eq!(o.lbp_iterations, outs[0].lbp_iterations);
            assert_eq!(o.lbp_residual.to_bits(), outs[0].lbp_residual.to_bits());
            assert_eq!(o.predictions(), outs[0].predictions());
        }
    }
    // A different seed gives different samples.
    let mut s2 = s.clone();
    s2.params.seed = Some(12345);
    let mut e = engine(1);
    let a = e.plan_scene(&s, None).unwrap();
    let b = e.plan_scene(&s2, None).unwrap();
    assert_ne!(a.cost, b.cost);
}

fn assert_plans(p: &Plan) {
    assert_eq!(p.status, "ok");
    assert_eq!(p.stage, 2);
    assert_eq!(p.waypoints.len(), 30);
    for w in &p.waypoints {
        assert!(w.x.is_finite() && w.y.is_finite() && w.speed >= 0.0 && w.heading.is_finite());
    }
}

#[test]
fn degenerate_scenes_plan_normally() {
    let mut e = engine(1);
    let empty = e.plan_scene(&example("empty_road.json"), None).unwrap();
    assert_plans(&empty);
    assert_eq!(empty.edges, [0, 0, 0]);
    assert!(empty.predictions.is_empty());
    let deg = e.plan_scene(&example("degenerate.json"), None).unwrap();
    assert_plans(&deg);
    assert_eq!(deg.predictions.len(), 1);
    // Goal behind a moving ego: it still plans (and slows rather than
    // driving on at full speed).
    let mut behind = scene(agent(0, 0.0, 0.0, 0.0, 10.0), vec![]);
    behind.goal = GoalSpec::Point { x: -30.0, y: 0.0 };
    let p = e.plan_scene(&behind, None).unwrap();
    assert_plans(&p);
    assert!(p.waypoints.last().unwrap().speed < 10.0);
    // An actor with only its current pose.
    let mut one = agent(5, 20.0, 0.0, std::f32::consts::PI, 8.0);
    one.history.drain(..2);
    let p = e
        .plan_scene(&scene(agent(0, 0.0, 0.0, 0.0, 0.0), vec![one]), None)
        .unwrap();
    assert_plans(&p);
}

fn rejected(snap: &SceneSnapshot) -> (u16, u16) {
    let mut e = engine(1);
    let mut out = PlanResponse::new_boxed();
    e.plan(snap, &mut out);
    assert_eq!(out.status, status::REJECTED);
    assert_eq!(out.num_waypoints, 0);
    (out.reject_reason, out.reject_field)
}

#[test]
fn hostile_snapshots_are_rejected() {
    let good = example("lane_merge.json")
        .to_snapshot(FILE_STAMP_NS, FILE_STAMP_NS + 1_000_000_000)
        .unwrap();
    let mut s = good.clone();
    s.actors[2].history[1].y = f32::NAN;
    assert_eq!(rejected(&s), (reason::NON_FINITE, field::ACTOR_POSE_Y));
    let mut s = good.clone();
    s.ego.length = f32::INFINITY;
    assert_eq!(rejected(&s), (reason::NON_FINITE, field::EGO_LENGTH));
    let mut s = good.clone();
    s.header.num_actors = 65;
    assert_eq!(
        rejected(&s),
        (reason::OVER_CAPACITY, field::HEADER_NUM_ACTORS)
    );
    let mut s = good.clone();
    s.actors[0].width = 0.0;
    assert_eq!(rejected(&s), (reason::OUT_OF_RANGE, field::ACTOR_WIDTH));
    let mut s = good.clone();
    s.actors[0].length = -4.0;
    assert_eq!(rejected(&s), (reason::OUT_OF_RANGE, field::ACTOR_LENGTH));
    let mut s = good.clone();
    s.actors[1].history[4].speed = 120.0;
    assert_eq!(
        rejected(&s),
        (reason::OUT_OF_RANGE, field::ACTOR_POSE_SPEED)
    );
    let mut s = good.clone();
    s.actors[1].history[4].x = 12_000.0;
    assert_eq!(rejected(&s), (reason::OUT_OF_RANGE, field::ACTOR_POSE_X));
    let mut s = good.clone();
    s.header.deadline_ns = s.header.stamp_ns - 5;
    assert_eq!(
        rejected(&s),
        (reason::DEADLINE_BEFORE_STAMP, field::HEADER_DEADLINE)
    );
}

#[test]
fn expired_and_echo() {
    let mut e = engine(1);
    let mut out = PlanResponse::new_boxed();
    // Stamped long ago: its deadline has passed.
    let snap = example("lane_merge.json")
        .to_snapshot(FILE_STAMP_NS, FILE_STAMP_NS + 1000)
        .unwrap();
    e.plan(&snap, &mut out);
    assert_eq!(out.status, status::EXPIRED);
    let mut s = example("lane_merge.json");
    s.flags = flags::ECHO;
    s.seq = 77;
    let snap = s.to_snapshot(FILE_STAMP_NS, u64::MAX / 2).unwrap();
    e.plan(&snap, &mut out);
    assert_eq!((out.status, out.seq), (status::ECHO, 77));
}

#[test]
fn short_budget_degrades_to_a_lower_stage() {
    let mut e = engine(1);
    let s = example("highway_cruise_32.json");
    // Warm the cost model, then give far less than a full plan needs.
    let full = e.plan_scene(&s, None).unwrap();
    assert_eq!(full.stage, 2);
    let mut out = PlanResponse::new_boxed();
    e.plan_scene_into(&s, Some(1_000_000), &mut out).unwrap();
    assert_eq!(out.status, status::OK);
    assert!(
        out.stage < 2 || out.stop_reason == stop_reason::DEADLINE,
        "stage {}",
        out.stage
    );
    // The answer says why it is degraded; a skipped stage carries the
    // estimate that did not fit the 1 ms budget.
    assert_ne!(out.degrade_reason, degrade_reason::NONE);
    if matches!(
        out.degrade_reason,
        degrade_reason::STAGE1_SKIPPED | degrade_reason::STAGE2_SKIPPED
    ) {
        assert!(out.skipped_estimate_ns > 0);
    }
    assert_eq!(full.rejection, None);
    assert_eq!(out.num_waypoints, 30);
}

/// The paper's objective (yield doubt ε = 0, no speed-up doubt) on its
/// Fig. 1 situation, with the actors' energies weighed as the ego's own
/// (λ_c = 1). A mechanism test, so it pins λ_c: the merge is a trade that
/// λ_c decides. With the built-in weights the merge expects the
/// neighbour's yield to cost it 4.68 nats (the best lane-keeping plan:
/// 2.80) and costs the ego 12.5 nats of own, goal and interaction energy
/// (lane keeping: 19.8), so the reactive plan merges for λ_c below ≈ 3.9
/// and keeps its lane above (hand-set weights: 3.66 against 2.38–2.81,
/// between λ_c 4 and 8).
#[test]
fn reactive_merges_where_nonreactive_waits() {
    for weights in [Weights::default(), Weights::handset()] {
        let mut config = EngineConfig {
            weights,
            ..EngineConfig::default()
        };
        config.params.objective.yield_doubt = 0.0;
        config.params.objective.yield_speedup_mps = 0.0;
        // The objective's property, without the safety envelope (which
        // forbids this merge: it leaves less than the following distance
        // to the car ahead in the target lane; see
        // `the_envelope_vetoes_the_tight_merge`).
        config.params.safety.enabled = false;
        let mut e = Engine::new(config).unwrap();
        let mut s = example("lane_merge.json");
        s.params.lambda_c = Some(1.0);
        let mut r = s.clone();
        r.params.mode = Some("reactive".into());
        let mut n = s.clone();
        n.params.mode = Some("nonreactive".into());
        let pr = e.plan_scene(&r, None).unwrap();
        let pn = e.plan_scene(&n, None).unwrap();
        let yr = pr.waypoints.last().unwrap().y;
        let yn = pn.waypoints.last().unwrap().y;
        assert!(
            yr > 2.5,
            "reactive should end in the target lane (y = 3.5): {yr}"
        );
        assert!(
            yn < 1.5,
            "non-reactive should stay out of the target lane: {yn}"
        );
        // The neighbour is predicted to yield under the reactive plan.
        let neighbour = &pr.predictions[0];
        assert_eq!(neighbour.id, 1);
        // At the weights' own λ_c (12 and 16) the neighbour's yield costs
        // more than the merge gains: the reactive plan keeps its lane too.
        r.params.lambda_c = None;
        let courteous = e.plan_scene(&r, None).unwrap();
        let yc = courteous.waypoints.last().unwrap().y;
        assert!(yc < 1.5, "at the default λ_c the plan keeps its lane: {yc}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_snapshots_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..64), offsets in proptest::collection::vec(0usize..20824, 0..64), seed in any::<u64>()) {
        let s = example("unprotected_left.json");
        let mut snap = s.to_snapshot(FILE_STAMP_NS, u64::MAX / 2).unwrap();
        snap.params.seed = seed;
        snap.params.num_samples = 12;
        // SAFETY: SceneSnapshot is plain data; any byte pattern is a valid value.
        let raw = unsafe { std::slice::from_raw_parts_mut((&mut *snap as *mut SceneSnapshot).cast::<u8>(), std::mem::size_of::<SceneSnapshot>()) };
        for (b, o) in bytes.iter().zip(&offsets) {
            raw[*o] = *b;
        }
        let mut e = engine(1);
        let mut out = PlanResponse::new_boxed();
        e.plan(&snap, &mut out);
        let ok = validate(&snap).is_ok();
        prop_assert_eq!(out.status == status::REJECTED, !ok);
        if out.status == status::OK {
            for w in out.waypoints() {
                prop_assert!(w.x.is_finite() && w.y.is_finite() && w.speed >= 0.0);
            }
        }
    }
}

/// Lane keeping counts only lanes running the agent's way: an actor on the
/// oncoming lane (heading against its points) is charged as one lane width
/// off, while the same actor on a lane of its own direction is not.
#[test]
fn lane_offset_is_direction_aware() {
    let lanes = vec![
        LaneSpec::new(15.0, vec![[-200.0, 0.0], [200.0, 0.0]]),
        LaneSpec::new(15.0, vec![[200.0, 3.5], [-200.0, 3.5]]),
    ];
    let unary_of_actor = |y: f32, heading: f32| {
        let mut s = scene(
            agent(0, -60.0, 0.0, 0.0, 10.0),
            vec![agent(1, 0.0, y, heading, 10.0)],
        );
        s.lanes = lanes.clone();
        s.params.samples = Some(8);
        let (_, ex) = engine(1).explain(&s).unwrap();
        ex.nodes[1].unary[0]
    };
    let with_traffic = unary_of_actor(0.0, 0.0);
    let oncoming_right_way = unary_of_actor(3.5, std::f32::consts::PI);
    let wrong_way = unary_of_actor(3.5, 0.0);
    // Keep-speed samples on their own lane cost the same either way.
    assert!(
        close(with_traffic, oncoming_right_way, 1e-3),
        "{with_traffic} {oncoming_right_way}"
    );
    // Wrong way: 3.5 m from the nearest lane of its direction (lane
    // offset), and 3.5 − (1.75 − half box width) m beyond that lane's edge
    // (out of lane).
    let w = rp_planner::Weights::default().vehicle;
    let hw = 0.5 * scene(agent(0, 0.0, 0.0, 0.0, 1.0), vec![]).ego.width;
    let excess = 3.5
        - (0.5 * rp_proto::DEFAULT_LANE_WIDTH_M - hw)
        - rp_planner::details::energy::LANE_EDGE_SLACK_M;
    let expected = w.lane_offset * 3.5 * 3.5 + w.out_of_lane * excess * excess;
    assert!(
        close(wrong_way - with_traffic, expected, 1e-2),
        "{wrong_way} vs {with_traffic}, expected {expected}"
    );
}

/// LBP reaches its tolerance on the dense 32- and 64-actor bench scenes
/// at the default γ = 100 (~300 / ~670 loopy edges). It did not when the
/// sparse factors were accumulated in f32 from `ψ − 1` (a near-zero ψ
/// rounded to −1 and the cancelling sum kept a few messages oscillating to
/// the cap), nor at 64 actors while the bench scene put actors on
/// unavoidable collision courses (near-hard constraints on loops).
#[test]
fn lbp_converges_on_the_dense_bench_scene() {
    for n in [32, 64] {
        let scene =
            rp_testkit::scene::with_mode(rp_testkit::scene::highway_scene(n, 1), "reactive", 100);
        let mut e = engine(2);
        let plan = e.plan_scene(&scene, None).unwrap();
        assert_eq!(plan.stage, 2);
        assert_eq!(plan.lbp.stop_reason, "converged", "n {n}: {:?}", plan.lbp);
        assert!(plan.lbp.residual < 1e-3, "n {n}: {:?}", plan.lbp);
    }
}

/// The crossing actors' cavity doubt (`yield_doubt_cross`) acts on the
/// actors heading more than 60° from the ego and on no other, with the
/// share it is given, and only in the reactive objective: a hand-made
/// scene with one actor each at 0°, 50°, 70° and 180° from the ego.
#[test]
fn cavity_doubt_applies_to_crossing_actors_only() {
    let deg = std::f32::consts::PI / 180.0;
    let s = scene(
        agent(0, 0.0, 0.0, 0.0, 8.0),
        vec![
            agent(1, 12.0, 0.0, 0.0, 6.0),
            agent(2, 14.0, -8.0, 50.0 * deg, 6.0),
            agent(3, 16.0, -10.0, 70.0 * deg, 6.0),
            agent(4, 30.0, 3.5, 180.0 * deg, 8.0),
        ],
    );
    let want = |share: f32, id: u32| if id >= 3 { share } else { 0.0 };
    for share in [0.5f32, 1.0] {
        let mut cfg = EngineConfig::default();
        cfg.params.objective.yield_doubt_cross = share;
        let (_, ex) = Engine::new(cfg).unwrap().explain(&s).unwrap();
        assert_eq!(ex.params.yield_doubt_cross, share);
        assert_eq!(ex.conditional.len(), 4, "every actor has an ego edge");
        for c in &ex.conditional {
            let id = ex.nodes[c.i].id;
            assert_eq!(c.cavity_share, Some(want(share, id)), "actor {id}");
            assert!(c.cavity.is_some());
        }
    }
    // Off (with the priority cavity off too: the scene has no map, so no
    // actor has right of way anyway), or in the non-reactive objective:
    // nothing doubted, nothing dumped.
    let mut cfg = EngineConfig::default();
    cfg.params.objective.yield_doubt_cross = 0.0;
    cfg.params.objective.priority_cavity = false;
    let (_, ex) = Engine::new(cfg).unwrap().explain(&s).unwrap();
    assert!(ex.conditional.iter().all(|c| c.cavity_share.is_none()));
    let mut nr = s.clone();
    nr.params.mode = Some("nonreactive".into());
    let (_, ex) = Engine::new(EngineConfig::default())
        .unwrap()
        .explain(&nr)
        .unwrap();
    assert_eq!(ex.params.mode, "nonreactive");
    assert!(ex.conditional.iter().all(|c| c.cavity_share.is_none()));
}

/// The paper's merge of `reactive_merges_where_nonreactive_waits` squeezes
/// into a 9 m gap at 10 m/s: every candidate that ends in the target lane
/// there breaks a safety rule but one, and the envelope's plan keeps its
/// lane unless that one is the cheapest.
#[test]
fn the_envelope_vetoes_the_tight_merge() {
    let mut config = EngineConfig::default();
    config.params.objective.yield_doubt = 0.0;
    config.params.objective.yield_speedup_mps = 0.0;
    let mut e = Engine::new(config).unwrap();
    let mut s = example("lane_merge.json");
    s.params.lambda_c = Some(1.0);
    s.params.mode = Some("reactive".into());
    let (p, ex) = e.explain(&s).unwrap();
    let merging: Vec<usize> = (0..ex.candidates.len())
        .filter(|&a| ex.nodes[0].samples[a].last().unwrap()[1] > 2.5)
        .collect();
    assert!(!merging.is_empty());
    let safe: Vec<usize> = merging
        .iter()
        .copied()
        .filter(|&a| ex.candidates[a].safety.is_empty())
        .collect();
    assert!(
        safe.len() * 4 < merging.len(),
        "{} of {} merges keep the rules",
        safe.len(),
        merging.len()
    );
    let c = &ex.candidates[ex.chosen];
    assert!(c.safety.is_empty() && !c.vetoed, "{c:?}");
    assert_eq!(p.validator, "passed");
    // The chosen plan is the cheapest candidate that is not vetoed.
    let best = (0..ex.candidates.len())
        .filter(|&a| !ex.candidates[a].vetoed)
        .min_by(|&x, &y| ex.candidates[x].total.total_cmp(&ex.candidates[y].total))
        .unwrap();
    assert_eq!(ex.chosen, best);
}
