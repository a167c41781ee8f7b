//! One closed-loop episode: build the planner's scene from the simulated
//! present and past, move the ego, step the actors, and stop at success,
//! collision or the timer.

use crate::backend::PlannerBackend;
use crate::ego::{stop_step, track, Baseline, Controller};
use crate::geom::{clip_to_disc, plan_point_at, wrap_angle, Obb, V2};
use crate::predictor::Predictor;
use crate::rng::mix;
use crate::scenario::{GoalDef, Scenario};
use crate::world::{route_polyline, CollisionKind, Pose, Vehicle, World, DT};
use rp_proto::{
    Agent, AgentClass, BoundarySpec, GoalSpec, LaneSpec, ObstacleSpec, ParamOverrides, Plan,
    PoseSpec, Scene, SignalState, StopKind, StopLineSpec, Waypoint, MAX_ACTORS, MAX_BOUNDARIES,
    MAX_BOUNDARY_POINTS, MAX_GOAL_POINTS, MAX_LANES, MAX_LANE_LINKS, MAX_LANE_POINTS,
    MAX_OBSTACLES, MAX_ROUTE_LANES, MAX_YIELD_LINKS,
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
    /// The engine's rule-based planner alone (mode `rule`: IDM proposals
    /// scored against constant-velocity forecasts, the engine's stage 0).
    Baseline,
    /// The simulator's own rule-based ego (IDM along the route + gap
    /// acceptance), no planner: the `baseline` of earlier measurements.
    BaselineIdm,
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
            Variant::BaselineIdm,
        ]
    }

    /// True for the variants planned by the engine (all but
    /// [`Variant::BaselineIdm`]).
    pub fn needs_planner(&self) -> bool {
        *self != Variant::BaselineIdm
    }

    /// Report name: `reactive`, `nonreactive`, `interp-0.2`, …, `baseline`,
    /// `baseline-idm`.
    pub fn name(&self) -> String {
        match self {
            Variant::Reactive => "reactive".into(),
            Variant::NonReactive => "nonreactive".into(),
            Variant::Interpolated(f) => format!("interp-{f:.1}"),
            Variant::Baseline => "baseline".into(),
            Variant::BaselineIdm => "baseline-idm".into(),
        }
    }

    /// Parses a report name (`interp-F` takes any fraction in (0, 1]).
    pub fn parse(s: &str) -> Result<Variant, String> {
        match s {
            "reactive" => Ok(Variant::Reactive),
            "nonreactive" => Ok(Variant::NonReactive),
            "baseline" => Ok(Variant::Baseline),
            "baseline-idm" => Ok(Variant::BaselineIdm),
            _ => s
                .strip_prefix("interp-")
                .and_then(|f| f.parse::<f32>().ok())
                .filter(|f| *f > 0.0 && *f <= 1.0)
                .map(Variant::Interpolated)
                .ok_or_else(|| {
                    format!("unknown variant {s} (reactive, nonreactive, interp-F, baseline, baseline-idm)")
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
    /// λ_c, weight of the expected actor energies, sent with every request
    /// when set. None (the default): not sent, so the planner uses its own
    /// default, the λ_c its weights carry (12 for the built-in learned
    /// weights, 16 for weights/handset.json).
    pub lambda_c: Option<f32>,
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
    /// External predictor stand-in filling `Agent.predictions`.
    pub predictor: Predictor,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            samples: 32,
            horizon: 30,
            lambda_b: 1.0,
            lambda_c: None,
            nonreactive_lambda_b: None,
            w_goal: None,
            controller: Controller::Perfect,
            max_actors: 12,
            sense_radius_m: 60.0,
            predictor: Predictor::None,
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
    /// The ego's box touched a drivable-area boundary.
    Offroad,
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
    /// The actors' traffic ([`Scenario::traffic`]).
    pub traffic: crate::traffic::Traffic,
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
    /// Steps simulated.
    pub steps: u32,
    /// Steps after which the ego's speed exceeded its lane's limit + 1 m/s.
    pub overspeed_steps: u32,
    /// Plans compared with the previous plan (steps with both).
    pub plans_compared: u32,
    /// Of those, plans more than [`FLIP_M`] from the previous plan at
    /// t = [`FLIP_T`] (same absolute time).
    pub plan_flips: u32,
    /// Largest |longitudinal jerk| of the ego, m/s³ (10 Hz differences).
    pub max_jerk: f64,
    /// Actor brake events the ego caused ([`crate::world::World::step_actors`]:
    /// a deceleration rising above 3 m/s² while the ego was the vehicle
    /// the actor braked for, or was crossing or merging into its path
    /// ahead where the actor had right of way).
    pub forced_brakes: u32,
    /// Times the ego's front crossed a signal's stop line at red, or at
    /// amber when at the amber's onset it could have stopped at 3 m/s².
    pub red_violations: u32,
    /// Smallest bumper gap to the vehicle ahead while the ego stood still
    /// (speed < 0.1 m/s), m; `None` if it never stood still behind one
    /// within 30 m.
    pub standstill_gap_min: Option<f64>,
    /// Plans whose validator verdict was `replaced`.
    pub validator_replaced: u32,
}

/// Deceleration at which the ego could have stopped for an amber, m/s².
pub const AMBER_EGO_DECEL: f64 = 3.0;

/// Stop-line crossings of the ego at red, or at amber it could have
/// stopped for ([`EpisodeResult::red_violations`]).
#[derive(Debug, Clone, Default)]
pub struct RedMeter {
    /// Per world lane: the ego front's arc length along it at the last
    /// step when the ego was on it.
    last_s: Vec<Option<f64>>,
    /// Per world lane: at the onset of the current amber, could the ego
    /// have stopped (true when it was not on the lane then).
    could_stop: Vec<bool>,
    last_state: Vec<Option<SignalState>>,
    /// Violations so far.
    pub violations: u32,
}

impl RedMeter {
    /// Records the world after a step (the ego at its new pose, the
    /// lights at the new time).
    pub fn record(&mut self, world: &World) {
        let n = world.lanes.len();
        if self.last_s.len() != n {
            self.last_s = vec![None; n];
            self.could_stop = vec![true; n];
            self.last_state = vec![None; n];
        }
        let e = world.ego.pose;
        let dir = V2::from_heading(e.heading);
        let front = V2::new(e.x, e.y) + dir.scale(world.ego.length / 2.0);
        for (i, l) in world.lanes.iter().enumerate() {
            let Some(st) = l.stop.filter(|st| st.kind == StopKind::Signal) else {
                continue;
            };
            let state = world.lane_signal(i).map_or(SignalState::Unknown, |s| s.0);
            let pr = l.line.project(front);
            let on = (l.line.point_at(pr.s) - front).norm() <= l.half_width + 0.5
                && wrap_angle(e.heading - l.line.heading_at(pr.s)).abs() < 45f64.to_radians();
            if state == SignalState::Amber && self.last_state[i] != Some(SignalState::Amber) {
                let d = st.s - pr.s;
                self.could_stop[i] =
                    !on || d < 0.0 || d >= e.speed * e.speed / (2.0 * AMBER_EGO_DECEL);
            }
            if on {
                if let Some(prev) = self.last_s[i] {
                    if prev < st.s && pr.s >= st.s {
                        let bad = match state {
                            SignalState::Red | SignalState::Unknown => true,
                            SignalState::Amber => self.could_stop[i],
                            SignalState::Green => false,
                        };
                        self.violations += bad as u32;
                    }
                }
                self.last_s[i] = Some(pr.s);
            } else {
                self.last_s[i] = None;
            }
            self.last_state[i] = Some(state);
        }
    }
}

/// Bumper gap from the ego's front to the nearest vehicle ahead in its
/// path (an active actor heading within 45° of the ego's heading, whose
/// box points lie ahead of the ego's front, within
/// half the ego's width + 0.5 m of its centre line), m, if within 30 m.
pub fn gap_ahead(world: &World) -> Option<f64> {
    let e = world.ego.pose;
    let dir = V2::from_heading(e.heading);
    let c = V2::new(e.x, e.y);
    let half_l = world.ego.length / 2.0;
    let half_w = world.ego.width / 2.0 + 0.5;
    let mut best: Option<f64> = None;
    let same_way = |h: f64| wrap_angle(h - e.heading).abs() < 45f64.to_radians();
    for a in world
        .actors
        .iter()
        .filter(|a| a.active && same_way(a.veh.pose.heading))
    {
        for p in a.veh.obb().probe_points() {
            let rel = p - c;
            let lon = rel.dot(dir);
            let lat = dir.cross(rel);
            if lon > half_l && lat.abs() <= half_w && lon - half_l <= 30.0 {
                let g = lon - half_l;
                if best.is_none_or(|b| g < b) {
                    best = Some(g);
                }
            }
        }
    }
    best
}

/// Overspeed tolerance above a lane's limit, m/s.
pub const OVERSPEED_TOL: f64 = 1.0;
/// Plan-flip threshold, m.
pub const FLIP_M: f64 = 1.0;
/// Plan-flip comparison time after the new plan's stamp, s.
pub const FLIP_T: f64 = 1.0;

/// Whether a new plan differs from the previous one by more than
/// [`FLIP_M`] at [`FLIP_T`] after the new plan's stamp; the previous plan
/// was stamped `prev_t` s (≤ 0) before it and started at `prev_start`, the
/// new one at `start`. `None` when the previous plan does not reach that far.
pub fn plan_flip(
    plan: &[Waypoint],
    start: V2,
    prev: &[Waypoint],
    prev_start: V2,
    prev_t: f64,
) -> Option<bool> {
    let a = plan_point_at(plan, start, FLIP_T)?;
    let b = plan_point_at(prev, prev_start, FLIP_T - prev_t)?;
    Some((a - b).norm() > FLIP_M)
}

/// Per-step ego metrics of an episode: overspeed steps and the largest
/// |jerk| from 10 Hz speed differences (the past before t = 0 is at
/// constant speed, so the acceleration before the first step is 0).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EgoMeter {
    /// Steps recorded.
    pub steps: u32,
    /// Steps with speed > limit + [`OVERSPEED_TOL`].
    pub overspeed_steps: u32,
    /// Largest |jerk|, m/s³.
    pub max_jerk: f64,
    last: Option<(f64, f64)>,
}

impl EgoMeter {
    /// A meter whose speed before the first step was `v0` at rest
    /// acceleration.
    pub fn new(v0: f64) -> EgoMeter {
        EgoMeter {
            last: Some((v0, 0.0)),
            ..EgoMeter::default()
        }
    }

    /// Records the ego's speed after a step and the limit of its lane.
    pub fn record(&mut self, speed: f64, limit: f64) {
        self.steps += 1;
        self.overspeed_steps += (speed > limit + OVERSPEED_TOL) as u32;
        if let Some((v, a)) = self.last {
            let a1 = (speed - v) / DT;
            self.max_jerk = self.max_jerk.max(((a1 - a) / DT).abs());
            self.last = Some((speed, a1));
        } else {
            self.last = Some((speed, 0.0));
        }
    }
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
    /// True when the ego left the drivable area.
    pub fn offroad(&self) -> bool {
        self.outcome == Outcome::Offroad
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
        predictions: Vec::new(),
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

/// The previous plan the ego is following: its waypoints (`t` relative to
/// its own stamp), how long before now it was stamped (s, ≤ 0) and where
/// the ego was then.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PrevPlan {
    /// Waypoints, `t` relative to the plan's stamp.
    pub waypoints: Vec<Waypoint>,
    /// Stamp relative to now, s (≤ 0).
    pub t: f64,
    /// Ego position at the plan's stamp.
    pub start: V2,
}

/// The planner's view of the world now: the ego with its last second, the
/// nearest actors within the perception radius (id = actor index + 1),
/// the map lanes clipped to a window around the ego with their width and
/// links (re-indexed to the lanes sent), the route as indices of the lanes
/// sent, the boundaries clipped to the sensing disc, the goal and the
/// previous plan.
pub fn build_scene(
    world: &World,
    sc: &Scenario,
    params: ParamOverrides,
    opts: &SimOptions,
    prev: Option<&PrevPlan>,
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
    // (distance, world lane, window [lo, hi], lane)
    let mut lanes: Vec<(f64, usize, f64, f64, LaneSpec)> = world
        .lanes
        .iter()
        .enumerate()
        .filter(|(_, l)| !l.traffic_only)
        .filter_map(|(i, l)| {
            let pr = l.line.project(e);
            let (back, ahead) = lane_window(l.line.heading_at(pr.s), world.ego.pose.heading);
            let (lo, hi) = (
                (pr.s - back).clamp(0.0, l.line.length()),
                (pr.s + ahead).clamp(0.0, l.line.length()),
            );
            let pts = l.line.window_points(lo, hi, MAX_LANE_POINTS);
            (pr.d.abs() <= opts.sense_radius_m && pts.len() >= 2).then(|| {
                let mut spec = LaneSpec::new(l.speed_limit as f32, to_f32(&pts));
                spec.width = (2.0 * l.half_width) as f32;
                spec.stop_line =
                    l.stop
                        .filter(|st| st.s >= lo && st.s <= hi)
                        .map(|st| StopLineSpec {
                            kind: st.kind,
                            s: Some((st.s - lo) as f32),
                            signal: (st.kind == StopKind::Signal).then(|| {
                                world.lane_signal(i).map_or(SignalState::Unknown, |s| s.0)
                            }),
                            signal_t: 0.0,
                        });
                (pr.d.abs(), i, lo, hi, spec)
            })
        })
        .collect();
    lanes.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    lanes.truncate(MAX_LANES);
    let mut sent_of: Vec<Option<usize>> = vec![None; world.lanes.len()];
    for (k, l) in lanes.iter().enumerate() {
        sent_of[l.1] = Some(k);
    }
    let sent = |w: usize| sent_of[w];
    // Links whose join lies inside both windows.
    let mut links: Vec<(usize, usize)> = Vec::new();
    for k in &world.links {
        let (Some(a), Some(b)) = (sent(k.from), sent(k.to)) else {
            continue;
        };
        let la = &world.lanes[k.from].line;
        let (_, _, _, a_hi, _) = lanes[a];
        let (_, _, b_lo, b_hi, _) = lanes[b];
        if a_hi >= la.length() - 1.0 && k.to_s >= b_lo - 1.0 && k.to_s <= b_hi + 1.0 {
            links.push((a, b));
        }
    }
    for &(a, b) in &links {
        if lanes[a].4.successors.len() < MAX_LANE_LINKS {
            lanes[a].4.successors.push(b as u8);
        }
        if lanes[b].4.predecessors.len() < MAX_LANE_LINKS {
            lanes[b].4.predecessors.push(a as u8);
        }
    }
    // Right of way in force, re-indexed to the lanes sent.
    for l in lanes.iter_mut() {
        let w = l.1;
        if !world.yields_in_force(w) {
            continue;
        }
        l.4.yield_to = world.lanes[w]
            .yield_to
            .iter()
            .filter_map(|&j| sent(j))
            .map(|j| j as u8)
            .take(MAX_YIELD_LINKS)
            .collect();
    }
    let mut route: Vec<u8> = Vec::new();
    for n in &sc.ego.route {
        let idx = world
            .lanes
            .iter()
            .position(|l| &l.name == n && !l.traffic_only)
            .and_then(sent);
        if let Some(i) = idx {
            if !route.contains(&(i as u8)) && route.len() < MAX_ROUTE_LANES {
                route.push(i as u8);
            }
        }
    }
    let goal = match &sc.goal {
        GoalDef::Point { x, y, .. } => GoalSpec::Point {
            x: *x as f32,
            y: *y as f32,
        },
        GoalDef::Lane { lane, .. } => world
            .lanes
            .iter()
            .find(|l| &l.name == lane)
            .map(|l| {
                let pr = l.line.project(e);
                GoalSpec::Lane {
                    points: to_f32(&l.line.window_points(
                        pr.s - WINDOW_BACK_M,
                        pr.s + WINDOW_AHEAD_M,
                        MAX_GOAL_POINTS,
                    )),
                }
            })
            .unwrap_or(GoalSpec::None),
        GoalDef::Route { .. } if route.is_empty() => GoalSpec::None,
        GoalDef::Route { .. } => GoalSpec::Route,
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
    let boundaries = sense_boundaries(world, e, opts.sense_radius_m + 20.0);
    let (prev_plan, prev_plan_t) = match prev {
        Some(p) if !p.waypoints.is_empty() => (p.waypoints.clone(), p.t),
        _ => (Vec::new(), 0.0),
    };
    Scene {
        seq: world.step,
        client_id: 0,
        flags: 0,
        episode: episode_id(sc, params.mode.as_deref()),
        scene_time_ns: SCENE_CLOCK_START_NS + world.step * (DT * 1e9).round() as u64,
        ego: agent(0, &world.ego),
        actors: near
            .iter()
            .map(|&(_, i)| agent(i as u32 + 1, &world.actors[i].veh))
            .collect(),
        goal,
        lanes: lanes.into_iter().map(|l| l.4).collect(),
        obstacles: obstacles.into_iter().map(|o| o.1).collect(),
        boundaries,
        route,
        params,
        prev_plan,
        prev_plan_t,
    }
}

/// Scene time (`Scene.scene_time_ns`) of an episode's first step, ns: the
/// simulation clock starts at 1 s, so no step's time is 0, which on the
/// wire means "not given".
pub const SCENE_CLOCK_START_NS: u64 = 1_000_000_000;

/// The stable id of a scenario's episode (`Scene.episode`): a hash of
/// its template name, seed and the planner mode it is driven with (the
/// same seed under two variants is two streams), never 0.
pub fn episode_id(sc: &Scenario, mode: Option<&str>) -> u64 {
    let fnv = |h: u64, bytes: &[u8]| {
        bytes
            .iter()
            .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
    };
    let h = fnv(0xcbf2_9ce4_8422_2325, sc.template.as_bytes());
    let h = fnv(h ^ 0xff, mode.unwrap_or("").as_bytes());
    mix(h ^ mix(sc.seed)) | 1
}

/// Lane window sent behind the ego (along the ego's heading), m.
pub const WINDOW_BACK_M: f64 = 20.0;
/// Lane window sent ahead of the ego (along the ego's heading), m.
pub const WINDOW_AHEAD_M: f64 = 80.0;

/// The window of a lane to send, as arc length (behind, ahead) of the
/// ego's projection along the lane's own direction: 20 m behind and 80 m
/// ahead of the ego in the ego's direction of travel, so a lane running
/// against the ego (oncoming traffic) is sent over the same stretch of
/// road, where the traffic that meets the ego comes from, and not 80 m
/// behind the ego.
pub fn lane_window(lane_heading: f64, ego_heading: f64) -> (f64, f64) {
    if (lane_heading - ego_heading).cos() < 0.0 {
        (WINDOW_AHEAD_M, WINDOW_BACK_M)
    } else {
        (WINDOW_BACK_M, WINDOW_AHEAD_M)
    }
}

/// The boundaries within `radius` of `center`: each cut to the disc (a
/// closed polygon wholly inside stays closed), pieces longer than
/// [`MAX_BOUNDARY_POINTS`] points split (sharing their end points), the
/// nearest [`MAX_BOUNDARIES`] pieces.
pub fn sense_boundaries(world: &World, center: V2, radius: f64) -> Vec<BoundarySpec> {
    let mut out: Vec<(f64, BoundarySpec)> = Vec::new();
    for b in &world.boundaries {
        for (pts, closed) in clip_to_disc(&b.points, b.closed, center, radius) {
            let dist = |p: &[V2]| {
                p.windows(2)
                    .map(|w| seg_dist(center, w[0], w[1]))
                    .fold(f64::INFINITY, f64::min)
            };
            if closed && pts.len() <= MAX_BOUNDARY_POINTS {
                let mut ring = pts.clone();
                ring.push(pts[0]);
                out.push((
                    dist(&ring),
                    BoundarySpec {
                        kind: b.kind,
                        closed: true,
                        points: to_f32(&pts),
                    },
                ));
                continue;
            }
            let mut pts = pts;
            if closed {
                pts.push(pts[0]);
            }
            let mut i = 0;
            while i + 1 < pts.len() {
                let j = (i + MAX_BOUNDARY_POINTS - 1).min(pts.len() - 1);
                out.push((
                    dist(&pts[i..=j]),
                    BoundarySpec {
                        kind: b.kind,
                        closed: false,
                        points: to_f32(&pts[i..=j]),
                    },
                ));
                i = j;
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.truncate(MAX_BOUNDARIES);
    out.into_iter().map(|b| b.1).collect()
}

fn seg_dist(p: V2, a: V2, b: V2) -> f64 {
    let d = b - a;
    let l2 = d.dot(d);
    let t = if l2 > 0.0 {
        ((p - a).dot(d) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d.scale(t) - p).norm()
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
        Variant::Reactive | Variant::BaselineIdm => ("reactive", None),
        Variant::Baseline => ("rule", None),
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
        lambda_c: opts.lambda_c,
        w_goal: opts.w_goal,
        samples: Some(opts.samples),
        horizon: Some(opts.horizon),
        seed: Some(mix(scenario_seed.wrapping_mul(0x1_0000_0001) ^ step) | 1),
        // The engine's configuration decides (`--prune-mass`, `--params`).
        prune_mass: None,
        lbp_stop: None,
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
        GoalDef::Route {
            from_s,
            tolerance_m,
            heading_tol_deg,
        } => {
            let last = world
                .lanes
                .iter()
                .find(|l| !l.traffic_only && world_route_last(world).is_some_and(|n| n == l.name));
            let Some(l) = last else {
                return (f64::INFINITY, false);
            };
            let pr = l.line.project(c);
            let dh = wrap_angle(p.heading - l.line.heading_at(pr.s)).abs();
            let d = pr.d.abs();
            let on = d <= *tolerance_m && dh <= heading_tol_deg.to_radians();
            let reached = on && pr.s >= *from_s && pr.s <= l.line.length();
            // Distance: along the last lane to the end region when on it,
            // else straight to the region's start plus its offset.
            let start = l.line.point_at(from_s.clamp(0.0, l.line.length()));
            let dist = if on {
                (*from_s - pr.s).max(0.0)
            } else {
                (c - start).norm()
            };
            (dist, reached)
        }
    }
}

fn world_route_last(world: &World) -> Option<&str> {
    world.route.last().map(|s| s.as_str())
}

/// Runs one episode. `backend` is required for every variant except
/// [`Variant::BaselineIdm`]; `frames` (if given) receives every step.
pub fn run_episode(
    sc: &Scenario,
    variant: Variant,
    backend: Option<&mut dyn PlannerBackend>,
    opts: &SimOptions,
    frames: Option<&mut Vec<Frame>>,
) -> Result<EpisodeResult, String> {
    run_episode_observed(
        sc,
        variant,
        backend,
        opts,
        Watch {
            frames,
            observer: None,
            past_end_steps: 0,
        },
    )
}

/// Sees every step of an episode: the world before anyone moves and the
/// scene the ego's planner gets (for the IDM baseline, the scene a reactive
/// planner would get); after the last step once more with no scene.
pub type Observer<'o> = &'o mut dyn FnMut(&World, Option<&Scene>);

/// What watches an episode besides its result ([`run_episode_observed`]).
#[derive(Default)]
pub struct Watch<'a> {
    /// Receives every step.
    pub frames: Option<&'a mut Vec<Frame>>,
    /// Sees every step's world and scene (the recorder's hook).
    pub observer: Option<Observer<'a>>,
    /// Steps the world runs on after the episode ended (the actors as
    /// always, the ego braking at 3 m/s²), each seen with no scene.
    pub past_end_steps: usize,
}

/// [`run_episode`] watched by [`Watch`]; the result is the episode's,
/// unchanged by what watches it.
pub fn run_episode_observed(
    sc: &Scenario,
    variant: Variant,
    backend: Option<&mut dyn PlannerBackend>,
    opts: &SimOptions,
    watch: Watch<'_>,
) -> Result<EpisodeResult, String> {
    let Watch {
        mut frames,
        mut observer,
        past_end_steps,
    } = watch;
    let mut world = World::new(sc)?;
    let mut baseline = if variant == Variant::BaselineIdm {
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
        traffic: sc.traffic,
        outcome: Outcome::Timeout,
        time_s: 0.0,
        goal_m: goal_status(&world, &sc.goal).0,
        brakes: 0,
        plans: 0,
        plan_failures: 0,
        degraded: 0,
        planner_ns: 0,
        collision_kind: None,
        steps: 0,
        overspeed_steps: 0,
        plans_compared: 0,
        plan_flips: 0,
        max_jerk: 0.0,
        forced_brakes: 0,
        red_violations: 0,
        standstill_gap_min: None,
        validator_replaced: 0,
    };
    let mut red = RedMeter::default();
    let with_predictions = |scene: &mut Scene, world: &World, prev: Option<&PrevPlan>| {
        if opts.predictor != Predictor::None {
            let fut = crate::predictor::ego_future(
                world.ego.pose,
                prev.map(|q| (q.waypoints.as_slice(), q.t, q.start)),
            );
            crate::predictor::fill(opts.predictor, world, &fut, scene, sc.seed);
        }
    };
    let max_steps = (sc.timer_s / DT).round() as u64;
    let mut meter = EgoMeter::new(world.ego.pose.speed);
    let mut prev: Option<PrevPlan> = None;
    for step in 0..max_steps {
        let mut plan: Option<Plan> = None;
        let here = V2::new(world.ego.pose.x, world.ego.pose.y);
        let next = if let Some(b) = baseline.as_mut() {
            if let Some(obs) = observer.as_deref_mut() {
                let v = Variant::Reactive;
                let mut scene = build_scene(
                    &world,
                    sc,
                    overrides(v, opts, sc.seed, step),
                    opts,
                    prev.as_ref(),
                );
                with_predictions(&mut scene, &world, prev.as_ref());
                obs(&world, Some(&scene));
            }
            b.step(&world)
        } else {
            let mut scene = build_scene(
                &world,
                sc,
                overrides(variant, opts, sc.seed, step),
                opts,
                prev.as_ref(),
            );
            with_predictions(&mut scene, &world, prev.as_ref());
            if let Some(obs) = observer.as_deref_mut() {
                obs(&world, Some(&scene));
            }
            res.plans += 1;
            let got = backend.as_mut().map(|b| b.plan(&scene));
            if let Some(Ok(p)) = &got {
                res.validator_replaced += (p.validator == "replaced") as u32;
            }
            match got {
                Some(Ok(p)) if p.status == "ok" && !p.waypoints.is_empty() => {
                    res.planner_ns += p.timings_ns.get("total").copied().unwrap_or(0);
                    res.degraded += p.degraded() as u32;
                    if let Some(q) = &prev {
                        if let Some(f) = plan_flip(&p.waypoints, here, &q.waypoints, q.start, q.t) {
                            res.plans_compared += 1;
                            res.plan_flips += f as u32;
                        }
                    }
                    let n = track(opts.controller, world.ego.pose, &p.waypoints);
                    prev = Some(PrevPlan {
                        waypoints: p.waypoints.clone(),
                        t: 0.0,
                        start: here,
                    });
                    plan = Some(p);
                    n
                }
                _ => {
                    res.plan_failures += 1;
                    stop_step(world.ego.pose, 3.0)
                }
            }
        };
        // The plan being followed ages by a step; once its horizon has
        // passed it is no longer sent.
        if let Some(q) = prev.as_mut() {
            q.t -= DT;
            let end = q.waypoints.last().map_or(0.0, |w| w.t as f64);
            if -q.t >= end - 1e-6 {
                prev = None;
            }
        }
        if let Some(f) = frames.as_deref_mut() {
            f.push(frame(&world, step, plan.as_ref()));
        }
        // Actors react to what they see now, then everyone moves.
        world.step_actors();
        world.ego.set_pose(next);
        res.time_s = (step + 1) as f64 * DT;
        meter.record(world.ego.pose.speed, world.ego_speed_limit());
        red.record(&world);
        if world.ego.pose.speed < 0.1 {
            if let Some(g) = gap_ahead(&world) {
                res.standstill_gap_min = Some(res.standstill_gap_min.map_or(g, |m: f64| m.min(g)));
            }
        }
        let (d, reached) = goal_status(&world, &sc.goal);
        res.goal_m = d;
        if let Some(kind) = world.ego_collision() {
            res.outcome = Outcome::Collision;
            res.collision_kind = Some(kind);
            break;
        }
        if world.ego_offroad().is_some() {
            res.outcome = Outcome::Offroad;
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
    res.brakes = world.brake_events();
    res.forced_brakes = world.forced_brakes();
    res.red_violations = red.violations;
    res.steps = meter.steps;
    res.overspeed_steps = meter.overspeed_steps;
    res.max_jerk = meter.max_jerk;
    if let Some(obs) = observer {
        obs(&world, None);
        // Past the end (recording only): the actors keep driving and
        // reacting, the ego brakes at 3 m/s² where it is.
        for _ in 0..past_end_steps {
            world.step_actors();
            world.ego.set_pose(stop_step(world.ego.pose, 3.0));
            obs(&world, None);
        }
    }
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
