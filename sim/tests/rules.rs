//! Right of way and traffic lights on hand-made worlds: actors queue at
//! red, decide at amber, give way by gap acceptance and keep the junction
//! box clear; the episode metrics forced brakes, red violations,
//! standstill gap and validator replacements on scripted egos; the scene
//! carries the rules; the predictor stand-ins' modes against the truth.

use rp_proto::{Plan, Scene, SignalState, StopKind, Waypoint};
use rp_sim::backend::Scripted;
use rp_sim::episode::{
    build_scene, overrides, run_episode, run_episode_observed, EpisodeResult, SimOptions, Variant,
    Watch,
};
use rp_sim::eval::Report;
use rp_sim::geom::V2;
use rp_sim::predictor::{Predictor, ORACLE_PROBS};
use rp_sim::scenario::{
    map_templates, ActorInit, ActorParams, EgoDef, GapDef, GoalDef, LaneDef, LaneRef, PhaseDef,
    Scenario, SignalDef, StopLineDef, Template,
};
use rp_sim::world::{Cause, Hold, World};

fn lane(name: &str, from: [f64; 2], to: [f64; 2]) -> LaneDef {
    LaneDef {
        name: name.into(),
        speed_limit: 10.0,
        width: 3.5,
        points: vec![from, to],
        arc: None,
        bezier: None,
        traffic_only: false,
        yield_to: vec![],
        stop_line: None,
        signal_group: None,
    }
}

fn params(desired: f64) -> ActorParams {
    ActorParams {
        desired_speed: desired,
        headway_s: 1.0,
        min_gap_m: 2.0,
        max_accel: 1.5,
        comfort_decel: 2.0,
        max_decel: 8.0,
        detection_range_m: 40.0,
        politeness: 0.0,
        reaction_delay_steps: 0,
        late_reactor: false,
    }
}

fn actor(lane: &str, s: f64, speed: f64, desired: f64) -> ActorInit {
    ActorInit {
        lane: lane.into(),
        s,
        speed,
        length: 4.6,
        width: 1.9,
        params: params(desired),
        population: Default::default(),
    }
}

fn signal_line(s: f64, group: &str) -> Option<StopLineDef> {
    Some(StopLineDef {
        kind: StopKind::Signal,
        s: Some(s),
        group: Some(group.into()),
        box_m: None,
    })
}

/// Group `a` red for `red_s`, then green for 30 s, amber 3 s.
fn lights(red_s: f64) -> SignalDef {
    SignalDef {
        phases: vec![
            PhaseDef {
                duration_s: red_s,
                green: vec!["b".into()],
                protected: vec![],
                amber: vec![],
            },
            PhaseDef {
                duration_s: 30.0,
                green: vec!["a".into()],
                protected: vec![],
                amber: vec![],
            },
            PhaseDef {
                duration_s: 3.0,
                green: vec![],
                protected: vec![],
                amber: vec!["a".into()],
            },
        ],
        offset_s: None,
    }
}

/// Lane `main` along y = 0 from x = 0 to 400, the ego on lane `ego` at
/// y = -30 (out of everyone's way unless a test moves it), at x = `ego_s`.
fn world_sc(lanes: Vec<LaneDef>, actors: Vec<ActorInit>, signal: Option<SignalDef>) -> Scenario {
    Scenario {
        template: "hand-made".into(),
        seed: 7,
        timer_s: 60.0,
        lanes,
        obstacles: vec![],
        boundaries: vec![],
        ego: EgoDef {
            route: vec!["ego".into()],
            s: 20.0,
            speed: 0.0,
            length: 4.6,
            width: 1.9,
            gap: GapDef {
                conflict_lanes: vec![],
                conflict_s: 0.0,
                commit_s: 0.0,
                critical_gap_s: 1.0,
                min_lead_gap_m: 0.0,
                rolling: false,
            },
        },
        goal: GoalDef::Point {
            x: 10_000.0,
            y: 0.0,
            radius_m: 1.0,
        },
        actors,
        signal,
        signal_offset_s: 0.0,
        traffic: Default::default(),
    }
}

fn steps(w: &mut World, n: usize) {
    for _ in 0..n {
        w.step_actors();
    }
}

fn front(w: &World, i: usize) -> f64 {
    w.actors[i].s + w.actors[i].veh.length / 2.0
}

#[test]
fn actors_queue_at_red_and_leave_at_green() {
    let mut main = lane("main", [0.0, 0.0], [400.0, 0.0]);
    main.stop_line = signal_line(150.0, "a");
    let sc = world_sc(
        vec![main, lane("ego", [0.0, -30.0], [400.0, -30.0])],
        vec![
            actor("main", 60.0, 10.0, 10.0),
            actor("main", 75.0, 10.0, 10.0),
            actor("main", 90.0, 10.0, 10.0),
        ],
        Some(lights(25.0)),
    );
    let mut w = World::new(&sc).unwrap();
    assert_eq!(w.lane_signal(0), Some((SignalState::Red, false)));
    steps(&mut w, 240); // 24 s of red
    let first = 2; // the one furthest along
    assert!(front(&w, first) <= 150.0, "{}", front(&w, first));
    assert!(
        front(&w, first) > 146.0,
        "stops at the line: {}",
        front(&w, first)
    );
    for i in 0..3 {
        assert!(w.actors[i].veh.pose.speed < 0.1, "actor {i} stands");
    }
    // Queued bumper to bumper with room.
    for i in 0..2 {
        let gap = (w.actors[i + 1].s - w.actors[i + 1].veh.length / 2.0) - front(&w, i);
        assert!(gap > 1.0 && gap < 4.0, "gap {i}: {gap}");
    }
    assert_eq!(w.actors[first].cause, Cause::Hold(Hold::Signal));
    // Green from 25 s: all three cross within 12 s.
    steps(&mut w, 130);
    assert_eq!(w.lane_signal(0), Some((SignalState::Green, false)));
    for i in 0..3 {
        assert!(front(&w, i) > 155.0, "actor {i} crossed: {}", front(&w, i));
    }
}

#[test]
fn at_amber_an_actor_stops_when_it_can_stop_comfortably_and_goes_when_not() {
    let mut main = lane("main", [0.0, 0.0], [400.0, 0.0]);
    main.stop_line = signal_line(150.0, "a");
    // Amber from t = 0 (offset: 1 s before the end of the 30 s green is
    // still green, so start at the amber itself).
    let mut sc = world_sc(
        vec![main, lane("ego", [0.0, -30.0], [400.0, -30.0])],
        // Front 6 m before the line at 10 m/s (needs 8.3 m/s²) and 60 m
        // before it (0.8 m/s²).
        vec![
            actor("main", 141.7, 10.0, 10.0),
            actor("main", 87.7, 10.0, 10.0),
        ],
        Some(lights(25.0)),
    );
    sc.signal_offset_s = 55.0;
    let mut w = World::new(&sc).unwrap();
    assert_eq!(w.lane_signal(0), Some((SignalState::Amber, false)));
    steps(&mut w, 150);
    assert!(front(&w, 0) > 170.0, "the near one went on");
    assert!(
        front(&w, 1) <= 150.0 && front(&w, 1) > 145.0,
        "{}",
        front(&w, 1)
    );
    assert!(w.actors[1].veh.pose.speed < 0.1);
}

/// A side lane crossing `main` at x = 100 with a give-way line 6 m before.
fn crossing(main_actor: Option<ActorInit>) -> Scenario {
    let mut side = lane("side", [100.0, -100.0], [100.0, 100.0]);
    side.yield_to = vec![LaneRef::Name("main".into())];
    side.stop_line = Some(StopLineDef {
        kind: StopKind::Yield,
        s: Some(94.0),
        group: None,
        box_m: None,
    });
    let mut actors = vec![actor("side", 60.0, 8.0, 8.0)];
    actors.extend(main_actor);
    world_sc(
        vec![
            lane("main", [-200.0, 0.0], [400.0, 0.0]),
            side,
            lane("ego", [0.0, -300.0], [400.0, -300.0]),
        ],
        actors,
        None,
    )
}

#[test]
fn a_yielding_actor_gives_way_to_an_approaching_vehicle_then_goes() {
    // Main-road actor reaches the crossing (x = 100) in ≈ 4.5 s.
    let mut w = World::new(&crossing(Some(actor("main", 255.0, 10.0, 10.0)))).unwrap();
    assert_eq!(w.lanes[1].conflicts.len(), 1);
    assert!((w.lanes[1].conflicts[0].s_self - 100.0).abs() < 1.0);
    let mut min_front = f64::MAX;
    let mut held = false;
    for _ in 0..60 {
        w.step_actors();
        // While the main actor has not passed, the side actor stays
        // behind its line.
        if w.actors[1].s < 100.0 + 6.0 {
            assert!(
                front(&w, 0) <= 94.5,
                "entered before the gap: {}",
                front(&w, 0)
            );
        }
        held |= w.actors[0].cause == Cause::Hold(Hold::GiveWay(2));
        min_front = min_front.min(front(&w, 0));
    }
    assert!(held, "gave way to actor 1 (vehicle 2)");
    steps(&mut w, 100);
    assert!(front(&w, 0) > 110.0, "went once clear: {}", front(&w, 0));
    // Without traffic it does not stop at a give-way line.
    let mut w = World::new(&crossing(None)).unwrap();
    let mut slowest = f64::MAX;
    for _ in 0..80 {
        w.step_actors();
        slowest = slowest.min(w.actors[0].veh.pose.speed);
    }
    assert!(slowest > 7.0, "{slowest}");
    assert!(front(&w, 0) > 110.0);
}

#[test]
fn an_actor_does_not_enter_the_box_without_room_beyond_it() {
    let mut main = lane("main", [0.0, 0.0], [400.0, 0.0]);
    main.stop_line = signal_line(150.0, "a");
    // Green; a standing car 8 m past the line (inside the 12 m box + room).
    let mut sc = world_sc(
        vec![main, lane("ego", [0.0, -30.0], [400.0, -30.0])],
        vec![
            actor("main", 100.0, 8.0, 8.0),
            actor("main", 163.0, 0.0, 0.01),
        ],
        Some(lights(25.0)),
    );
    sc.signal_offset_s = 26.0;
    let mut w = World::new(&sc).unwrap();
    assert_eq!(w.lane_signal(0).unwrap().0, SignalState::Green);
    steps(&mut w, 150);
    assert!(front(&w, 0) <= 150.5, "{}", front(&w, 0));
    assert!(w.actors[0].veh.pose.speed < 0.1);
    assert_eq!(w.actors[0].cause, Cause::Hold(Hold::Box));
}

// ---- metrics on scripted egos -------------------------------------------

fn empty_plan() -> Plan {
    serde_json::from_value(serde_json::json!({
        "seq": 0, "client_id": 0, "status": "ok", "stage": 2, "mode": "reactive",
        "chosen_index": 0, "num_samples": 1, "k_cond": 1, "waypoints": [],
        "cost": {"unary": 0.0, "goal": 0.0, "interaction": 0.0, "actor": 0.0, "total": 0.0},
        "lbp": {"iterations": 0, "residual": 0.0, "stop_reason": "not_run"},
        "edges": [0, 0, 0], "timings_ns": {}, "daemon_ns": [0, 0, 0], "predictions": []
    }))
    .unwrap()
}

/// A plan along +x whose speed changes by `dv` per step (never below 0,
/// never above `vmax`).
fn along_x(scene: &Scene, dv: f32, vmax: f32) -> Plan {
    let now = *scene.ego.history.last().unwrap();
    let mut plan = empty_plan();
    let (mut x, mut v) = (now.x, now.speed);
    plan.waypoints = (1..=30)
        .map(|k| {
            let v1 = (v + dv).clamp(0.0, vmax);
            x += (v + v1) / 2.0 * 0.1;
            v = v1;
            Waypoint {
                t: 0.1 * k as f32,
                x,
                y: now.y,
                heading: 0.0,
                speed: v,
                accel: 0.0,
                curvature: 0.0,
            }
        })
        .collect();
    plan
}

/// The ego on lane `road` (y = 0) at x = `ego_x`, `speed`.
fn ego_road(ego_x: f64, speed: f64, actors: Vec<ActorInit>, signal: Option<SignalDef>) -> Scenario {
    let mut road = lane("road", [0.0, 0.0], [600.0, 0.0]);
    if signal.is_some() {
        road.stop_line = signal_line(200.0, "a");
    }
    let mut sc = world_sc(vec![road], actors, signal);
    sc.ego.route = vec!["road".into()];
    sc.ego.s = ego_x;
    sc.ego.speed = speed;
    sc.timer_s = 12.0;
    sc
}

fn run(sc: &Scenario, f: impl FnMut(&Scene) -> Plan) -> EpisodeResult {
    let mut b = Scripted(f);
    run_episode(
        sc,
        Variant::Reactive,
        Some(&mut b),
        &SimOptions::default(),
        None,
    )
    .unwrap()
}

#[test]
fn running_a_red_counts_and_stopping_does_not() {
    // Red for the whole episode; the ego's front is 40 m before the line.
    let sc = ego_road(157.7, 10.0, vec![], Some(lights(60.0)));
    let ran = run(&sc, |s| along_x(s, 0.0, 10.0));
    assert_eq!(ran.red_violations, 1);
    let stopped = run(&sc, |s| along_x(s, -0.3, 10.0));
    assert_eq!(stopped.red_violations, 0);
    // Green all along: no violation.
    let mut green = sc.clone();
    green.signal_offset_s = 61.0;
    assert_eq!(run(&green, |s| along_x(s, 0.0, 10.0)).red_violations, 0);
    // Amber at t = 0, 40 m before the line at 10 m/s (could stop at
    // 1.25 m/s²): going on is a violation; 6 m before it is not.
    let mut amber = sc.clone();
    amber.signal_offset_s = 90.0;
    assert_eq!(run(&amber, |s| along_x(s, 0.0, 10.0)).red_violations, 1);
    let mut close = amber.clone();
    close.ego.s = 191.7;
    assert_eq!(run(&close, |s| along_x(s, 0.0, 10.0)).red_violations, 0);
}

#[test]
fn braking_hard_in_front_of_a_follower_forces_a_brake() {
    // Follower 14 m behind the ego's rear, both at 10 m/s.
    let follower = actor("road", 100.0 - 4.6 - 14.0, 10.0, 10.0);
    let sc = ego_road(100.0, 10.0, vec![follower], None);
    let hard = run(&sc, |s| along_x(s, -0.7, 10.0));
    assert!(hard.forced_brakes >= 1, "{hard:?}");
    let steady = run(&sc, |s| along_x(s, 0.0, 10.0));
    assert_eq!(steady.forced_brakes, 0);
    // A leader ahead braking on its own (its lane ends into nothing the
    // ego does) is no forced brake: the actor ahead of a steady ego.
    let ahead = actor("road", 140.0, 10.0, 10.0);
    let sc = ego_road(100.0, 6.0, vec![ahead], None);
    assert_eq!(run(&sc, |s| along_x(s, 0.0, 6.0)).forced_brakes, 0);
}

#[test]
fn standstill_gap_is_the_bumper_gap_behind_a_standing_car() {
    // A standing car with its rear at x = 127.7; the ego stands with its
    // front at 122.7.
    let car = actor("road", 130.0, 0.0, 0.01);
    let sc = ego_road(120.4, 0.0, vec![car.clone()], None);
    let r = run(&sc, |s| along_x(s, 0.0, 0.0));
    let g = r.standstill_gap_min.expect("stood behind the car");
    assert!((g - 5.0).abs() < 0.05, "{g}");
    // Driving, never standing: none.
    let sc = ego_road(20.0, 5.0, vec![car], None);
    let r = run(&sc, |s| along_x(s, 0.0, 5.0));
    assert_eq!(r.standstill_gap_min, None);
}

#[test]
fn validator_replacements_are_counted_per_step_and_episode() {
    let sc = ego_road(20.0, 5.0, vec![], None);
    let mut k = 0;
    let r = run(&sc, |s| {
        k += 1;
        let mut p = along_x(s, 0.0, 5.0);
        p.validator = if k % 4 == 0 { "replaced" } else { "passed" }.into();
        p
    });
    assert_eq!(r.plans, 120);
    assert_eq!(r.validator_replaced, 30);
    let calm = run(&sc, |s| along_x(s, 0.0, 5.0));
    let report = Report::new(
        "t",
        std::slice::from_ref(&sc),
        &[Variant::Reactive],
        vec![r, calm],
    );
    let j = report.json();
    let v = &j["variants"]["reactive"];
    assert_eq!(v["validator_replacements"], 30);
    assert_eq!(v["validator_replaced_episodes"], 1);
    assert_eq!(v["red_violations"], 0);
    assert_eq!(v["forced_brakes"], 0);
    assert!(v["standstill_gap_min"].is_null());
}

// ---- the scene ----------------------------------------------------------

#[test]
fn the_scene_carries_right_of_way_lines_lights_episode_and_time() {
    let t: Template = map_templates()
        .into_iter()
        .find(|t| t.name == "map-turn-oncoming")
        .unwrap();
    let opts = SimOptions::default();
    // Find a seed whose light is permissive at t = 0 and one protected.
    let mut seen = (false, false);
    for seed in 40..140 {
        let sc = t.generate(seed);
        let world = World::new(&sc).unwrap();
        let scene = build_scene(
            &world,
            &sc,
            overrides(Variant::Reactive, &opts, seed, 0),
            &opts,
            None,
        );
        assert_ne!(scene.episode, 0);
        assert_eq!(scene.scene_time_ns, rp_sim::episode::SCENE_CLOCK_START_NS);
        let names: Vec<&str> = scene
            .lanes
            .iter()
            .map(|l| {
                let off = |w: &rp_sim::world::LaneGeo| {
                    l.points
                        .iter()
                        .map(|p| {
                            let q = V2::new(p[0] as f64, p[1] as f64);
                            (w.line.point_at(w.line.project(q).s) - q).norm()
                        })
                        .sum::<f64>()
                };
                let w = world
                    .lanes
                    .iter()
                    .filter(|w| !w.traffic_only)
                    .min_by(|a, b| off(a).total_cmp(&off(b)))
                    .unwrap();
                w.name.as_str()
            })
            .collect();
        let nb = names.iter().position(|n| *n == "nb").unwrap();
        let turn = names.iter().position(|n| *n == "nb-turn").unwrap();
        let sb = names.iter().position(|n| *n == "sb").unwrap();
        let line = scene.lanes[nb].stop_line.expect("nb has its light's line");
        assert_eq!(line.kind, StopKind::Signal);
        let (state, protected) = world.lane_signal(0).unwrap();
        assert_eq!(line.signal, Some(state));
        // The line is 145 m along nb; the window starts 20 m behind the ego.
        let lo = (sc.ego.s - 20.0).max(0.0);
        assert!(
            (line.s.unwrap() as f64 - (145.0 - lo)).abs() < 0.6,
            "{line:?}"
        );
        if protected {
            assert!(scene.lanes[turn].yield_to.is_empty());
            seen.0 = true;
        } else {
            assert_eq!(scene.lanes[turn].yield_to, vec![sb as u8]);
            seen.1 = true;
        }
        if seen.0 && seen.1 {
            break;
        }
    }
    assert!(seen.0 && seen.1, "{seen:?}");
    // Scene time runs at 0.1 s a step and the episode id is stable.
    let sc = t.generate(41);
    let mut times = Vec::new();
    let mut eps = Vec::new();
    let mut obs = |_: &World, s: Option<&Scene>| {
        if let Some(s) = s {
            times.push(s.scene_time_ns);
            eps.push(s.episode);
        }
    };
    run_episode_observed(
        &sc,
        Variant::BaselineIdm,
        None,
        &opts,
        Watch {
            frames: None,
            observer: Some(&mut obs),
            past_end_steps: 0,
        },
    )
    .unwrap();
    // From 1 s (0 on the wire means "not given").
    assert_eq!(times[..3], [1_000_000_000, 1_100_000_000, 1_200_000_000]);
    assert!(eps.iter().all(|&e| e == eps[0]));
}

// ---- predictor stand-ins ------------------------------------------------

/// Per step: the world's actor positions, and the scene's modes per actor
/// id, for a scripted ego driving at constant speed.
fn predicted_run(kind: Predictor) -> (Vec<Vec<Option<V2>>>, Vec<Scene>) {
    let t = map_templates()
        .into_iter()
        .find(|t| t.name == "map-signal-junction")
        .unwrap();
    let sc = t.generate(44);
    let opts = SimOptions {
        predictor: kind,
        ..SimOptions::default()
    };
    let mut positions: Vec<Vec<Option<V2>>> = Vec::new();
    let mut scenes: Vec<Scene> = Vec::new();
    let mut obs = |w: &World, s: Option<&Scene>| {
        positions.push(
            w.actors
                .iter()
                .map(|a| a.active.then(|| V2::new(a.veh.pose.x, a.veh.pose.y)))
                .collect(),
        );
        if let Some(s) = s {
            scenes.push(s.clone());
        }
    };
    // The IDM baseline drives its straight route (the oracle, without a
    // plan to follow, assumes the ego keeps its velocity).
    run_episode_observed(
        &sc,
        Variant::BaselineIdm,
        None,
        &opts,
        Watch {
            frames: None,
            observer: Some(&mut obs),
            past_end_steps: 60,
        },
    )
    .unwrap();
    (positions, scenes)
}

/// End-point error of each mode of each (step, actor) with a full 5 s
/// truth: (probabilities, errors, index of the slot built from the truth
/// is unknown here).
fn end_errors(kind: Predictor) -> Vec<(Vec<f32>, Vec<f64>)> {
    let (pos, scenes) = predicted_run(kind);
    let mut out = Vec::new();
    for (k, sc) in scenes.iter().enumerate() {
        for a in &sc.actors {
            let i = a.id as usize - 1;
            let Some(truth) = pos.get(k + 50).and_then(|p| p[i]) else {
                continue;
            };
            let full: Vec<_> = a
                .predictions
                .iter()
                .filter(|m| m.points.len() == 50)
                .collect();
            if full.is_empty() {
                continue;
            }
            for m in &a.predictions {
                assert!((m.dt - 0.1).abs() < 1e-6 && m.points.len() <= 50);
                assert!(m.std.is_empty() || m.std.len() == m.points.len());
            }
            let err = full
                .iter()
                .map(|m| {
                    let e = m.points[49];
                    (V2::new(e[0] as f64, e[1] as f64) - truth).norm()
                })
                .collect();
            out.push((full.iter().map(|m| m.probability).collect(), err));
        }
    }
    out
}

#[test]
fn the_noisy_oracle_ends_near_the_truth_and_is_calibrated() {
    let errs = end_errors(Predictor::OracleNoisy);
    assert!(errs.len() > 200, "{}", errs.len());
    let mut best: Vec<f64> = errs
        .iter()
        .map(|(_, e)| e.iter().cloned().fold(f64::MAX, f64::min))
        .collect();
    best.sort_by(f64::total_cmp);
    let p95 = best[best.len() * 95 / 100];
    assert!(
        p95 < 4.0,
        "95th percentile of the best mode's end error {p95:.2} m"
    );
    // The closest mode is slot k about ORACLE_PROBS[k] of the time (for
    // actors whose alternatives are far apart: moving ones).
    let mut hits = [0usize; 3];
    let mut n = 0;
    for (p, e) in &errs {
        assert_eq!(p, &ORACLE_PROBS.to_vec());
        let mut sorted = e.clone();
        sorted.sort_by(f64::total_cmp);
        if sorted[1] - sorted[0] < 6.0 {
            continue;
        }
        let k = (0..3).min_by(|&a, &b| e[a].total_cmp(&e[b])).unwrap();
        hits[k] += 1;
        n += 1;
    }
    assert!(n > 150, "{n}");
    for k in 0..3 {
        let f = hits[k] as f64 / n as f64;
        assert!(
            (f - ORACLE_PROBS[k] as f64).abs() < 0.1,
            "slot {k}: {f:.2} vs {}",
            ORACLE_PROBS[k]
        );
    }
}

#[test]
fn the_wrong_predictor_misses_confidently() {
    let errs = end_errors(Predictor::Wrong);
    assert!(errs.len() > 200);
    for (p, e) in &errs {
        assert!(p.iter().sum::<f32>() >= 0.9 && p.iter().sum::<f32>() <= 1.0);
        let best = e.iter().cloned().fold(f64::MAX, f64::min);
        assert!(best > 8.0, "a wrong mode ended {best:.1} m from the truth");
    }
    // And without a predictor nothing is filled.
    let (_, scenes) = predicted_run(Predictor::None);
    assert!(scenes
        .iter()
        .all(|s| s.actors.iter().all(|a| a.predictions.is_empty())));
}

#[test]
fn bad_rule_references_are_reported() {
    let mut t = map_templates()
        .into_iter()
        .find(|t| t.name == "map-turn-oncoming")
        .unwrap();
    let mut bad = t.clone();
    bad.lanes[2].yield_to = vec![LaneRef::Name("nowhere".into())];
    assert!(bad.check().unwrap_err().to_string().contains("nowhere"));
    let mut bad = t.clone();
    bad.lanes[0].stop_line.as_mut().unwrap().group = Some("no-such-group".into());
    assert!(bad
        .check()
        .unwrap_err()
        .to_string()
        .contains("no-such-group"));
    let mut bad = t.clone();
    bad.signal = None;
    assert!(bad.check().unwrap_err().to_string().contains("signal"));
    // Index references work like names.
    t.lanes[2].yield_to = vec![LaneRef::Index(4)];
    t.check().unwrap();
    let text = toml::to_string(&t).unwrap();
    assert_eq!(Template::from_toml(&text).unwrap(), t);
    // The offset is drawn per seed within the cycle.
    let a = t.generate(1).signal_offset_s;
    let b = t.generate(2).signal_offset_s;
    assert!(a != b && (0.0..41.0).contains(&a) && (0.0..41.0).contains(&b));
}
