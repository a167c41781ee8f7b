//! The v2 map in the engine: boundaries are hard, the speed limit holds
//! against any goal, route progress follows the route, the previous plan
//! breaks near-ties. Checked on hand-made scenes against independent
//! geometry (not the engine's own functions).

mod common;
use common::*;
use rp_planner::{Engine, EngineConfig};
use rp_proto::*;

fn engine() -> Engine {
    Engine::new(EngineConfig::default()).unwrap()
}

fn straight_lane(limit: f32, y: f32) -> LaneSpec {
    LaneSpec::new(limit, vec![[-100.0, y], [400.0, y]])
}

/// Corners of a box (centre, heading, length, width).
fn corners(x: f32, y: f32, h: f32, l: f32, w: f32) -> [[f32; 2]; 4] {
    let (s, c) = h.sin_cos();
    let (hl, hw) = (0.5 * l, 0.5 * w);
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        .map(|(u, v)| [x + c * u - s * v, y + s * u + c * v])
}

/// Orientation of the triangle (a, b, c): > 0 counter-clockwise.
fn orient(a: [f32; 2], b: [f32; 2], c: [f32; 2]) -> f64 {
    (b[0] as f64 - a[0] as f64) * (c[1] as f64 - a[1] as f64)
        - (b[1] as f64 - a[1] as f64) * (c[0] as f64 - a[0] as f64)
}

/// Whether segments p1p2 and q1q2 properly cross (strict, with margin:
/// near-touching cases are reported as `None`).
fn segments_cross(p1: [f32; 2], p2: [f32; 2], q1: [f32; 2], q2: [f32; 2]) -> Option<bool> {
    let (d1, d2) = (orient(q1, q2, p1), orient(q1, q2, p2));
    let (d3, d4) = (orient(p1, p2, q1), orient(p1, p2, q2));
    let eps = 1e-3;
    if [d1, d2, d3, d4].iter().any(|d| d.abs() < eps) {
        return None;
    }
    Some(d1.signum() != d2.signum() && d3.signum() != d4.signum())
}

/// Whether point p lies strictly inside the convex quad (counter-clockwise).
fn inside_quad(q: &[[f32; 2]; 4], p: [f32; 2]) -> bool {
    (0..4).all(|i| orient(q[i], q[(i + 1) % 4], p) > 1e-3)
}

/// Independent box-vs-polyline contact: any box edge crosses a segment, or
/// a segment end lies inside the box. `None` when a case is too close to
/// call (touching within numerical noise).
fn box_hits_polyline(b: &[[f32; 2]; 4], line: &[[f32; 2]]) -> Option<bool> {
    let mut hit = false;
    for w in line.windows(2) {
        for i in 0..4 {
            match segments_cross(b[i], b[(i + 1) % 4], w[0], w[1]) {
                None => return None,
                Some(true) => hit = true,
                Some(false) => {}
            }
        }
        hit |= inside_quad(b, w[0]) || inside_quad(b, w[1]);
    }
    Some(hit)
}

/// A kerb corner (an island's outline) near the ego's path: every sample
/// whose box clips it at some step costs at least γ, every other sample
/// less; the plan clips nothing.
#[test]
fn clipping_a_kerb_corner_costs_a_collision() {
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 10.0), vec![]);
    s.lanes = vec![straight_lane(30.0, 0.0)];
    // A square island whose corner sits 2.2 m left of the lane centre,
    // 15 m ahead: straight samples pass it, samples drifting left clip it.
    let island = vec![[15.0, 2.2], [25.0, 4.0], [22.0, 12.0], [12.0, 10.0]];
    s.boundaries = vec![BoundarySpec {
        kind: BoundaryKind::Island,
        closed: true,
        points: island.clone(),
    }];
    let mut closed = island.clone();
    closed.push(island[0]);
    s.params.samples = Some(100);
    let (plan, ex) = engine().explain(&s).unwrap();
    // The ego's contacts cost the planner's γ (the model's γ when the
    // weights set no planning γ of their own).
    let gamma = ex.params.plan_gamma;
    let ego = &ex.nodes[0];
    let (mut hits, mut clear) = (0, 0);
    for (a, traj) in ego.samples.iter().enumerate() {
        let mut touched = Some(false);
        for st in traj {
            let b = corners(st[0], st[1], st[2], ego.length, ego.width);
            match box_hits_polyline(&b, &closed) {
                None => touched = None,
                Some(true) if touched.is_some() => touched = Some(true),
                _ => {}
            }
            if touched == Some(true) {
                break;
            }
        }
        match touched {
            Some(true) => {
                hits += 1;
                assert!(
                    ego.unary[a] >= gamma,
                    "sample {a} clips the kerb: U = {}",
                    ego.unary[a]
                );
            }
            Some(false) => {
                clear += 1;
                assert!(
                    ego.unary[a] < gamma,
                    "sample {a} is clear: U = {}",
                    ego.unary[a]
                );
            }
            None => {}
        }
    }
    assert!(hits >= 5 && clear >= 20, "hits {hits} clear {clear}");
    let chosen = &ego.samples[plan.chosen_index as usize];
    for st in chosen {
        let b = corners(st[0], st[1], st[2], ego.length, ego.width);
        assert_ne!(box_hits_polyline(&b, &closed), Some(true));
    }
}

/// The road veto: with the ego's boundary contact made nearly free, a goal
/// beyond a road edge draws the cheapest plan across it; with the veto on
/// the plan is the cheapest of the candidates that touch no boundary. The
/// dump's `off_road` flags agree with an independent box–polyline test of
/// the dumped samples.
#[test]
fn the_road_veto_keeps_the_plan_on_the_road() {
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 10.0), vec![]);
    s.lanes = vec![straight_lane(15.0, 0.0)];
    let edge = vec![[-50.0, 2.6], [100.0, 2.6]];
    s.boundaries = vec![BoundarySpec {
        kind: BoundaryKind::RoadEdge,
        closed: false,
        points: edge.clone(),
    }];
    s.goal = GoalSpec::Point { x: 30.0, y: 12.0 };
    s.params.samples = Some(64);
    let run = |veto: bool| {
        let mut cfg = EngineConfig::default();
        cfg.weights.ego.offroad = 1e-3;
        cfg.params.map.road_veto = veto;
        Engine::new(cfg).unwrap().explain(&s).unwrap()
    };
    let (_, free) = run(false);
    let (plan, ex) = run(true);
    assert!(ex.params.road_veto && !free.params.road_veto);
    // The boundary flags are geometry: the same with and without the veto.
    assert!(free
        .candidates
        .iter()
        .zip(&ex.candidates)
        .all(|(f, c)| f.off_road == c.off_road));
    let ego = &ex.nodes[0];
    let touches: Vec<Option<bool>> = ego
        .samples
        .iter()
        .map(|traj| {
            let mut t = Some(false);
            for st in traj {
                let b = corners(st[0], st[1], st[2], ego.length, ego.width);
                match box_hits_polyline(&b, &edge) {
                    Some(true) => return Some(true),
                    None => t = None,
                    _ => {}
                }
            }
            t
        })
        .collect();
    for (a, c) in ex.candidates.iter().enumerate() {
        if let Some(t) = touches[a] {
            assert_eq!(c.off_road, t, "sample {a}");
        }
    }
    // Without the veto the cheapest plan crosses the edge.
    let crossed = touches[free.chosen];
    assert_eq!(
        crossed,
        Some(true),
        "the goal draws the free plan off the road"
    );
    // With it the plan is the cheapest on the road (among the candidates
    // that keep the safety rules too).
    let chosen = plan.chosen_index as usize;
    assert!(!ex.candidates[chosen].off_road);
    let best_clean = (0..ex.candidates.len())
        .filter(|&a| !ex.candidates[a].vetoed)
        .min_by(|&x, &y| ex.candidates[x].total.total_cmp(&ex.candidates[y].total))
        .unwrap();
    assert_eq!(chosen, best_clean);
    assert!(ex.candidates[free.chosen].total < ex.candidates[chosen].total);
}

/// A lane end (a boundary across the lane) with a point goal beyond it:
/// the plan stops short of it instead of driving through.
#[test]
fn a_lane_end_is_not_driven_through() {
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 8.0), vec![]);
    s.lanes = vec![straight_lane(15.0, 0.0)];
    s.boundaries = vec![
        BoundarySpec {
            kind: BoundaryKind::LaneEnd,
            closed: false,
            points: vec![[25.0, -3.0], [25.0, 3.0]],
        },
        // Road edges on both sides, so the end cannot be driven around.
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: vec![[-100.0, 2.5], [25.0, 2.5]],
        },
        BoundarySpec {
            kind: BoundaryKind::RoadEdge,
            closed: false,
            points: vec![[-100.0, -2.5], [25.0, -2.5]],
        },
    ];
    s.goal = GoalSpec::Point { x: 200.0, y: 0.0 };
    let plan = engine().plan_scene(&s, None).unwrap();
    assert_eq!(plan.status, "ok");
    for w in &plan.waypoints {
        let b = corners(w.x, w.y, w.heading, s.ego.length, s.ego.width);
        let front = b.iter().map(|c| c[0]).fold(f32::MIN, f32::max);
        assert!(front < 25.0, "box front at {front} m at t = {}", w.t);
    }
}

/// However far and heavily weighted the goal, the plan keeps to the lane's
/// limit + 0.5 m/s (it may brake down to it when it starts faster).
#[test]
fn the_speed_limit_holds_against_an_arbitrarily_far_goal() {
    for (goal_x, w_goal) in [(300.0, 3.0), (5_000.0, 3.0), (9_000.0, 100.0)] {
        for mode in ["reactive", "nonreactive"] {
            let mut s = scene(agent(0, 0.0, 0.0, 0.0, 10.0), vec![]);
            s.lanes = vec![straight_lane(12.0, 0.0)];
            s.goal = GoalSpec::Point { x: goal_x, y: 0.0 };
            s.params.w_goal = Some(w_goal);
            s.params.mode = Some(mode.into());
            let plan = engine().plan_scene(&s, None).unwrap();
            let vmax = plan.waypoints.iter().map(|w| w.speed).fold(0.0, f32::max);
            assert!(vmax <= 12.5 + 1e-3, "{goal_x} {w_goal} {mode}: {vmax} m/s");
            // And it does not crawl: it drives near the limit.
            assert!(vmax >= 11.0, "{goal_x} {w_goal} {mode}: only {vmax} m/s");
        }
    }
    // Starting above a lower limit: braking towards it is allowed, holding
    // the speed is not.
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 16.0), vec![]);
    s.lanes = vec![straight_lane(10.0, 0.0)];
    s.goal = GoalSpec::Point { x: 5_000.0, y: 0.0 };
    let plan = engine().plan_scene(&s, None).unwrap();
    for w in &plan.waypoints {
        let allowed = (10.5f32).max(16.0 - 2.5 * w.t) + 1e-3;
        assert!(w.speed <= allowed, "{} m/s at t = {}", w.speed, w.t);
    }
}

/// A U-shaped route (east 50 m, north 10 m, back west): the goal's end
/// point is 10 m north of the ego, but progress is measured along the
/// route, so the plan drives east along it instead of cutting north.
#[test]
fn route_progress_follows_the_route_not_the_straight_line() {
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 8.0), vec![]);
    s.lanes = vec![
        LaneSpec::new(12.0, vec![[-20.0, 0.0], [50.0, 0.0]]),
        LaneSpec::new(12.0, vec![[50.0, 0.0], [55.0, 5.0], [50.0, 10.0]]),
        LaneSpec::new(12.0, vec![[50.0, 10.0], [-20.0, 10.0]]),
    ];
    s.lanes[0].successors = vec![1];
    s.lanes[1].successors = vec![2];
    s.route = vec![0, 1, 2];
    s.goal = GoalSpec::Route;
    let (plan, ex) = engine().explain(&s).unwrap();
    let last = plan.waypoints.last().unwrap();
    assert!(
        last.x > 15.0 && last.y.abs() < 1.5,
        "ends at ({}, {})",
        last.x,
        last.y
    );
    // Among the samples, goal energy falls with eastward progress along
    // lane 0 and does not reward heading north (towards the end point).
    let goal = ex.nodes[0].goal.as_ref().unwrap();
    let ego = &ex.nodes[0].samples;
    let end = |a: usize| ego[a].last().unwrap();
    let (east, north): (Vec<usize>, Vec<usize>) = (0..ego.len())
        .filter(|&a| end(a)[0] > 10.0)
        .partition(|&a| end(a)[1].abs() < 1.0);
    let best_north = north.iter().map(|&a| goal[a]).fold(f32::INFINITY, f32::min);
    let best_east = east.iter().map(|&a| goal[a]).fold(f32::INFINITY, f32::min);
    assert!(
        !east.is_empty() && best_east < best_north,
        "{best_east} vs {best_north}"
    );
}

/// Two near-equal candidates: with no previous plan the engine picks one;
/// handed the other as its previous plan, it keeps to that one.
#[test]
fn the_previous_plan_breaks_a_near_tie() {
    // Cruising on an empty lane: many plans are nearly as good.
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 10.0), vec![]);
    s.lanes = vec![straight_lane(15.0, 0.0)];
    let (plan, ex) = engine().explain(&s).unwrap();
    let chosen = plan.chosen_index as usize;
    let cost = |a: usize| ex.candidates[a].total;
    let ego = &ex.nodes[0].samples;
    // The runner-up whose path differs by more than 1 m somewhere.
    let far = |a: usize| {
        ego[a]
            .iter()
            .zip(&ego[chosen])
            .any(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() > 1.0)
    };
    let other = (0..ego.len())
        .filter(|&a| a != chosen && far(a))
        .min_by(|&a, &b| cost(a).total_cmp(&cost(b)))
        .unwrap();
    let gap = cost(other) - cost(chosen);
    assert!(
        gap < 0.05,
        "runner-up {other} is {gap} nats worse: no near-tie here"
    );
    // The previous plan = the runner-up, stamped 0.1 s ago: in its own
    // time, the pose at t = 0.1 (now) is the current pose and the one at
    // t = 0.1 + k·dt is the runner-up's step k.
    let mut s2 = s.clone();
    s2.prev_plan_t = -0.1;
    s2.prev_plan = std::iter::once([0.0, 0.0, 0.0, 10.0])
        .chain(ego[other].iter().copied())
        .enumerate()
        .map(|(k, st)| Waypoint {
            t: 0.1 + 0.1 * k as f32,
            x: st[0],
            y: st[1],
            heading: st[2],
            speed: st[3],
            ..Default::default()
        })
        .collect();
    let plan2 = engine().plan_scene(&s2, None).unwrap();
    let got = plan2.chosen_index as usize;
    assert_ne!(got, chosen, "the previous plan did not change the choice");
    let d_other: f32 = plan2
        .waypoints
        .iter()
        .zip(&ego[other])
        .map(|(w, p)| ((w.x - p[0]).powi(2) + (w.y - p[1]).powi(2)).sqrt())
        .fold(0.0, f32::max);
    assert!(
        d_other < 1.0,
        "new plan is {d_other} m from the previous plan"
    );
}

/// An oncoming car on its own lane, the ego's samples drifting into that
/// lane by up to 1.5 m (a side-swipe course): under the default weights
/// the car's most likely reaction under p(y_i | y_0) stays within its lane
/// plus the out-of-lane term's 0.5 m of free slack (it does not move into
/// the other lane to make room); without the term it does. (Deeper, head-on intrusions still predict an evasive swerve, as
/// it is cheaper than a certain collision; the objective then charges the
/// ego λ_c times that swerve's energy.)
#[test]
fn predicted_reactions_stay_in_their_lane() {
    let mut s = scene(
        agent(0, 0.0, 0.8, 0.08, 10.0),
        vec![agent(1, 35.0, 3.5, std::f32::consts::PI, 10.0)],
    );
    s.lanes = vec![
        LaneSpec::new(12.0, vec![[-100.0, 0.0], [300.0, 0.0]]),
        LaneSpec::new(12.0, vec![[300.0, 3.5], [-100.0, 3.5]]),
    ];
    s.goal = GoalSpec::Point { x: 40.0, y: 3.5 };
    // Largest lateral move of the most likely reaction to any drifting
    // ego sample.
    let worst_reaction = |cfg: EngineConfig| {
        let (_, ex) = Engine::new(cfg).unwrap().explain(&s).unwrap();
        let cond = ex.conditional.iter().find(|c| c.i == 1).expect("ego edge");
        let (mut worst, mut drifting) = (0.0f32, 0);
        for (a, row) in cond.p.iter().enumerate() {
            let ego_y = ex.nodes[0].samples[a]
                .iter()
                .map(|p| p[1])
                .fold(f32::MIN, f32::max);
            // Box edge 0..1.5 m into the oncoming lane (edge at 1.75).
            if !(0.75..=2.25).contains(&ego_y) {
                continue;
            }
            drifting += 1;
            let b = (0..row.len())
                .max_by(|&x, &y| row[x].total_cmp(&row[y]))
                .unwrap();
            let off = ex.nodes[1].samples[b]
                .iter()
                .map(|p| (p[1] - 3.5).abs())
                .fold(0.0, f32::max);
            worst = worst.max(off);
        }
        (worst, drifting)
    };
    // The lane's edge with half the box width, plus the energy's free
    // slack past the edge, plus 0.3 m.
    let allowed = 0.5 * DEFAULT_LANE_WIDTH_M - 0.5 * s.actors[0].width
        + rp_planner::details::energy::LANE_EDGE_SLACK_M
        + 0.3;
    let (with_term, drifting) = worst_reaction(EngineConfig::default());
    assert!(
        drifting >= 3,
        "only {drifting} ego samples drift into the lane"
    );
    assert!(
        with_term <= allowed,
        "a reaction leaves its lane by {with_term} m"
    );
    let mut cfg = EngineConfig::default();
    cfg.weights.vehicle.out_of_lane = 0.0;
    let (without, _) = worst_reaction(cfg);
    assert!(
        without > allowed,
        "without the term the car still keeps its lane ({without} m)"
    );
}

/// `explain` lists the map terms of every ego candidate; their sum is
/// exactly what they add to U_0 (checked against a run whose ego weights
/// have the map terms off), and the dump carries their parameters.
#[test]
fn explain_dumps_the_map_terms() {
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 12.0), vec![]);
    s.lanes = vec![straight_lane(12.0, 0.0)];
    s.boundaries = vec![BoundarySpec {
        kind: BoundaryKind::Kerb,
        closed: false,
        points: vec![[0.0, 2.6], [60.0, 2.6]],
    }];
    s.goal = GoalSpec::Point { x: 200.0, y: 0.0 };
    s.prev_plan = eastbound_plan_at_12(0.5);
    let (_, with) = engine().explain(&s).unwrap();
    let mut cfg = EngineConfig::default();
    let e = &mut cfg.weights.ego;
    (
        e.offroad,
        e.boundary,
        e.speed_hard,
        e.out_of_lane,
        e.consistency,
    ) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (_, without) = Engine::new(cfg).unwrap().explain(&s).unwrap();
    let mut seen = [false; 4];
    for (a, c) in with.candidates.iter().enumerate() {
        let m = c.map;
        let sum = m.offroad + m.boundary + m.speed_hard + m.out_of_lane + m.consistency;
        let diff = with.nodes[0].unary[a] - without.nodes[0].unary[a];
        assert!(
            (sum - diff).abs() <= 1e-3 * (1.0 + diff.abs()),
            "sample {a}: {sum} vs {diff}"
        );
        seen[0] |= m.offroad > 0.0;
        seen[1] |= m.boundary > 0.0;
        seen[2] |= m.speed_hard > 0.0;
        seen[3] |= m.consistency > 0.0;
    }
    assert_eq!(seen, [true; 4], "every term shows up somewhere");
    let w = rp_planner::Weights::default().ego;
    assert_eq!(with.params.ego_map_weights.offroad, w.offroad);
    assert_eq!(with.params.ego_map_weights.consistency, w.consistency);
    assert_eq!(with.params.speed_tolerance, 0.5);
}

/// A previous plan 40 m to the side of every candidate: each step's
/// deviation is capped at `consistency_cap_m` (default 8 m), so every
/// candidate pays the ego's consistency weight × 8² = 0.2 × 64 = 12.8.
#[test]
fn consistency_is_capped_per_step() {
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 12.0), vec![]);
    s.lanes = vec![straight_lane(12.0, 0.0)];
    s.prev_plan = eastbound_plan_at_12(40.0);
    let (_, ex) = engine().explain(&s).unwrap();
    assert_eq!(ex.params.consistency_cap_m, 8.0);
    let w = rp_planner::Weights::default().ego.consistency;
    for (a, c) in ex.candidates.iter().enumerate() {
        let want = w * 64.0;
        assert!(
            (c.map.consistency - want).abs() < 1e-3,
            "sample {a}: {} vs {want}",
            c.map.consistency
        );
    }
}

/// A previous plan driving east at 12 m/s along `y`, stamped now (31
/// waypoints, t = 0 … 3 s).
fn eastbound_plan_at_12(y: f32) -> Vec<Waypoint> {
    (0..31)
        .map(|k| Waypoint {
            t: 0.1 * k as f32,
            x: 12.0 * 0.1 * k as f32,
            y,
            speed: 12.0,
            ..Default::default()
        })
        .collect()
}
