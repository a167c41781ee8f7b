//! Actor populations (`--traffic`): the default leaves every episode as
//! it was; IDM followers settle at IDM's equilibrium gap; `idm-mobil`
//! actors keep right of way as the map gives it (no making way for a
//! vehicle that must give way, giving way where their lane yields);
//! MOBIL changes lanes when it pays and is safe; aggressive actors take
//! curves harder; mixed traffic is drawn from the seed.

use rp_sim::episode::{run_episode_observed, SimOptions, Variant, Watch};
use rp_sim::record::RecordSpec;
use rp_sim::scenario::{builtin_set, scenario_for_seed, Scenario};
use rp_sim::traffic::Traffic;
use rp_sim::world::World;

fn fnv(h: &mut u64, x: u64) {
    for b in x.to_le_bytes() {
        *h = (*h ^ b as u64).wrapping_mul(0x100_0000_01b3);
    }
}

/// FNV-1a digest of IDM-baseline episodes (seeds `0..n` of a set): every
/// pose of the ego and the active actors at every step, 30 steps past
/// the end, and the episode's time, brake events and forced brakes.
fn digest(set: &str, n: u64, traffic: Option<Traffic>) -> u64 {
    let tpl = builtin_set(set).unwrap();
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for seed in 0..n {
        let mut sc = scenario_for_seed(&tpl, seed);
        if let Some(t) = traffic {
            sc = sc.with_traffic(t);
        }
        let mut obs = |w: &World, _: Option<&rp_proto::Scene>| {
            let actors = w.actors.iter().filter(|a| a.active).map(|a| a.veh.pose);
            for p in std::iter::once(w.ego.pose).chain(actors) {
                for x in [p.x, p.y, p.heading, p.speed] {
                    fnv(&mut h, x.to_bits());
                }
            }
        };
        let opts = SimOptions::default();
        let r = run_episode_observed(
            &sc,
            Variant::BaselineIdm,
            None,
            &opts,
            Watch {
                frames: None,
                observer: Some(&mut obs),
                past_end_steps: 30,
            },
        )
        .unwrap();
        fnv(&mut h, r.time_s.to_bits());
        fnv(&mut h, r.brakes as u64);
        fnv(&mut h, r.forced_brakes as u64);
    }
    h
}

/// The digests of the simulator before populations existed (commit
/// 0bd54eb): the default and an explicit `cooperative` reproduce them
/// bit for bit; `idm-mobil` on the same seeds does not.
#[test]
fn cooperative_traffic_is_bit_identical_to_the_simulator_before_populations() {
    const CLASSIC: u64 = 0xb566_3b61_a3d9_bfee;
    const MAP: u64 = 0xce25_d0ed_f8dd_d1a6;
    assert_eq!(digest("classic", 24, None), CLASSIC);
    assert_eq!(digest("map", 10, None), MAP);
    assert_eq!(digest("classic", 24, Some(Traffic::Cooperative)), CLASSIC);
    assert_eq!(digest("map", 10, Some(Traffic::Cooperative)), MAP);
    assert_ne!(digest("classic", 24, Some(Traffic::IdmMobil)), CLASSIC);
    assert_ne!(digest("map", 10, Some(Traffic::IdmMobil)), MAP);
    // Cooperative leaves the scenario itself unchanged but for its label.
    let tpl = builtin_set("map").unwrap();
    let sc: Scenario = scenario_for_seed(&tpl, 3);
    let co = sc.clone().with_traffic(Traffic::Cooperative);
    assert_eq!(co, sc);
    assert_eq!(co.to_toml(), sc.to_toml());
}

// ---- hand-made worlds -------------------------------------------------

use rp_proto::StopKind;
use rp_sim::scenario::{
    ActorInit, ActorParams, ArcDef, EgoDef, GapDef, GoalDef, LaneDef, LaneRef, StopLineDef,
};
use rp_sim::traffic::{Population, AGGRESSIVE, IDM_MOBIL};
use rp_sim::world::{Cause, Hold, Pose};

fn lane(name: &str, from: [f64; 2], to: [f64; 2], limit: f64) -> LaneDef {
    LaneDef {
        name: name.into(),
        speed_limit: limit,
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

/// Cooperative parameters as a template draws them (no politeness
/// margin, no reaction delay).
fn coop_params(desired: f64) -> ActorParams {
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

/// An actor of population `pop` with desired speed `desired` (IDM
/// populations: their own IDM parameters).
fn actor(pop: Population, lane: &str, s: f64, speed: f64, desired: f64) -> ActorInit {
    let drawn = coop_params(desired);
    let params = match pop.params() {
        None => drawn,
        Some(pp) => ActorParams {
            desired_speed: desired,
            ..pp.actor_params(desired, &drawn)
        },
    };
    ActorInit {
        lane: lane.into(),
        s,
        speed,
        length: 4.6,
        width: 1.9,
        params,
        population: pop,
    }
}

/// A world of `lanes` plus lane `ego` far away (y = -300) where the ego
/// stands unless `route` puts it elsewhere.
fn world_sc(mut lanes: Vec<LaneDef>, actors: Vec<ActorInit>, route: &str, ego_s: f64) -> Scenario {
    lanes.push(lane("ego", [0.0, -300.0], [2000.0, -300.0], 10.0));
    Scenario {
        template: "hand-made".into(),
        seed: 7,
        timer_s: 60.0,
        lanes,
        obstacles: vec![],
        boundaries: vec![],
        ego: EgoDef {
            route: vec![route.into()],
            s: ego_s,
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
        signal: None,
        signal_offset_s: 0.0,
        traffic: Traffic::Cooperative,
    }
}

fn front(w: &World, i: usize) -> f64 {
    w.actors[i].s + w.actors[i].veh.length / 2.0
}

/// Bumper gap from actor `f`'s front to actor `l`'s rear along a
/// straight lane.
fn bumper_gap(w: &World, f: usize, l: usize) -> f64 {
    (w.actors[l].s - w.actors[l].veh.length / 2.0) - front(w, f)
}

#[test]
fn an_idm_follower_settles_at_the_closed_form_equilibrium_gap() {
    // Leader at its desired 8 m/s (IDM's free term is zero there); the
    // follower wants 30 m/s. IDM's steady state behind a leader at v:
    // s_e = (s0 + v T) / sqrt(1 - (v / v0)^4) (δ = 4), ≈ s0 + v T for
    // v ≪ v0.
    for (pop, s0, t) in [
        (Population::IdmMobil, 2.0, 1.0),
        (Population::Aggressive, 1.0, 0.8),
    ] {
        let sc = world_sc(
            vec![lane("road", [0.0, 0.0], [3000.0, 0.0], 30.0)],
            vec![
                actor(pop, "road", 170.0, 8.0, 30.0),
                actor(pop, "road", 200.0, 8.0, 8.0),
            ],
            "ego",
            20.0,
        );
        let mut w = World::new(&sc).unwrap();
        for _ in 0..900 {
            w.step_actors();
        }
        let (v, v0) = (8.0f64, 30.0f64);
        let s_e = (s0 + v * t) / (1.0 - (v / v0).powi(4)).sqrt();
        let gap = bumper_gap(&w, 0, 1);
        assert!((gap - s_e).abs() < 0.1, "{pop:?}: gap {gap} vs {s_e}");
        assert!((gap - (s0 + v * t)).abs() < 0.1, "{pop:?}: ≈ s0 + vT");
        assert!((w.actors[0].veh.pose.speed - v).abs() < 0.02, "{pop:?}");
        assert_eq!(w.actors[0].cause, Cause::Vehicle(2));
    }
}

/// Lane `main` along y = 0 (x from -200 to 400, 10 m/s); lane `side`
/// crossing it at x = 100 northwards, yielding to `main` with a give-way
/// line 6 m before the crossing.
fn crossing_lanes() -> Vec<LaneDef> {
    let mut side = lane("side", [100.0, -100.0], [100.0, 100.0], 10.0);
    side.yield_to = vec![LaneRef::Name("main".into())];
    side.stop_line = Some(StopLineDef {
        kind: StopKind::Yield,
        s: Some(94.0),
        group: None,
        box_m: None,
    });
    vec![lane("main", [-200.0, 0.0], [400.0, 0.0], 10.0), side]
}

#[test]
fn an_idm_mobil_car_with_right_of_way_does_not_make_way_for_an_ego_nosing_in() {
    // The ego waits on the side road with its front 0.5 m inside the main
    // lane (y = -1.25; the lane's edge is at -1.75): it must give way,
    // but noses in. An actor 100 m before the crossing at 10 m/s.
    let ego_s = 100.0 - 1.25 - 2.3;
    let run = |pop: Population| {
        let sc = world_sc(
            crossing_lanes(),
            vec![actor(pop, "main", 200.0, 10.0, 10.0)],
            "side",
            ego_s,
        );
        let mut w = World::new(&sc).unwrap();
        assert!((w.ego.pose.y + 3.55).abs() < 1e-9);
        let mut slowest = f64::MAX;
        for _ in 0..150 {
            w.step_actors();
            if w.actors[0].active {
                slowest = slowest.min(w.actors[0].veh.pose.speed);
            }
            assert!(!w.ego_collides(), "{pop:?}: the box passes clear");
        }
        (slowest, w.actors[0].s, w.forced_brakes())
    };
    // Cooperative: the ego's nose in its corridor is a leader; it stops.
    let (slowest, s, _) = run(Population::Cooperative);
    assert!(slowest < 0.5, "cooperative stops: {slowest}");
    assert!(s < 300.0, "and waits before the crossing: {s}");
    // idm-mobil keeps its speed and drives past.
    let (slowest, s, forced) = run(Population::IdmMobil);
    assert!(slowest > 9.99, "idm-mobil does not slow: {slowest}");
    assert!(s > 330.0, "and passes: {s}");
    assert_eq!(forced, 0);
    let (slowest, _, _) = run(Population::Aggressive);
    assert!(slowest > 9.99, "aggressive neither: {slowest}");
}

#[test]
fn an_idm_mobil_car_on_the_yield_arm_gives_way_to_priority_traffic() {
    // A priority actor on `main` reaches the crossing in ≈ 4.5 s; the
    // idm-mobil actor on `side` would reach its line in ≈ 4 s.
    let sc = world_sc(
        crossing_lanes(),
        vec![
            actor(Population::IdmMobil, "side", 60.0, 8.0, 10.0),
            actor(Population::Cooperative, "main", 255.0, 10.0, 10.0),
        ],
        "ego",
        20.0,
    );
    let mut w = World::new(&sc).unwrap();
    let mut held = false;
    for _ in 0..80 {
        w.step_actors();
        if w.actors[1].s < 300.0 + 6.0 {
            assert!(front(&w, 0) <= 94.5, "entered early: {}", front(&w, 0));
        }
        held |= w.actors[0].cause == Cause::Hold(Hold::GiveWay(2));
    }
    assert!(held, "gave way to actor 1 (vehicle 2)");
    for _ in 0..100 {
        w.step_actors();
    }
    assert!(front(&w, 0) > 110.0, "went once clear: {}", front(&w, 0));

    // The ego with right of way is given way to like any vehicle: the
    // ego drives along `main` at 10 m/s from 45 m before the crossing.
    let sc = world_sc(
        crossing_lanes(),
        vec![actor(Population::IdmMobil, "side", 60.0, 8.0, 10.0)],
        "main",
        255.0,
    );
    let mut sc = sc;
    sc.ego.speed = 10.0;
    let mut w = World::new(&sc).unwrap();
    let mut held = false;
    for _ in 0..80 {
        w.step_actors();
        let p = w.ego.pose;
        w.ego.set_pose(Pose {
            x: p.x + 1.0,
            speed: 10.0,
            ..p
        });
        if w.ego.pose.x < 100.0 + 6.0 {
            assert!(
                front(&w, 0) <= 94.5,
                "entered before the ego: {}",
                front(&w, 0)
            );
        }
        held |= w.actors[0].cause == Cause::Hold(Hold::GiveWay(0));
        assert!(!w.ego_collides());
    }
    assert!(held, "gave way to the ego");
    for _ in 0..100 {
        w.step_actors();
    }
    assert!(front(&w, 0) > 110.0, "went once clear: {}", front(&w, 0));
}

/// Two lanes eastwards: `a` at y = 0, `b` at y = 3.5 (15 m/s).
fn two_lanes() -> Vec<LaneDef> {
    vec![
        lane("a", [0.0, 0.0], [2000.0, 0.0], 15.0),
        lane("b", [0.0, 3.5], [2000.0, 3.5], 15.0),
    ]
}

#[test]
fn mobil_overtakes_a_slow_leader_when_the_next_lane_is_free_and_safe() {
    // A cooperative leader at 5 m/s 25 m ahead of an idm-mobil car at
    // 12 m/s in lane `a`; lane `b` is empty.
    let slow = actor(Population::Cooperative, "a", 180.0, 5.0, 5.0);
    let me = actor(Population::IdmMobil, "a", 150.0, 12.0, 15.0);
    let sc = world_sc(two_lanes(), vec![me.clone(), slow.clone()], "ego", 20.0);
    let mut w = World::new(&sc).unwrap();
    for _ in 0..10 {
        w.step_actors();
    }
    assert_eq!(w.actors[0].lane, 1, "changed to b within 1 s");
    assert_eq!(w.actors[0].lane_changes, 1);
    let y0 = w.actors[0].veh.pose.y;
    assert!(y0 > 0.0 && y0 < 3.5, "on its way across: {y0}");
    for _ in 0..150 {
        w.step_actors();
    }
    assert!(w.actors[0].lane_change.is_none());
    assert!((w.actors[0].veh.pose.y - 3.5).abs() < 1e-6);
    assert!(w.actors[0].s > w.actors[1].s + 5.0, "and passes the leader");
    assert_eq!(w.actors[0].lane_changes, 1, "no change back and forth");

    // Lane `b` holds a platoon at 12 m/s, 14 m gaps, beside and behind
    // the car: every gap would make its new follower brake harder than
    // b_safe, so it stays behind the slow leader until the platoon has
    // passed.
    let mut actors = vec![me, slow];
    for k in 0..10 {
        actors.push(actor(
            Population::Cooperative,
            "b",
            40.0 + 18.6 * k as f64,
            12.0,
            12.0,
        ));
    }
    let sc = world_sc(two_lanes(), actors, "ego", 20.0);
    let mut w = World::new(&sc).unwrap();
    let mut changed_at = None;
    for step in 0..400 {
        w.step_actors();
        if changed_at.is_none() && w.actors[0].lane == 1 {
            changed_at = Some(step);
            let me = w.actors[0].s;
            let behind = (2..12)
                .map(|j| &w.actors[j])
                .filter(|a| a.active && a.s < me)
                .map(|a| me - a.s)
                .fold(f64::INFINITY, f64::min);
            // The new follower (if any) is far enough back.
            assert!(behind > 20.0, "cut in {behind} m ahead of a follower");
        }
    }
    let at = changed_at.expect("changes once the platoon has passed");
    assert!(at > 60, "not while the platoon was beside it: step {at}");
    assert_eq!(w.actors[0].cause, Cause::Free);
}

/// One 20 m/s lane round a circle of radius 25 m, four laps.
fn ring() -> Vec<LaneDef> {
    let mut l = lane("ring", [0.0, 0.0], [1.0, 0.0], 20.0);
    l.points.clear();
    l.arc = Some(ArcDef {
        center: [0.0, 0.0],
        radius: 25.0,
        start_deg: -90.0,
        sweep_deg: 1440.0,
    });
    vec![l]
}

/// Largest lateral acceleration v²/r of an actor starting at 5 m/s on
/// [`ring`] over 40 s.
fn ring_lat_accel(pop: Population) -> f64 {
    let sc = world_sc(
        ring(),
        vec![actor(pop, "ring", 5.0, 5.0, 20.0)],
        "ego",
        20.0,
    );
    let mut w = World::new(&sc).unwrap();
    let mut top: f64 = 0.0;
    for _ in 0..400 {
        w.step_actors();
        let a = &w.actors[0];
        if a.active {
            top = top.max(a.veh.pose.speed.powi(2) / 25.0);
        }
    }
    top
}

#[test]
fn aggressive_actors_take_a_ring_harder_than_idm_mobil_but_within_8_m_s2() {
    let aggressive = ring_lat_accel(Population::Aggressive);
    let idm = ring_lat_accel(Population::IdmMobil);
    assert!(idm <= IDM_MOBIL.lat_accel_max + 0.05, "idm-mobil {idm}");
    assert!(idm > IDM_MOBIL.lat_accel_max - 0.3, "idm-mobil {idm}");
    assert!(aggressive > IDM_MOBIL.lat_accel_max + 3.0, "{aggressive}");
    assert!(aggressive > 7.5, "{aggressive}");
    assert!(
        aggressive <= AGGRESSIVE.lat_accel_max + 0.05,
        "{aggressive}"
    );
    // Cooperative actors have no curve speed of their own: they drive
    // their desired speed (here the 20 m/s limit), 16 m/s² on this ring.
    let coop = ring_lat_accel(Population::Cooperative);
    assert!(coop > 15.0, "{coop}");
}

#[test]
fn mixed_traffic_is_drawn_from_the_seed_and_the_index() {
    let tpl = builtin_set("map").unwrap();
    let pops = |seed: u64| -> Vec<Population> {
        scenario_for_seed(&tpl, seed)
            .with_traffic(Traffic::Mixed)
            .actors
            .iter()
            .map(|a| a.population)
            .collect()
    };
    let mut distinct = std::collections::BTreeSet::new();
    for seed in 0..40 {
        let a = pops(seed);
        assert_eq!(a, pops(seed), "seed {seed}");
        assert_eq!(
            scenario_for_seed(&tpl, seed).with_traffic(Traffic::Mixed),
            scenario_for_seed(&tpl, seed).with_traffic(Traffic::Mixed)
        );
        distinct.insert(format!("{a:?}"));
    }
    assert!(distinct.len() > 30, "seeds draw different mixes");
    // The shares over many draws are the documented 40 / 40 / 20 %.
    let mut n = [0usize; 3];
    for seed in 0..2000u64 {
        for i in 0..10 {
            let k = match rp_sim::traffic::mixed_population(seed, i) {
                Population::Cooperative => 0,
                Population::IdmMobil => 1,
                Population::Aggressive => 2,
            };
            n[k] += 1;
        }
    }
    let share = |k: usize| n[k] as f64 / 20_000.0;
    assert!((share(0) - 0.4).abs() < 0.015, "{n:?}");
    assert!((share(1) - 0.4).abs() < 0.015, "{n:?}");
    assert!((share(2) - 0.2).abs() < 0.015, "{n:?}");
    // Positions, speeds and sizes stay the seed's under every traffic.
    let base = scenario_for_seed(&tpl, 5);
    for t in Traffic::ALL {
        let sc = base.clone().with_traffic(t);
        for (a, b) in sc.actors.iter().zip(&base.actors) {
            assert_eq!(
                (a.s, a.speed, a.length, &a.lane),
                (b.s, b.speed, b.length, &b.lane)
            );
        }
    }
}

/// `planner-sim eval --json` on `args` plus `extra`; the JSON and the
/// episodes CSV without `planner_ms`.
fn eval_cli(args: &[&str], extra: &[&str]) -> (serde_json::Value, String) {
    let dir = std::env::temp_dir().join(format!(
        "rp-sim-traffic-{}-{}",
        std::process::id(),
        extra.join("-")
    ));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_planner-sim"))
        .args(["eval", "--json", "--quiet", "--threads", "1", "--out"])
        .arg(&dir)
        .args(args)
        .args(extra)
        .output()
        .expect("planner-sim");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Every column but the engine's wall time.
    let csv = std::fs::read_to_string(dir.join("episodes.csv"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(11);
            f.join(",") + "\n"
        })
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    (serde_json::from_slice(&out.stdout).unwrap(), csv)
}

#[test]
fn eval_without_traffic_and_with_cooperative_agree_and_idm_mobil_differs() {
    // The IDM baseline ego on five map seeds, and the reactive planner on
    // one (K = 8; a seed whose metrics idm-mobil traffic moves).
    for args in [
        &[
            "--set",
            "map",
            "--seeds",
            "0..5",
            "--variants",
            "baseline-idm",
        ][..],
        &[
            "--set",
            "map",
            "--seeds",
            "0..1",
            "--variants",
            "reactive",
            "--samples",
            "8",
        ][..],
    ] {
        let (plain, plain_csv) = eval_cli(args, &[]);
        let (coop, coop_csv) = eval_cli(args, &["--traffic", "cooperative"]);
        assert_eq!(plain, coop, "{args:?}");
        assert_eq!(plain_csv, coop_csv, "{args:?}");
        assert_eq!(plain["traffic"], "cooperative");
        let (idm, idm_csv) = eval_cli(args, &["--traffic", "idm-mobil"]);
        assert_eq!(idm["traffic"], "idm-mobil");
        assert_ne!(idm["variants"], plain["variants"], "{args:?}");
        assert!(plain_csv.starts_with("template,seed,variant,outcome,"));
        assert!(idm_csv.lines().skip(1).all(|l| l.ends_with(",idm-mobil")));
    }
}

#[test]
fn recordings_name_a_traffic_other_than_cooperative() {
    let tpl = builtin_set("map").unwrap();
    let opts = SimOptions::default();
    let base = scenario_for_seed(&tpl, 10_000);
    for (t, tag) in [
        (Traffic::Cooperative, None),
        (Traffic::IdmMobil, Some(" traffic=idm-mobil")),
        (Traffic::Mixed, Some(" traffic=mixed")),
    ] {
        let sc = base.clone().with_traffic(t);
        let (_, frames) = rp_sim::record::record_episode(
            &sc,
            Variant::BaselineIdm,
            None,
            &opts,
            RecordSpec {
                horizon: 30,
                stride: 10,
                episode: 10_000,
            },
        )
        .unwrap();
        assert!(!frames.is_empty());
        for f in &frames {
            match tag {
                None => assert!(!f.source.contains("traffic="), "{}", f.source),
                Some(tag) => assert!(f.source.ends_with(tag), "{}", f.source),
            }
        }
    }
}

#[test]
fn mobil_protects_the_ego_behind_and_a_change_is_seen_from_its_start() {
    // The ego drives lane `b` at 15 m/s, 3 m behind the rear of the
    // idm-mobil car at 12 m/s (slowing behind a 5 m/s leader in `a`):
    // cutting in would make the ego, judged by IDM, brake harder than
    // b_safe.
    let slow = actor(Population::Cooperative, "a", 180.0, 5.0, 5.0);
    let me = actor(Population::IdmMobil, "a", 150.0, 12.0, 15.0);
    let mut sc = world_sc(two_lanes(), vec![me.clone(), slow.clone()], "b", 142.4);
    sc.ego.speed = 15.0;
    let mut w = World::new(&sc).unwrap();
    let mut changed_behind = None;
    for _ in 0..80 {
        w.step_actors();
        let p = w.ego.pose;
        w.ego.set_pose(Pose { x: p.x + 1.5, ..p });
        if w.actors[0].lane == 1 && changed_behind.is_none() {
            changed_behind = Some(w.actors[0].s - w.ego.pose.x);
        }
    }
    // It changes only once the ego has gone by (then it is ahead).
    let d = changed_behind.expect("changes once the ego has passed");
    assert!(d < -4.6, "changed with the ego {d} m behind");

    // A follower in `b` 40 m back: the change is safe; the follower
    // treats the changer as its leader from the step the change starts,
    // while the changer's centre is still in lane `a`.
    let follower = actor(Population::IdmMobil, "b", 110.0, 12.0, 15.0);
    let sc = world_sc(two_lanes(), vec![me, slow, follower], "ego", 20.0);
    let mut w = World::new(&sc).unwrap();
    let mut seen = false;
    for _ in 0..40 {
        w.step_actors();
        if w.actors[0].lane == 1 && w.actors[0].veh.pose.y < 1.75 {
            w.step_actors();
            seen = w.actors[2].cause == Cause::Vehicle(1);
            break;
        }
    }
    assert!(seen, "the new follower follows the changer at once");
}
