//! The rule-based planner (mode `rule`, the engine's stage 0) on
//! hand-made scenes, checked with geometry written here, not the planner's
//! own: it keeps to its side of a two-way road, never plans past the
//! drivable area or above the limit, brakes for a stopped car in its lane
//! (and not for one beside it), yields at a merge when the gap is too
//! small (and merges when it is not), and a degraded answer is its plan.

mod common;
use common::*;
use rp_planner::{Engine, EngineConfig};
use rp_proto::*;

fn engine() -> Engine {
    Engine::new(EngineConfig::default()).unwrap()
}

fn rule(mut s: Scene) -> Plan {
    s.params.mode = Some("rule".into());
    let p = engine().plan_scene(&s, None).unwrap();
    assert_eq!(
        (p.status.as_str(), p.stage, p.mode.as_str()),
        ("ok", 0, "rule")
    );
    assert_eq!(p.degrade_reason, "none", "a rule plan is not degraded");
    assert!(!p.degraded());
    p
}

/// A polyline resampled at even spacing, 2 m or as fine as 60 points
/// allow (maps come as dense centrelines; a lane path is cut by whole
/// segments).
fn dense(pts: Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    let len: f32 = pts
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum();
    let step = (len / 60.0).max(2.0);
    let mut out = vec![pts[0]];
    for w in pts.windows(2) {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let n = ((dx * dx + dy * dy).sqrt() / step).floor().max(1.0) as usize;
        for i in 1..=n {
            let u = i as f32 / n as f32;
            out.push([w[0][0] + u * dx, w[0][1] + u * dy]);
        }
    }
    out
}

/// Corners of a box (centre, heading, length, width).
fn corners(x: f32, y: f32, h: f32, l: f32, w: f32) -> [[f32; 2]; 4] {
    let (s, c) = h.sin_cos();
    let (hl, hw) = (0.5 * l, 0.5 * w);
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        .map(|(u, v)| [x + c * u - s * v, y + s * u + c * v])
}

/// Separating-axis overlap of two boxes given by their corners.
fn boxes_overlap(a: &[[f32; 2]; 4], b: &[[f32; 2]; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..4 {
            let (p, q) = (poly[i], poly[(i + 1) % 4]);
            let n = [q[1] - p[1], p[0] - q[0]];
            let proj = |c: &[[f32; 2]; 4]| {
                c.iter()
                    .map(|v| v[0] * n[0] + v[1] * n[1])
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
    }
    true
}

/// A two-lane two-way road curving left on a circle of radius `r` about
/// (0, r): the ego's lane (index 0, counter-clockwise) at radius r, the
/// oncoming lane (index 1) at r − 3.5, road edges at r + 1.75 and
/// r − 5.25. Returns the scene with the ego at the origin heading +x.
fn curved_two_way(r: f32, v: f32, limit: f32) -> Scene {
    let arc = |rad: f32, rev: bool| -> Vec<[f32; 2]> {
        let mut pts: Vec<[f32; 2]> = (0..=60)
            .map(|i| {
                let a = -std::f32::consts::FRAC_PI_2 - 0.3 + i as f32 * 0.03;
                [rad * a.cos(), r + rad * a.sin()]
            })
            .collect();
        if rev {
            pts.reverse();
        }
        pts
    };
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, v), vec![]);
    s.lanes = vec![
        LaneSpec::new(limit, arc(r, false)),
        LaneSpec::new(limit, arc(r - 3.5, true)),
    ];
    s.boundaries = vec![
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: arc(r + 1.75, false),
        },
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: arc(r - 5.25, false),
        },
    ];
    s.route = vec![0];
    s.goal = GoalSpec::Route;
    s
}

/// Signed offset of (x, y) from the circle of radius `rad` about (0, r),
/// positive towards the centre (the ego's left on a left-hand curve).
fn offset_from_circle(x: f32, y: f32, r: f32, rad: f32) -> f32 {
    rad - (x * x + (y - r) * (y - r)).sqrt()
}

#[test]
fn keeps_to_its_side_of_a_curving_two_way_road() {
    let r = 80.0;
    for (v, y0) in [(12.0, 0.0), (12.0, 0.7), (6.0, -0.5)] {
        let mut s = curved_two_way(r, v, 14.0);
        // Start off the centreline (towards the oncoming lane for y0 > 0),
        // with oncoming traffic and a slow leader tempting an overtake.
        s.ego = agent(0, 0.0, y0, 0.0, v);
        let on = |a: f32, rad: f32, h: f32, v: f32, id: u32| {
            agent(id, rad * a.cos(), r + rad * a.sin(), h, v)
        };
        let a0 = -std::f32::consts::FRAC_PI_2;
        s.actors = vec![
            on(a0 + 0.5, r - 3.5, 0.5 + std::f32::consts::PI, 12.0, 1),
            on(a0 + 0.25, r, 0.25, 4.0, 2),
        ];
        let p = rule(s.clone());
        assert_eq!(p.waypoints.len(), 30);
        for w in &p.waypoints {
            let d = offset_from_circle(w.x, w.y, r, r);
            // Within the own lane: centre at most 1 m (the largest
            // proposal offset) + the start's offset fading, and never past
            // the lane's left edge (1.75 m) into the oncoming lane with any
            // part of the box's centre line.
            assert!(
                d < 1.75 - 0.5,
                "{v} {y0}: {d} m left of the lane centre at {w:?}"
            );
            assert!(d > -1.75 + 0.5, "{v} {y0}: {d} m right of the lane centre");
            let c = corners(w.x, w.y, w.heading, 4.5, 2.0);
            for q in c {
                // The edge is drawn as chords of the circle (sagitta 9 mm).
                let outer = offset_from_circle(q[0], q[1], r, r + 1.75);
                assert!(outer > -0.01, "box crosses the outer road edge: {q:?}");
            }
        }
        // The leader at 4 m/s is followed, not overtaken.
        let last = p.waypoints.last().unwrap();
        let lead_angle = a0 + 0.25 + 4.0 * 3.0 / r;
        let lead = [r * lead_angle.cos(), r + r * lead_angle.sin()];
        let ahead =
            (lead[0] - last.x) * last.heading.cos() + (lead[1] - last.y) * last.heading.sin();
        assert!(
            ahead > 4.5,
            "{v} {y0}: the leader is {ahead} m ahead at the end"
        );
    }
}

/// A straight 3.5 m lane at y = 0 with road edges at ±`edge` (and, if
/// given, a kerb corner poking into the lane from the left at x = 30).
fn narrow_road(edge: f32, limit: f32, kerb: bool) -> Scene {
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 10.0), vec![]);
    s.lanes = vec![LaneSpec::new(
        limit,
        dense(vec![[-50.0, 0.0], [300.0, 0.0]]),
    )];
    s.boundaries = vec![
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: vec![[-50.0, edge], [300.0, edge]],
        },
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: vec![[-50.0, -edge], [300.0, -edge]],
        },
    ];
    if kerb {
        s.boundaries.push(BoundarySpec {
            kind: BoundaryKind::Island,
            closed: true,
            points: vec![[28.0, edge], [32.0, 1.3], [36.0, edge]],
        });
    }
    s.route = vec![0];
    s.goal = GoalSpec::Route;
    s
}

#[test]
fn never_plans_past_the_drivable_area_or_above_the_limit() {
    let tol = rp_planner::ModelParams::default().map.speed_tolerance;
    let mut checked = 0;
    for (i, &(edge, limit, kerb)) in [
        (2.1f32, 10.0f32, false),
        (2.6, 15.0, true),
        (3.0, 8.0, true),
    ]
    .iter()
    .enumerate()
    {
        for v in [0.0f32, 5.0, limit - 0.5, limit + 2.0] {
            for y0 in [-0.3f32, 0.0, 0.4] {
                let mut s = narrow_road(edge, limit, kerb);
                s.ego = agent(0, 0.0, y0, 0.02 * (i as f32 - 1.0), v);
                // A car ahead at the limit and one far ahead standing.
                s.actors = vec![
                    agent(1, 40.0, 0.0, 0.0, limit),
                    agent(2, 140.0, 0.0, 0.0, 0.0),
                ];
                let p = rule(s.clone());
                let mut prev_v = v;
                for w in &p.waypoints {
                    let c = corners(w.x, w.y, w.heading, 4.5, 2.0);
                    for q in c {
                        assert!(
                            q[1].abs() < edge,
                            "edge {edge} v {v} y0 {y0}: corner {q:?} past the road edge"
                        );
                        if kerb {
                            // The kerb triangle's lower corner (32, 1.3): no
                            // box corner beyond the line joining it to the
                            // edge ends, while beside it.
                            let inside_tri = q[0] > 28.0
                                && q[0] < 36.0
                                && q[1] > 1.3 + (edge - 1.3) * ((q[0] - 32.0).abs() / 4.0);
                            assert!(!inside_tri, "corner {q:?} inside the kerb");
                        }
                    }
                    // At or under the limit, or slowing down towards it.
                    assert!(
                        w.speed <= limit + tol + 1e-3 || w.speed < prev_v,
                        "edge {edge} v {v}: {} m/s at t = {} (limit {limit})",
                        w.speed,
                        w.t
                    );
                    prev_v = w.speed;
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 3 * 4 * 3 * 30);
}

#[test]
fn brakes_for_a_stopped_car_in_its_lane_and_not_for_one_beside_it() {
    let two_lanes = |actors: Vec<Agent>| {
        let mut s = scene(agent(0, 0.0, 0.0, 0.0, 15.0), actors);
        s.lanes = vec![
            LaneSpec::new(15.0, dense(vec![[-50.0, 0.0], [300.0, 0.0]])),
            LaneSpec::new(15.0, dense(vec![[-50.0, 3.5], [300.0, 3.5]])),
        ];
        s.route = vec![0];
        s.goal = GoalSpec::Route;
        s
    };
    // Stopped 35 m ahead in the own lane: comfortable braking stops short.
    let p = rule(two_lanes(vec![agent(1, 35.0, 0.0, 0.0, 0.0)]));
    let car = corners(35.0, 0.0, 0.0, 4.5, 2.0);
    assert!(p.waypoints[0].accel < -1.0, "{:?}", p.waypoints[0]);
    let last = p.waypoints.last().unwrap();
    assert!(last.speed < 6.0, "still {} m/s", last.speed);
    for w in &p.waypoints {
        assert!(!boxes_overlap(
            &corners(w.x, w.y, w.heading, 4.5, 2.0),
            &car
        ));
    }
    // The same car in the next lane: the ego drives on at its speed.
    let q = rule(two_lanes(vec![agent(1, 35.0, 3.5, 0.0, 0.0)]));
    for w in &q.waypoints {
        assert!(w.speed > 14.5, "braked for a car beside the lane: {w:?}");
    }
    // Nothing at all: the same.
    let e = rule(two_lanes(vec![]));
    assert!(e.waypoints.last().unwrap().x > 44.0);
}

/// An on-ramp (lane 0, y = −4) that merges (lane 1) into the main road's
/// right lane (lane 3 after x = 30; lane 2 before it), limit 15 m/s, road
/// edges at y = 2 and along the ramp's right side.
fn merge_scene(actor_x: f32, actor_v: f32) -> Scene {
    let mut s = scene(
        agent(0, -20.0, -4.0, 0.0, 12.0),
        vec![agent(1, actor_x, 0.0, 0.0, actor_v)],
    );
    let mut ramp = LaneSpec::new(15.0, dense(vec![[-100.0, -4.0], [0.0, -4.0]]));
    ramp.successors = vec![1];
    let mut merge = LaneSpec::new(15.0, dense(vec![[0.0, -4.0], [15.0, -3.0], [30.0, 0.0]]));
    merge.successors = vec![3];
    let mut main_a = LaneSpec::new(15.0, dense(vec![[-90.0, 0.0], [30.0, 0.0]]));
    main_a.successors = vec![3];
    let main_b = LaneSpec::new(15.0, dense(vec![[30.0, 0.0], [150.0, 0.0]]));
    s.lanes = vec![ramp, merge, main_a, main_b];
    s.boundaries = vec![
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: vec![[-200.0, 2.0], [400.0, 2.0]],
        },
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: vec![[-150.0, -6.0], [10.0, -6.0], [40.0, -2.0], [400.0, -2.0]],
        },
    ];
    s.route = vec![0, 1, 3];
    s.goal = GoalSpec::Route;
    s
}

#[test]
fn yields_at_a_merge_when_the_gap_is_too_small() {
    // The main-lane car is beside the ego at the limit: there is no room
    // to merge in front of it within the ramp.
    let (ax, av) = (-20.0f32, 15.0f32);
    let p = rule(merge_scene(ax, av));
    for w in &p.waypoints {
        let actor = corners(ax + av * w.t, 0.0, 0.0, 4.5, 2.0);
        let ego = corners(w.x, w.y, w.heading, 4.5, 2.0);
        assert!(!boxes_overlap(&ego, &actor), "collides at t = {}", w.t);
        // Wherever the ego's box reaches into the main lane (y > −1), it is
        // behind the car.
        if ego.iter().any(|c| c[1] > -1.0) {
            assert!(
                w.x + 2.25 < ax + av * w.t - 2.25,
                "merged beside or ahead of the car at t = {}: ego x {} car x {}",
                w.t,
                w.x,
                ax + av * w.t
            );
        }
    }
    let last = p.waypoints.last().unwrap();
    assert!(last.speed <= av, "{}", last.speed);
    // With the car 60 m back the gap is ample: the ego drives on and
    // merges (it is on the merge lane at the end, not stopping; the merge
    // lane's bends cap its speed through the lateral-acceleration limit).
    let q = rule(merge_scene(-80.0, 15.0));
    let last = q.waypoints.last().unwrap();
    assert!(last.speed >= 6.0, "slowed with an ample gap: {last:?}");
    assert!(last.x > 0.0, "{last:?}");
}

#[test]
fn a_degraded_answer_is_the_rule_plan() {
    let scene = example("lane_merge.json");
    let mut e = Engine::new(EngineConfig {
        margin_ns: 0,
        ..EngineConfig::default()
    })
    .unwrap();
    // Stage 1 of this scene is estimated at several ms: a 2 ms budget
    // leaves stage 0 only.
    let degraded = e.plan_scene(&scene, Some(2_000_000)).unwrap();
    assert_eq!(
        (degraded.stage, degraded.degrade_reason.as_str()),
        (0, "stage1_skipped_for_time")
    );
    let mut r = scene.clone();
    r.params.mode = Some("rule".into());
    let alone = engine().plan_scene(&r, None).unwrap();
    assert_eq!(degraded.waypoints, alone.waypoints);
    assert_eq!(degraded.chosen_index, alone.chosen_index);
    assert_eq!(degraded.cost, alone.cost);
    // The cost fields are the model's energies of that plan.
    let c = degraded.cost;
    assert!((c.total - (c.unary + c.goal + c.interaction)).abs() < 1e-3 * c.total.abs().max(1.0));
    assert!(c.total.is_finite());
}

#[test]
fn rule_mode_on_degenerate_and_empty_scenes() {
    for name in [
        "degenerate.json",
        "empty_road.json",
        "unprotected_left.json",
        "highway_cruise_32.json",
    ] {
        let mut s = example(name);
        s.params.mode = Some("rule".into());
        let p = engine().plan_scene(&s, None).unwrap();
        assert_eq!(p.status, "ok", "{name}");
        assert!(
            p.waypoints
                .iter()
                .all(|w| w.x.is_finite() && w.speed >= 0.0),
            "{name}"
        );
    }
    // No lanes, no map: a plan all the same, and a stopped car ahead is
    // still avoided.
    let s = scene(
        agent(0, 0.0, 0.0, 0.0, 10.0),
        vec![agent(1, 25.0, 0.0, 0.0, 0.0)],
    );
    let p = rule(s);
    let car = corners(25.0, 0.0, 0.0, 4.5, 2.0);
    for w in &p.waypoints {
        assert!(
            !boxes_overlap(&corners(w.x, w.y, w.heading, 4.5, 2.0), &car),
            "{w:?}"
        );
    }
}

#[test]
fn explain_says_rule_mode_has_no_joint_model() {
    let mut s = example("lane_merge.json");
    s.params.mode = Some("rule".into());
    let err = engine().explain(&s).unwrap_err();
    assert_eq!(
        (err.reason, err.field),
        (reason::UNSUPPORTED, field::PARAMS_MODE)
    );
}
