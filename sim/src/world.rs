//! The simulated world: lanes, static obstacles, the ego and actors that
//! follow their lanes with the Intelligent Driver Model and basic hazard
//! detection (any vehicle whose box reaches into the lane corridor ahead,
//! within the detection range, is a leader).

use crate::geom::{wrap_angle, Obb, Polyline, V2};
use crate::scenario::{ActorParams, Scenario};
use std::collections::VecDeque;

/// Simulation step, s (10 Hz).
pub const DT: f64 = 0.1;
/// Poses kept per vehicle (1 s at 10 Hz, the planner's history capacity).
pub const HISTORY: usize = 10;
/// Deceleration that counts as a brake event, m/s².
pub const BRAKE_DECEL: f64 = 3.0;
/// Extra corridor half-width of a fully polite actor, m.
pub const POLITE_MARGIN: f64 = 0.5;

/// A lane with its geometry.
#[derive(Debug, Clone)]
pub struct LaneGeo {
    /// Name from the scenario.
    pub name: String,
    /// Speed limit, m/s.
    pub speed_limit: f64,
    /// Half of the lane width, m.
    pub half_width: f64,
    /// Centreline.
    pub line: Polyline,
    /// A traffic path only (never sent to the planner).
    pub traffic_only: bool,
}

/// A drivable-area boundary in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundaryGeo {
    /// Kind.
    pub kind: rp_proto::BoundaryKind,
    /// The last point joins the first.
    pub closed: bool,
    /// Points, m.
    pub points: Vec<V2>,
}

impl BoundaryGeo {
    /// The boundary's segments.
    pub fn segments(&self) -> impl Iterator<Item = (V2, V2)> + '_ {
        let n = self.points.len();
        let segs = if self.closed { n } else { n.saturating_sub(1) };
        (0..segs).map(move |i| (self.points[i], self.points[(i + 1) % n]))
    }

    /// True when the box touches one of the segments.
    pub fn touches(&self, b: &Obb) -> bool {
        let r = b.length.hypot(b.width) / 2.0;
        self.segments().any(|(p, q)| {
            // Cheap reject: the segment's distance from the box centre.
            let d = q - p;
            let l2 = d.dot(d);
            let t = if l2 > 0.0 {
                ((b.center - p).dot(d) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p + d.scale(t) - b.center).norm() <= r && b.touches_segment(p, q)
        })
    }
}

/// A successor link of the lane graph: lane `from` leads to lane `to`,
/// which it joins at arc length `to_s` (0 for an end-to-start join).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneLink {
    /// Index into [`World::lanes`] of the lane that ends.
    pub from: usize,
    /// Index of the lane it leads to.
    pub to: usize,
    /// Arc length along `to` of the join, m.
    pub to_s: f64,
}

/// Join distance of the lane graph: a lane whose start lies within this of
/// another's end (headings within 30°) is its successor, m.
pub const JOIN_TOL_M: f64 = 0.5;

/// The lane graph of map lanes (not `traffic_only`): end-to-start joins
/// (within [`JOIN_TOL_M`], headings within 30°) and every consecutive pair
/// of `route` lanes (which may join mid-lane, e.g. an entry onto a ring).
pub fn lane_links(lanes: &[LaneGeo], route: &[String]) -> Vec<LaneLink> {
    let mut out: Vec<LaneLink> = Vec::new();
    for (a, la) in lanes.iter().enumerate() {
        if la.traffic_only {
            continue;
        }
        let end = la.line.length();
        let (pa, ha) = (la.line.point_at(end), la.line.heading_at(end));
        for (b, lb) in lanes.iter().enumerate() {
            if a == b || lb.traffic_only {
                continue;
            }
            let p0 = lb.line.point_at(0.0);
            let dh = wrap_angle(lb.line.heading_at(0.0) - ha).abs();
            if (p0 - pa).norm() <= JOIN_TOL_M && dh < 30f64.to_radians() {
                out.push(LaneLink {
                    from: a,
                    to: b,
                    to_s: 0.0,
                });
            }
        }
    }
    let idx = |n: &String| lanes.iter().position(|l| &l.name == n && !l.traffic_only);
    for w in route.windows(2) {
        let (Some(a), Some(b)) = (idx(&w[0]), idx(&w[1])) else {
            continue;
        };
        if a != b && !out.iter().any(|l| l.from == a && l.to == b) {
            let end = lanes[a].line.point_at(lanes[a].line.length());
            out.push(LaneLink {
                from: a,
                to: b,
                to_s: lanes[b].line.project(end).s,
            });
        }
    }
    out
}

/// One pose of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub heading: f64,
    /// Speed, m/s.
    pub speed: f64,
}

/// What an ego collision was with, judged from the boxes' poses at contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CollisionKind {
    /// A static obstacle (e.g. the barrier at a dropped lane's end).
    Obstacle,
    /// An actor heading the same way (within 45°) from behind the ego:
    /// the actor ran into the ego (it did not yield, or the ego cut in or
    /// braked in front of it).
    RearEnded,
    /// An actor heading the same way ahead of (or beside) the ego's centre:
    /// the ego ran into it.
    EgoIntoLeader,
    /// An actor crossing or oncoming (heading differs by 45° or more).
    Crossing,
}

impl CollisionKind {
    /// Short name used in CSV and tables.
    pub fn name(self) -> &'static str {
        match self {
            CollisionKind::Obstacle => "obstacle",
            CollisionKind::RearEnded => "rear-ended",
            CollisionKind::EgoIntoLeader => "ego-into-leader",
            CollisionKind::Crossing => "crossing",
        }
    }
}

/// A vehicle's body, motion and recent past.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Current pose.
    pub pose: Pose,
    /// Longitudinal acceleration over the last step, m/s².
    pub accel: f64,
    /// Box length, m.
    pub length: f64,
    /// Box width, m.
    pub width: f64,
    /// Last [`HISTORY`] poses, oldest first; the last is the current one.
    pub history: VecDeque<Pose>,
}

impl Vehicle {
    /// A vehicle at `pose` whose history is filled by stepping back along
    /// `back(k)` (the pose k steps ago).
    pub fn new(length: f64, width: f64, back: impl Fn(usize) -> Pose) -> Vehicle {
        let history = (0..HISTORY).rev().map(&back).collect();
        Vehicle {
            pose: back(0),
            accel: 0.0,
            length,
            width,
            history,
        }
    }

    /// The box at the current pose.
    pub fn obb(&self) -> Obb {
        Obb::new(
            self.pose.x,
            self.pose.y,
            self.pose.heading,
            self.length,
            self.width,
        )
    }

    /// Moves to `pose` and appends it to the history.
    pub fn set_pose(&mut self, pose: Pose) {
        self.accel = (pose.speed - self.pose.speed) / DT;
        self.pose = pose;
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(pose);
    }

    fn center(&self) -> V2 {
        V2::new(self.pose.x, self.pose.y)
    }

    fn half_diagonal(&self) -> f64 {
        self.length.hypot(self.width) / 2.0
    }
}

/// An actor: a vehicle bound to a lane.
#[derive(Debug, Clone)]
pub struct Actor {
    /// Body and motion.
    pub veh: Vehicle,
    /// Index into [`World::lanes`].
    pub lane: usize,
    /// Arc length along the lane, m.
    pub s: f64,
    /// Behaviour.
    pub params: ActorParams,
    /// False once it has driven off the end of its lane.
    pub active: bool,
    /// Deceleration rising edges above [`BRAKE_DECEL`] so far.
    pub brake_events: u32,
    /// Steps each vehicle (0 = ego, 1 + i = actor i) has been in the
    /// corridor; a vehicle is a leader once this exceeds the reaction delay.
    seen: Vec<u32>,
    braking: bool,
}

/// The leader an actor reacts to: bumper gap, m, and speed along the lane, m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leader {
    /// Index of the vehicle (0 = ego, 1 + i = actor i).
    pub vehicle: usize,
    /// Gap from the follower's front to the leader's nearest point in the corridor, m.
    pub gap: f64,
    /// Leader speed projected on the lane direction, m/s (≥ 0).
    pub speed: f64,
}

/// Parameters of a corridor query.
#[derive(Debug, Clone, Copy)]
pub struct Corridor<'a> {
    /// Path watched.
    pub line: &'a Polyline,
    /// Own arc length, m.
    pub s: f64,
    /// Own length, m.
    pub length: f64,
    /// Corridor half-width, m.
    pub half_width: f64,
    /// Detection range ahead of the front bumper, m.
    pub range: f64,
    /// Require the whole box inside the corridor.
    pub fully_inside: bool,
}

impl Corridor<'_> {
    /// Where `other` reaches into this corridor ahead: gap and speed along
    /// the path, or `None`.
    pub fn probe(&self, me: V2, other: &Vehicle) -> Option<(f64, f64)> {
        let reach = self.range + self.length + other.half_diagonal() + 2.0;
        if (other.center() - me).norm() > reach {
            return None;
        }
        let lo = self.s - self.length;
        let hi = self.s + self.length / 2.0 + self.range + other.half_diagonal();
        let c = self.line.project_window(other.center(), lo, hi)?;
        if c.d.abs() > self.half_width + other.half_diagonal() {
            return None;
        }
        let front = self.s + self.length / 2.0;
        let obb = other.obb();
        let pts = obb.probe_points();
        let probes: &[V2] = if self.fully_inside { &pts[..4] } else { &pts };
        let mut nearest = f64::INFINITY;
        let mut inside = 0;
        for &p in probes {
            let Some(q) = self.line.project_window(p, c.s - 8.0, c.s + 8.0) else {
                continue;
            };
            if q.d.abs() <= self.half_width {
                inside += 1;
                if q.s > self.s {
                    nearest = nearest.min(q.s);
                }
            }
        }
        let all_in = !self.fully_inside || inside == probes.len();
        if !all_in || !nearest.is_finite() || nearest > front + self.range {
            return None;
        }
        let along = wrap_angle(other.pose.heading - self.line.heading_at(nearest)).cos();
        Some((
            (nearest - front).max(0.0),
            (other.pose.speed * along).max(0.0),
        ))
    }
}

/// IDM acceleration for speed `v` behind an optional leader, clamped to
/// `[-max_decel, max_accel]`.
pub fn idm_accel(p: &ActorParams, v: f64, leader: Option<(f64, f64)>) -> f64 {
    let v0 = p.desired_speed.max(0.1);
    let free = 1.0 - (v / v0).powi(4);
    let inter = leader.map_or(0.0, |(gap, vl)| {
        let s_star = p.min_gap_m
            + (v * p.headway_s + v * (v - vl) / (2.0 * (p.max_accel * p.comfort_decel).sqrt()))
                .max(0.0);
        (s_star / gap.max(0.1)).powi(2)
    });
    (p.max_accel * (free - inter)).clamp(-p.max_decel, p.max_accel)
}

/// Advances a longitudinal state by one step with acceleration `a`,
/// never reversing: returns (distance, new speed).
pub fn integrate(v: f64, a: f64) -> (f64, f64) {
    let v1 = v + a * DT;
    if v1 >= 0.0 {
        ((v + v1) / 2.0 * DT, v1)
    } else {
        (v * v / (2.0 * -a), 0.0)
    }
}

/// Lanes, obstacles, the ego and the actors.
#[derive(Debug, Clone)]
pub struct World {
    /// Lanes, in scenario order.
    pub lanes: Vec<LaneGeo>,
    /// Static obstacles.
    pub obstacles: Vec<Obb>,
    /// Drivable-area boundaries.
    pub boundaries: Vec<BoundaryGeo>,
    /// The lane graph ([`lane_links`]).
    pub links: Vec<LaneLink>,
    /// The ego's route (lane names, from the scenario).
    pub route: Vec<String>,
    /// The ego.
    pub ego: Vehicle,
    /// The actors.
    pub actors: Vec<Actor>,
    /// Steps taken.
    pub step: u64,
}

/// Joins route lanes: each next lane continues from the projection of the
/// previous end point.
pub fn route_polyline(lanes: &[LaneGeo], names: &[String]) -> Result<Polyline, String> {
    let mut pts: Vec<V2> = Vec::new();
    for n in names {
        let l = lanes
            .iter()
            .find(|l| &l.name == n)
            .ok_or_else(|| format!("route lane {n} does not exist"))?;
        let line = &l.line;
        let from = pts.last().map_or(0.0, |&p| line.project(p).s);
        if from > 0.0 {
            pts.push(line.point_at(from));
        }
        for (&p, &s) in line.points().iter().zip(line.arc_lengths()) {
            if s > from + 1e-6 || (from == 0.0 && s == 0.0) {
                pts.push(p);
            }
        }
    }
    Polyline::new(&pts).ok_or_else(|| "route is degenerate".to_string())
}

impl World {
    /// Builds the world of a scenario at t = 0, histories extrapolated
    /// backwards at constant speed along each vehicle's lane or route.
    pub fn new(sc: &Scenario) -> Result<World, String> {
        let lanes = sc
            .lanes
            .iter()
            .map(|l| {
                Ok(LaneGeo {
                    name: l.name.clone(),
                    speed_limit: l.speed_limit,
                    half_width: l.width / 2.0,
                    line: l.polyline()?,
                    traffic_only: l.traffic_only,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let route = route_polyline(&lanes, &sc.ego.route)?;
        fn along(line: &Polyline, s: f64, v: f64) -> impl Fn(usize) -> Pose + '_ {
            move |k: usize| {
                let sk = s - v * DT * k as f64;
                let p = line.point_at(sk);
                Pose {
                    x: p.x,
                    y: p.y,
                    heading: line.heading_at(sk),
                    speed: v,
                }
            }
        }
        let ego = Vehicle::new(
            sc.ego.length,
            sc.ego.width,
            along(&route, sc.ego.s, sc.ego.speed),
        );
        let n = sc.actors.len();
        let mut actors = Vec::with_capacity(n);
        for a in &sc.actors {
            let lane = lanes
                .iter()
                .position(|l| l.name == a.lane)
                .ok_or_else(|| format!("actor lane {} does not exist", a.lane))?;
            let veh = Vehicle::new(a.length, a.width, along(&lanes[lane].line, a.s, a.speed));
            actors.push(Actor {
                veh,
                lane,
                s: a.s,
                params: a.params,
                active: a.s < lanes[lane].line.length() - 1.0,
                brake_events: 0,
                seen: vec![0; n + 1],
                braking: false,
            });
        }
        let obstacles = sc
            .obstacles
            .iter()
            .map(|o| Obb::new(o.x, o.y, o.heading_deg.to_radians(), o.length, o.width))
            .collect();
        let lines: Vec<Polyline> = lanes.iter().map(|l| l.line.clone()).collect();
        let boundaries = sc
            .boundaries
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let (points, closed) = b.resolve(i, &sc.lanes, &lines)?;
                Ok(BoundaryGeo {
                    kind: b.kind,
                    closed,
                    points,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let links = lane_links(&lanes, &sc.ego.route);
        let mut w = World {
            lanes,
            obstacles,
            boundaries,
            links,
            route: sc.ego.route.clone(),
            ego,
            actors,
            step: 0,
        };
        // Whatever is in a corridor at t = 0 has been there for a while.
        for i in 0..w.actors.len() {
            for j in 0..=n {
                if w.in_corridor(i, j).is_some() {
                    w.actors[i].seen[j] = u32::MAX / 2;
                }
            }
        }
        Ok(w)
    }

    fn vehicle(&self, j: usize) -> Option<&Vehicle> {
        if j == 0 {
            Some(&self.ego)
        } else {
            self.actors.get(j - 1).filter(|a| a.active).map(|a| &a.veh)
        }
    }

    fn corridor(&self, i: usize) -> Corridor<'_> {
        let a = &self.actors[i];
        let lane = &self.lanes[a.lane];
        Corridor {
            line: &lane.line,
            s: a.s,
            length: a.veh.length,
            half_width: lane.half_width + POLITE_MARGIN * a.params.politeness.clamp(0.0, 1.0),
            range: a.params.detection_range_m,
            fully_inside: a.params.late_reactor,
        }
    }

    fn in_corridor(&self, i: usize, j: usize) -> Option<(f64, f64)> {
        if j == i + 1 {
            return None;
        }
        let other = self.vehicle(j)?;
        self.corridor(i).probe(self.actors[i].veh.center(), other)
    }

    /// The leader actor `i` reacts to now (updates its reaction counters).
    pub fn leader(&mut self, i: usize) -> Option<Leader> {
        let n = self.actors.len();
        let mut best: Option<Leader> = None;
        for j in 0..=n {
            let hit = self.in_corridor(i, j);
            let a = &mut self.actors[i];
            match hit {
                None => a.seen[j] = 0,
                Some((gap, speed)) => {
                    a.seen[j] = a.seen[j].saturating_add(1);
                    if a.seen[j] > a.params.reaction_delay_steps && best.is_none_or(|b| gap < b.gap)
                    {
                        best = Some(Leader {
                            vehicle: j,
                            gap,
                            speed,
                        });
                    }
                }
            }
        }
        best
    }

    /// Moves every active actor one step (all decide on the same state
    /// first), counting brake events. The ego is moved by the caller.
    pub fn step_actors(&mut self) {
        let n = self.actors.len();
        let mut acc = vec![0.0; n];
        for (i, a) in acc.iter_mut().enumerate() {
            if !self.actors[i].active {
                continue;
            }
            let lead = self.leader(i).map(|l| (l.gap, l.speed));
            let act = &self.actors[i];
            *a = idm_accel(&act.params, act.veh.pose.speed, lead);
        }
        for (a, &cmd) in self.actors.iter_mut().zip(&acc) {
            if !a.active {
                continue;
            }
            let (ds, v1) = integrate(a.veh.pose.speed, cmd);
            a.s += ds;
            let line = &self.lanes[a.lane].line;
            if a.s > line.length() - 1.0 {
                a.active = false;
                continue;
            }
            let p = line.point_at(a.s);
            a.veh.set_pose(Pose {
                x: p.x,
                y: p.y,
                heading: line.heading_at(a.s),
                speed: v1,
            });
            let braking = a.veh.accel < -BRAKE_DECEL;
            if braking && !a.braking {
                a.brake_events += 1;
            }
            a.braking = braking;
        }
        self.step += 1;
    }

    /// True when the ego's box touches an active actor or an obstacle.
    pub fn ego_collides(&self) -> bool {
        self.ego_collision().is_some()
    }

    /// What the ego's box touches, if anything (obstacles first, then the
    /// first actor in index order), classified by geometry.
    pub fn ego_collision(&self) -> Option<CollisionKind> {
        let e = self.ego.obb();
        if self.obstacles.iter().any(|o| o.intersects(&e)) {
            return Some(CollisionKind::Obstacle);
        }
        let a = self
            .actors
            .iter()
            .find(|a| a.active && a.veh.obb().intersects(&e))?;
        let ego = self.ego.pose;
        let dir = V2::from_heading(ego.heading);
        let rel = V2::new(a.veh.pose.x - ego.x, a.veh.pose.y - ego.y);
        let same_way =
            wrap_angle(a.veh.pose.heading - ego.heading).abs() < std::f64::consts::FRAC_PI_4;
        Some(match (same_way, rel.dot(dir) < 0.0) {
            (true, true) => CollisionKind::RearEnded,
            (true, false) => CollisionKind::EgoIntoLeader,
            (false, _) => CollisionKind::Crossing,
        })
    }

    /// The first boundary (index) the ego's box touches, if any.
    pub fn ego_offroad(&self) -> Option<usize> {
        let e = self.ego.obb();
        self.boundaries.iter().position(|b| b.touches(&e))
    }

    /// Speed limit of the lane the ego is in: the nearest lane running its
    /// way (heading within 60°) whose corridor holds the ego's centre; else
    /// the nearest lane running its way; else the nearest lane.
    pub fn ego_speed_limit(&self) -> f64 {
        let p = self.ego.pose;
        let c = V2::new(p.x, p.y);
        let mut inside: Option<(f64, f64)> = None;
        let mut same_way: Option<(f64, f64)> = None;
        let mut any: Option<(f64, f64)> = None;
        let better = |best: Option<(f64, f64)>, d: f64| best.is_none_or(|b| d < b.0);
        for l in &self.lanes {
            let pr = l.line.project(c);
            let d = pr.d.abs();
            let agrees = wrap_angle(p.heading - l.line.heading_at(pr.s)).abs() < 60f64.to_radians();
            if better(any, d) {
                any = Some((d, l.speed_limit));
            }
            if agrees && better(same_way, d) {
                same_way = Some((d, l.speed_limit));
            }
            if agrees && d <= l.half_width && better(inside, d) {
                inside = Some((d, l.speed_limit));
            }
        }
        inside.or(same_way).or(any).map_or(f64::INFINITY, |b| b.1)
    }

    /// Brake events of all actors so far.
    pub fn brake_events(&self) -> u32 {
        self.actors.iter().map(|a| a.brake_events).sum()
    }
}
