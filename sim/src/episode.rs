//! One closed-loop episode: build the planner's scene from the simulated
//! present and past, move the ego, step the actors, and stop at success,
//! collision or the timer.

use crate::backend::PlannerBackend;
use crate::ego::{stop_step, track, Baseline, Controller};
use crate::geom::{wrap_angle, Obb, V2};
use crate::rng::mix;
use crate::scenario::{GoalDef, Scenario};
use crate::world::{route_polyline, CollisionKind, Pose, Vehicle, World, DT};
use rp_proto::{
    Agent, AgentClass, GoalSpec, LaneSpec, ObstacleSpec, ParamOverrides, Plan, PoseSpec, Scene,
    MAX_ACTORS, MAX_GOAL_POINTS, MAX_LANES, MAX_LANE_POINTS, MAX_OBSTACLES,
};
use serde::Serialize;

/// A planner variant of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Variant {
    /// The paper's reactive objective.
    Reactive,
    /// The non-reactive baseline objective.
    NonReactive,
    /// Interpolated objective with conditioning set k = fraction·K.
    Interpolated(f32),
    /// Rule-based ego (IDM + gap acceptance), no planner.
    Baseline,
}

impl Variant {
    /// The evaluation's variants in report order.
    pub fn all() -> Vec<Variant> {
        vec![
            Variant::Reactive,
            Variant::NonReactive,
            Variant::Interpolated(0.2),
            Variant::Interpolated(0.4),
            Variant::Interpolated(0.6),
            Variant::Interpolated(0.8),
            Variant::Baseline,
        ]
    }

    /// Report name: `reactive`, `nonreactive`, `interp-0.2`, …, `baseline`.
    pub fn name(&self) -> String {
        match self {
            Variant::Reactive => "reactive".into(),
            Variant::NonReactive => "nonreactive".into(),
            Variant::Interpolated(f) => format!("interp-{f:.1}"),
            Variant::Baseline => "baseline".into(),
        }
    }

    /// Parses a report name (`interp-F` takes any fraction in (0, 1]).
    pub fn parse(s: &str) -> Result<Variant, String> {
        match s {
            "reactive" => Ok(Variant::Reactive),
            "nonreactive" => Ok(Variant::NonReactive),
            "baseline" => Ok(Variant::Baseline),
            _ => s
                .strip_prefix("interp-")
                .and_then(|f| f.parse::<f32>().ok())
                .filter(|f| *f > 0.0 && *f <= 1.0)
                .map(Variant::Interpolated)
                .ok_or_else(|| {
                    format!("unknown variant {s} (reactive, nonreactive, interp-F, baseline)")
                }),
        }
    }
}

/// Options of a closed-loop run. Model parameters not listed are the
/// engine's defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Samples per agent K (default 32: see the README for why not 100).
    pub samples: u16,
    /// Horizon T, steps (default 30 = 3 s).
    pub horizon: u16,
    /// λ_b, weight of the expected ego–actor interaction (default 1).
    pub lambda_b: f32,
    /// λ_c, weight of the expected actor energies (default 1).
    pub lambda_c: f32,
    /// λ_b of the non-reactive variant, tuned separately as in the paper
    /// (None = `lambda_b`).
    pub nonreactive_lambda_b: Option<f32>,
    /// Goal weight, 1/m (None = engine default).
    pub w_goal: Option<f32>,
    /// Tracking of the plan.
    pub controller: Controller,
    /// Actors sent to the planner: the nearest ones within `sense_radius_m`.
    pub max_actors: usize,
    /// Perception radius around the ego, m (default 60).
    pub sense_radius_m: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            samples: 32,
            horizon: 30,
            lambda_b: 1.0,
            lambda_c: 16.0,
            nonreactive_lambda_b: None,
            w_goal: None,
            controller: Controller::Perfect,
            max_actors: 12,
            sense_radius_m: 60.0,
        }
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Goal reached.
    Success,
    /// The ego's box touched an actor or an obstacle.
    Collision,
    /// The timer ran out.
    Timeout,
}

/// Metrics of one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeResult {
    /// Template name.
    pub template: String,
    /// Scenario seed.
    pub seed: u64,
    /// Variant name.
    pub variant: String,
    /// How it ended.
    pub outcome: Outcome,
    /// Time at the end, s.
    pub time_s: f64,
    /// Distance to the goal at the end, m (lane goals: lateral offset).
    pub goal_m: f64,
    /// Actor decelerations harder than 3 m/s² (rising edges, all actors).
    pub brakes: u32,
    /// Plans requested.
    pub plans: u32,
    /// Plans that failed or were not `ok` (the ego braked instead).
    pub plan_failures: u32,
    /// Plans from a degraded stage.
    pub degraded: u32,
    /// Engine time summed over plans (the plan's `total` timing), ns.
    pub planner_ns: u64,
    /// What the ego hit (or what hit it), on collision.
    pub collision_kind: Option<CollisionKind>,
}

impl EpisodeResult {
    /// True on success.
    pub fn success(&self) -> bool {
        self.outcome == Outcome::Success
    }
    /// True on collision.
    pub fn collision(&self) -> bool {
        self.outcome == Outcome::Collision
    }
}

/// One recorded step, for rendering.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Time, s.
    pub t: f64,
    /// Ego box.
    pub ego: Obb,
    /// Active actor boxes with their index.
    pub actors: Vec<(usize, Obb)>,
    /// The plan made at this step (empty for the baseline).
    pub plan: Vec<V2>,
    /// Predicted reactions: actor index, probability, points.
    pub predictions: Vec<(usize, f32, Vec<V2>)>,
}

fn pose_spec(p: &Pose, t: f64) -> PoseSpec {
    PoseSpec {
        t,
        x: p.x as f32,
        y: p.y as f32,
        heading: p.heading as f32,
        speed: p.speed as f32,
    }
}

fn agent(id: u32, v: &Vehicle) -> Agent {
    let n = v.history.len();
    Agent {
        id,
        class: AgentClass::Vehicle,
        length: v.length as f32,
        width: v.width as f32,
        history: v
            .history
            .iter()
            .enumerate()
            .map(|(k, p)| pose_spec(p, -((n - 1 - k) as f64) * DT))
            .collect(),
    }
}

fn to_f32(points: &[V2]) -> Vec<[f32; 2]> {
    points.iter().map(|p| [p.x as f32, p.y as f32]).collect()
}

/// The planner's view of the world now: the ego with its last second, the
/// nearest actors within the perception radius (id = actor index + 1),
/// lanes and the goal lane clipped to a window around the ego.
pub fn build_scene(
    world: &World,
    sc: &Scenario,
    params: ParamOverrides,
    opts: &SimOptions,
) -> Scene {
    let e = V2::new(world.ego.pose.x, world.ego.pose.y);
    let mut near: Vec<(f64, usize)> = world
        .actors
        .iter()
        .enumerate()
        .filter(|(_, a)| a.active)
        .map(|(i, a)| ((V2::new(a.veh.pose.x, a.veh.pose.y) - e).norm(), i))
        .filter(|(d, _)| *d <= opts.sense_radius_m)
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    near.truncate(opts.max_actors.min(MAX_ACTORS));
    let window = |line: &crate::geom::Polyline, max: usize| {
        let pr = line.project(e);
        (
            pr.d.abs(),
            line.window_points(pr.s - 20.0, pr.s + 80.0, max),
        )
    };
    let mut lanes: Vec<(f64, LaneSpec)> = world
        .lanes
        .iter()
        .filter_map(|l| {
            let (d, pts) = window(&l.line, MAX_LANE_POINTS);
            (d <= opts.sense_radius_m && pts.len() >= 2).then(|| {
                (
                    d,
                    LaneSpec {
                        speed_limit: l.speed_limit as f32,
                        points: to_f32(&pts),
                    },
                )
            })
        })
        .collect();
    lanes.sort_by(|a, b| a.0.total_cmp(&b.0));
    lanes.truncate(MAX_LANES);
    let goal = match &sc.goal {
        GoalDef::Point { x, y, .. } => GoalSpec::Point {
            x: *x as f32,
            y: *y as f32,
        },
        GoalDef::Lane { lane, .. } => world
            .lanes
            .iter()
            .find(|l| &l.name == lane)
            .map(|l| GoalSpec::Lane {
                points: to_f32(&window(&l.line, MAX_GOAL_POINTS).1),
            })
            .unwrap_or(GoalSpec::None),
    };
    let mut obstacles: Vec<(f64, ObstacleSpec)> = world
        .obstacles
        .iter()
        .map(|o| {
            (
                (o.center - e).norm(),
                ObstacleSpec {
                    x: o.center.x as f32,
                    y: o.center.y as f32,
                    heading: o.heading as f32,
                    length: o.length as f32,
                    width: o.width as f32,
                },
            )
        })
        .filter(|(d, _)| *d <= opts.sense_radius_m + 20.0)
        .collect();
    obstacles.sort_by(|a, b| a.0.total_cmp(&b.0));
    obstacles.truncate(MAX_OBSTACLES);
    Scene {
        seq: world.step,
        client_id: 0,
        flags: 0,
        ego: agent(0, &world.ego),
        actors: near
            .iter()
            .map(|&(_, i)| agent(i as u32 + 1, &world.actors[i].veh))
            .collect(),
        goal,
        lanes: lanes.into_iter().map(|l| l.1).collect(),
        obstacles: obstacles.into_iter().map(|o| o.1).collect(),
        params,
        prev_plan: Vec::new(),
    }
}

/// The per-request overrides of a variant at one step (the sampler seed
/// changes every step, deterministically).
pub fn overrides(
    variant: Variant,
    opts: &SimOptions,
    scenario_seed: u64,
    step: u64,
) -> ParamOverrides {
    let (mode, k) = match variant {
        Variant::Reactive | Variant::Baseline => ("reactive", None),
        Variant::NonReactive => ("nonreactive", None),
        Variant::Interpolated(f) => (
            "interpolated",
            Some(((f * opts.samples as f32).round() as u16).clamp(1, opts.samples)),
        ),
    };
    let lambda_b = match variant {
        Variant::NonReactive => opts.nonreactive_lambda_b.unwrap_or(opts.lambda_b),
        _ => opts.lambda_b,
    };
    ParamOverrides {
        mode: Some(mode.into()),
        k,
        lambda_b: Some(lambda_b),
        lambda_c: Some(opts.lambda_c),
        lambda_d: None,
        w_goal: opts.w_goal,
        samples: Some(opts.samples),
        horizon: Some(opts.horizon),
        seed: Some(mix(scenario_seed.wrapping_mul(0x1_0000_0001) ^ step) | 1),
    }
}

/// Distance to the goal and whether it counts as reached.
pub fn goal_status(world: &World, goal: &GoalDef) -> (f64, bool) {
    let p = world.ego.pose;
    let c = V2::new(p.x, p.y);
    match goal {
        GoalDef::Point { x, y, radius_m } => {
            let d = (c - V2::new(*x, *y)).norm();
            (d, d <= *radius_m)
        }
        GoalDef::Lane {
            lane,
            tolerance_m,
            heading_tol_deg,
        } => {
            let Some(l) = world.lanes.iter().find(|l| &l.name == lane) else {
                return (f64::INFINITY, false);
            };
            let pr = l.line.project(c);
            let dh = wrap_angle(p.heading - l.line.heading_at(pr.s)).abs();
            let d = pr.d.abs();
            (d, d <= *tolerance_m && dh <= heading_tol_deg.to_radians())
        }
    }
}

/// Runs one episode. `backend` is required for every variant except
/// [`Variant::Baseline`]; `frames` (if given) receives every step.
pub fn run_episode(
    sc: &Scenario,
    variant: Variant,
    backend: Option<&mut dyn PlannerBackend>,
    opts: &SimOptions,
    frames: Option<&mut Vec<Frame>>,
) -> Result<EpisodeResult, String> {
    run_episode_observed(sc, variant, backend, opts, frames, None)
}

/// Sees every step of an episode: the world before anyone moves and the
/// scene the ego's planner gets (for the baseline, the scene a reactive
/// planner would get); after the last step once more with no scene.
pub type Observer<'o> = &'o mut dyn FnMut(&World, Option<&Scene>);

/// [`run_episode`] with an [`Observer`] (the recorder's hook).
pub fn run_episode_observed(
    sc: &Scenario,
    variant: Variant,
    backend: Option<&mut dyn PlannerBackend>,
    opts: &SimOptions,
    mut frames: Option<&mut Vec<Frame>>,
    mut observer: Option<Observer<'_>>,
) -> Result<EpisodeResult, String> {
    let mut world = World::new(sc)?;
    let mut baseline = if variant == Variant::Baseline {
        let route = route_polyline(&world.lanes, &sc.ego.route)?;
        Some(Baseline::new(
            &world.lanes,
            &sc.ego.route,
            route,
            sc.ego.s,
            &sc.ego.gap,
        ))
    } else {
        None
    };
    let mut backend = backend;
    if baseline.is_none() && backend.is_none() {
        return Err(format!(
            "variant {} needs a planner backend",
            variant.name()
        ));
    }
    let mut res = EpisodeResult {
        template: sc.template.clone(),
        seed: sc.seed,
        variant: variant.name(),
        outcome: Outcome::Timeout,
        time_s: 0.0,
        goal_m: goal_status(&world, &sc.goal).0,
        brakes: 0,
        plans: 0,
        plan_failures: 0,
        degraded: 0,
        planner_ns: 0,
        collision_kind: None,
    };
    let max_steps = (sc.timer_s / DT).round() as u64;
    for step in 0..max_steps {
        let mut plan: Option<Plan> = None;
        let next = if let Some(b) = baseline.as_mut() {
            if let Some(obs) = observer.as_deref_mut() {
                let v = Variant::Reactive;
                let scene = build_scene(&world, sc, overrides(v, opts, sc.seed, step), opts);
                obs(&world, Some(&scene));
            }
            b.step(&world)
        } else {
            let scene = build_scene(&world, sc, overrides(variant, opts, sc.seed, step), opts);
            if let Some(obs) = observer.as_deref_mut() {
                obs(&world, Some(&scene));
            }
            res.plans += 1;
            let got = backend.as_mut().map(|b| b.plan(&scene));
            match got {
                Some(Ok(p)) if p.status == "ok" && !p.waypoints.is_empty() => {
                    res.planner_ns += p.timings_ns.get("total").copied().unwrap_or(0);
                    res.degraded += p.degraded() as u32;
                    let n = track(opts.controller, world.ego.pose, &p.waypoints);
                    plan = Some(p);
                    n
                }
                _ => {
                    res.plan_failures += 1;
                    stop_step(world.ego.pose, 3.0)
                }
            }
        };
        if let Some(f) = frames.as_deref_mut() {
            f.push(frame(&world, step, plan.as_ref()));
        }
        // Actors react to what they see now, then everyone moves.
        world.step_actors();
        world.ego.set_pose(next);
        res.time_s = (step + 1) as f64 * DT;
        let (d, reached) = goal_status(&world, &sc.goal);
        res.goal_m = d;
        if let Some(kind) = world.ego_collision() {
            res.outcome = Outcome::Collision;
            res.collision_kind = Some(kind);
            break;
        }
        if reached {
            res.outcome = Outcome::Success;
            break;
        }
    }
    if let Some(f) = frames {
        f.push(frame(&world, world.step, None));
    }
    if let Some(obs) = observer {
        obs(&world, None);
    }
    res.brakes = world.brake_events();
    Ok(res)
}

fn frame(world: &World, step: u64, plan: Option<&Plan>) -> Frame {
    let pts = |v: &[[f32; 2]]| {
        v.iter()
            .map(|p| V2::new(p[0] as f64, p[1] as f64))
            .collect()
    };
    Frame {
        t: step as f64 * DT,
        ego: world.ego.obb(),
        actors: world
            .actors
            .iter()
            .enumerate()
            .filter(|(_, a)| a.active)
            .map(|(i, a)| (i, a.veh.obb()))
            .collect(),
        plan: plan.map_or(Vec::new(), |p| {
            p.waypoints
                .iter()
                .map(|w| V2::new(w.x as f64, w.y as f64))
                .collect()
        }),
        predictions: plan.map_or(Vec::new(), |p| {
            p.predictions
                .iter()
                .filter_map(|pr| {
                    let t = pr.trajectories.first()?;
                    Some((
                        (pr.id as usize).saturating_sub(1),
                        t.probability,
                        pts(&t.points),
                    ))
                })
                .collect()
        }),
    }
}
