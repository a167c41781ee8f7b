//! The simulated world: lanes, static obstacles, the ego and actors that
//! follow their lanes with the Intelligent Driver Model and basic hazard
//! detection (any vehicle whose box reaches into the lane corridor ahead,
//! within the detection range, is a leader), or, for the IDM populations
//! of [`crate::traffic`], IDM behind the vehicle ahead in their own lane,
//! right of way and MOBIL lane changes.

use crate::geom::{wrap_angle, Obb, Polyline, V2};
use crate::scenario::{ActorParams, Scenario, SignalDef, DEFAULT_BOX_M};
use crate::traffic::{
    smoothstep, smoothstep_slope, Population, PopulationParams, CHANGE_COOLDOWN_S, MIN_CHANGE_M,
};
use rp_proto::{SignalState, StopKind};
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
    /// Lanes (indices into [`World::lanes`]) with right of way over this
    /// one where they cross or merge.
    pub yield_to: Vec<usize>,
    /// Stop, give-way or signal line.
    pub stop: Option<StopGeo>,
    /// Signal group (index into the controller's groups) governing the
    /// lane: its line's group, else its `signal_group`.
    pub group: Option<usize>,
    /// Where this lane meets each of its `yield_to` lanes.
    pub conflicts: Vec<Conflict>,
    /// Unsigned curvature at each vertex of `line`, 1/m
    /// ([`lane_curvature`]).
    pub curvature: Vec<f64>,
}

/// Half the length over which [`lane_curvature`] averages, m.
pub const CURVATURE_HALF_M: f64 = 4.0;

/// The unsigned curvature of `line` at each vertex: the heading change
/// over ±[`CURVATURE_HALF_M`] (clamped to the line) divided by the length
/// spanned, so a polyline's corner counts as the bend it stands for.
pub fn lane_curvature(line: &Polyline) -> Vec<f64> {
    let len = line.length();
    line.arc_lengths()
        .iter()
        .map(|&s| {
            let (a, b) = (
                (s - CURVATURE_HALF_M).max(0.0),
                (s + CURVATURE_HALF_M).min(len),
            );
            if b - a < 1e-6 {
                return 0.0;
            }
            wrap_angle(line.heading_at(b) - line.heading_at(a)).abs() / (b - a)
        })
        .collect()
}

/// A lane's stop line in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopGeo {
    /// Kind.
    pub kind: StopKind,
    /// Arc length along the lane, m.
    pub s: f64,
    /// Junction box beyond the line, m.
    pub box_m: f64,
}

/// Where a yielding lane meets a lane with right of way: the closest
/// approach of the centrelines after the yielding lane's first point
/// within [`CONFLICT_TOL_M`] of the other's (a crossing's intersection, or
/// the join of a merge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conflict {
    /// The lane with right of way.
    pub other: usize,
    /// Arc length of the point along the yielding lane, m.
    pub s_self: f64,
    /// Arc length of the point along the other lane, m.
    pub s_other: f64,
    /// The point.
    pub at: V2,
}

/// Centrelines closer than this meet (crossing or merge), m.
pub const CONFLICT_TOL_M: f64 = 1.0;

/// The conflict point of yielding lane `y` with lane `p` (index `pi`):
/// from the first point of `y` (0.5 m steps) within [`CONFLICT_TOL_M`] of
/// `p`'s centreline on to the closest approach (0.25 m steps, ≤ 30 m),
/// else the closest point when the lanes' corridors overlap.
pub fn conflict_point(y: &Polyline, p: &Polyline, pi: usize, overlap_m: f64) -> Option<Conflict> {
    let len = y.length();
    let n = (len / 0.5).ceil() as usize;
    let mut best: Option<(f64, f64, f64)> = None;
    for k in 0..=n {
        let s = (k as f64 * 0.5).min(len);
        let pt = y.point_at(s);
        let pr = p.project(pt);
        let d = (p.point_at(pr.s) - pt).norm();
        if d <= CONFLICT_TOL_M {
            // On to the closest approach (a crossing's intersection, a
            // merge's join), at most 30 m further.
            let (mut bs, mut bd, mut bo) = (s, d, pr.s);
            let mut t = s;
            while t < (s + 30.0).min(len) {
                t = (t + 0.25).min(len);
                let q = y.point_at(t);
                let pq = p.project(q);
                let dq = (p.point_at(pq.s) - q).norm();
                if dq > bd + 1e-9 {
                    break;
                }
                (bs, bd, bo) = (t, dq, pq.s);
            }
            return Some(Conflict {
                other: pi,
                s_self: bs,
                s_other: bo,
                at: y.point_at(bs),
            });
        }
        if best.is_none_or(|b| d < b.0) {
            best = Some((d, s, pr.s));
        }
    }
    let (d, s, so) = best?;
    (d <= overlap_m).then(|| Conflict {
        other: pi,
        s_self: s,
        s_other: so,
        at: y.point_at(s),
    })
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
    /// What bound its acceleration at the last step.
    pub cause: Cause,
    /// Brake events ([`BRAKE_DECEL`] rising edges) the ego caused
    /// ([`World::step_actors`]: the ego was the leader it braked for, or
    /// was in its path where it had right of way).
    pub forced_brakes: u32,
    /// At amber: the decision taken when it first saw amber (true: go).
    amber_go: Option<bool>,
    /// At a stop sign: it has come to a stop at the line.
    stopped_at_line: bool,
    /// Behaviour model ([`Population`]).
    pub population: Population,
    /// The lane change under way (IDM populations only).
    pub lane_change: Option<LaneChange>,
    /// Lane changes begun so far.
    pub lane_changes: u32,
    /// Time since the last lane change began, s.
    since_change_s: f64,
}

/// A lane change under way: the actor already belongs to its new lane
/// (`lane`, `s` along it) and closes its lateral offset from the new
/// centreline along a smoothstep over `length_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneChange {
    /// The lane it left.
    pub from: usize,
    /// Lateral offset from the new lane's centreline at the start, m
    /// (left positive).
    pub offset0: f64,
    /// Distance the change is spread over, m.
    pub length_m: f64,
    /// Distance covered so far, m.
    pub done_m: f64,
}

impl LaneChange {
    /// Lateral offset from the new centreline now, m (left positive).
    pub fn offset(&self) -> f64 {
        self.offset0 * (1.0 - smoothstep(self.done_m / self.length_m))
    }

    /// Rate of the offset per metre along the lane.
    pub fn slope(&self) -> f64 {
        -self.offset0 * smoothstep_slope(self.done_m / self.length_m) / self.length_m
    }
}

/// Where a lane change leads: the lane, the arc length along it and the
/// actor's lateral offset from its centreline (left positive), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneTarget {
    /// Index into [`World::lanes`].
    pub lane: usize,
    /// Arc length of the actor's centre along it, m.
    pub s: f64,
    /// Lateral offset of the actor's centre from its centreline, m.
    pub offset: f64,
}

/// A vehicle found in a lane by [`World::in_lane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InLane {
    /// Index of the vehicle (0 = ego, 1 + i = actor i).
    pub vehicle: usize,
    /// Arc length of its centre along the lane, m.
    pub s: f64,
    /// Its speed along the lane, m/s (≥ 0).
    pub speed: f64,
    /// Its length, m.
    pub length: f64,
}

/// What bound an actor's acceleration at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Cause {
    /// Free road (IDM towards its desired speed).
    #[default]
    Free,
    /// Following a vehicle (0 = ego, 1 + i = actor i).
    Vehicle(usize),
    /// Holding at its line (or before its first conflict point).
    Hold(Hold),
}

/// Why an actor holds at its line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// Red, unknown, or amber it can stop for comfortably.
    Signal,
    /// A stop sign not yet stopped at.
    StopSign,
    /// Giving way to this vehicle (0 = ego, 1 + i = actor i) on a lane it
    /// yields to.
    GiveWay(usize),
    /// No room beyond the junction box.
    Box,
}

/// Two lane changes decided at the same step closer than this (between
/// the actors' centres) and sharing a lane: only the first goes ahead, m.
pub const CHANGE_CONFLICT_M: f64 = 40.0;

/// Deceleration up to which an actor stops at amber, m/s² (above it, it
/// goes on).
pub const AMBER_STOP_DECEL: f64 = 3.0;
/// Actors consider their line from this far ahead, m.
pub const LINE_LOOKAHEAD_M: f64 = 60.0;
/// Where an actor's front stops before its line, m.
pub const LINE_STOP_MARGIN: f64 = 1.0;
/// A yielding lane without a line holds this far before its first
/// conflict point (plus the other lane's half width), m.
pub const CONFLICT_SETBACK_M: f64 = 2.0;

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

/// Time to cover `dist` m from speed `v` accelerating at `a` up to `vmax`, s.
pub fn time_to_cover(v: f64, a: f64, vmax: f64, dist: f64) -> f64 {
    let vmax = vmax.max(v).max(0.1);
    let t_acc = (vmax - v) / a;
    let d_acc = v * t_acc + 0.5 * a * t_acc * t_acc;
    if dist <= d_acc {
        (-v + (v * v + 2.0 * a * dist).sqrt()) / a
    } else {
        t_acc + (dist - d_acc) / vmax
    }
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
    /// Traffic lights.
    pub signal: Option<Signals>,
}

/// The traffic-light controller of a world.
#[derive(Debug, Clone)]
pub struct Signals {
    /// Phases and groups.
    pub def: SignalDef,
    /// Group names (index = [`LaneGeo::group`]).
    pub groups: Vec<String>,
    /// How far into its cycle the controller was at t = 0, s.
    pub offset_s: f64,
}

impl Signals {
    /// State of group `g` at world time `t` and whether a green is protected.
    pub fn state(&self, g: usize, t: f64) -> (SignalState, bool) {
        self.def.state_at(&self.groups[g], t + self.offset_s)
    }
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
                let line = l.polyline()?;
                let groups = sc.signal.as_ref().map(|d| d.groups()).unwrap_or_default();
                let gname = l
                    .stop_line
                    .as_ref()
                    .and_then(|st| st.group.as_ref())
                    .or(l.signal_group.as_ref());
                Ok(LaneGeo {
                    name: l.name.clone(),
                    speed_limit: l.speed_limit,
                    half_width: l.width / 2.0,
                    stop: l.stop_line.as_ref().map(|st| StopGeo {
                        kind: st.kind,
                        s: st.s.unwrap_or(line.length()).clamp(0.0, line.length()),
                        box_m: st.box_m.unwrap_or(DEFAULT_BOX_M),
                    }),
                    group: gname.and_then(|g| groups.iter().position(|x| x == g)),
                    yield_to: l
                        .yield_to
                        .iter()
                        .filter_map(|r| r.resolve(&sc.lanes))
                        .collect(),
                    conflicts: Vec::new(),
                    curvature: lane_curvature(&line),
                    line,
                    traffic_only: l.traffic_only,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let mut lanes = lanes;
        for i in 0..lanes.len() {
            let mut cs = Vec::new();
            for &j in &lanes[i].yield_to {
                let overlap = lanes[i].half_width + lanes[j].half_width;
                match conflict_point(&lanes[i].line, &lanes[j].line, j, overlap) {
                    Some(c) => cs.push(c),
                    None => {
                        return Err(format!(
                            "lane {} yields to {}, but they neither cross nor merge",
                            lanes[i].name, lanes[j].name
                        ))
                    }
                }
            }
            cs.sort_by(|a, b| a.s_self.total_cmp(&b.s_self));
            lanes[i].conflicts = cs;
        }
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
                cause: Cause::Free,
                forced_brakes: 0,
                amber_go: None,
                stopped_at_line: false,
                population: a.population,
                lane_change: None,
                lane_changes: 0,
                since_change_s: CHANGE_COOLDOWN_S,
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
            signal: sc.signal.as_ref().map(|d| Signals {
                groups: d.groups(),
                def: d.clone(),
                offset_s: sc.signal_offset_s,
            }),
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

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * DT
    }

    /// The signal state governing lane `l` now (its line's group, else its
    /// `signal_group`) and whether a green is protected; `None` without a
    /// light.
    pub fn lane_signal(&self, l: usize) -> Option<(SignalState, bool)> {
        let g = self.lanes[l].group?;
        Some(self.signal.as_ref()?.state(g, self.time_s()))
    }

    /// Time since the state of lane `l`'s signal last changed, s (capped
    /// at one cycle); `None` without a light.
    pub fn lane_signal_age(&self, l: usize) -> Option<f64> {
        let sig = self.signal.as_ref()?;
        let g = self.lanes[l].group?;
        let t = self.time_s();
        let now = sig.state(g, t);
        let cycle = sig.def.cycle_s();
        let mut age = 0.0;
        while age < cycle && sig.state(g, t - age - DT) == now {
            age += DT;
        }
        Some(age)
    }

    /// True when lane `l`'s `yield_to` is in force now: always, except
    /// while its signal shows a protected green.
    pub fn yields_in_force(&self, l: usize) -> bool {
        !self.lanes[l].yield_to.is_empty() && !self.lane_signal(l).is_some_and(|(_, p)| p)
    }

    /// True when vehicle `v`, with its centre at arc length `s_on` along
    /// lane `p`, will be held by `p`'s red light before arc length `s_conf`.
    fn held_at_red(&self, p: usize, v: &Vehicle, s_on: f64, s_conf: f64) -> bool {
        let Some(st) = self.lanes[p].stop else {
            return false;
        };
        st.kind == StopKind::Signal
            && st.s <= s_conf
            && s_on + v.length / 2.0 <= st.s + 0.5
            && self
                .lane_signal(p)
                .is_some_and(|(s, _)| s == SignalState::Red)
    }

    /// The vehicle actor `i` must give way to now at its lane's conflict
    /// points, if any: a vehicle on a lane it yields to (centre within the
    /// lane's corridor + 0.5 m, heading within 60°) that is in the
    /// conflict zone or reaches it sooner than the actor's critical gap
    /// (cooperative: 3 s + its headway; an IDM population: its
    /// [`PopulationParams::critical_gap_s`]) or its time to clear the zone
    /// plus 1 s (an IDM population: plus its `clear_margin_s`), whichever
    /// is longer. Vehicles that a red light holds before the conflict
    /// point do not count.
    pub fn must_give_way(&self, i: usize) -> Option<usize> {
        let a = &self.actors[i];
        let lane = &self.lanes[a.lane];
        let front = a.s + a.veh.length / 2.0;
        let v = a.veh.pose.speed;
        let p = &a.params;
        for c in &lane.conflicts {
            let other = &self.lanes[c.other];
            let d = (c.s_self - front).max(0.0);
            let clear = d + a.veh.length + 2.0 * other.half_width;
            let t_clear = time_to_cover(v, p.max_accel.max(0.5), p.desired_speed, clear);
            let need = match a.population.params() {
                None => (3.0 + p.headway_s).max(t_clear + 1.0),
                Some(pp) => pp.critical_gap_s.max(t_clear + pp.clear_margin_s),
            };
            for j in 0..=self.actors.len() {
                if j == i + 1 {
                    continue;
                }
                let Some(veh) = self.vehicle(j) else {
                    continue;
                };
                let centre = veh.center();
                if (centre - c.at).norm() > 150.0 {
                    continue;
                }
                let pr = other.line.project(centre);
                let off = (other.line.point_at(pr.s) - centre).norm();
                let dh = wrap_angle(veh.pose.heading - other.line.heading_at(pr.s)).abs();
                if off > other.half_width + 0.5 || dh > 60f64.to_radians() {
                    continue;
                }
                let zone = lane.half_width + veh.length / 2.0 + 1.0;
                let (vf, vr) = (pr.s + veh.length / 2.0, pr.s - veh.length / 2.0);
                if vr > c.s_other + zone {
                    continue;
                }
                if vf >= c.s_other - zone {
                    return Some(j);
                }
                if self.held_at_red(c.other, veh, pr.s, c.s_other) {
                    continue;
                }
                let t_arr = (c.s_other - zone - vf) / veh.pose.speed.max(0.1);
                if t_arr < need {
                    return Some(j);
                }
            }
        }
        None
    }

    /// Where actor `i` must hold now, as the distance from its front to
    /// the hold point, and why; updates its amber decision and stop-sign
    /// state. The hold point is its lane's line, or for a yielding lane
    /// without one, [`CONFLICT_SETBACK_M`] + the other lane's half width
    /// before the first conflict point.
    fn rule_hold(&mut self, i: usize, lead: Option<Leader>) -> Option<(f64, Hold)> {
        let a = &self.actors[i];
        let lane = &self.lanes[a.lane];
        let front = a.s + a.veh.length / 2.0;
        let v = a.veh.pose.speed;
        let yields = !lane.conflicts.is_empty() && self.yields_in_force(a.lane);
        let (line_s, stop) = match (lane.stop, lane.conflicts.first()) {
            (Some(st), _) => (st.s, Some(st)),
            (None, Some(c)) if yields => (
                c.s_self - CONFLICT_SETBACK_M - self.lanes[c.other].half_width,
                None,
            ),
            _ => return None,
        };
        let gap = line_s - front;
        if gap < -0.5 {
            // Past the line: committed.
            let a = &mut self.actors[i];
            a.amber_go = None;
            a.stopped_at_line = false;
            return None;
        }
        if gap > LINE_LOOKAHEAD_M {
            return None;
        }
        let gap = gap.max(0.0);
        let need = v * v / (2.0 * gap.max(0.1));
        if let Some(st) = stop {
            match st.kind {
                StopKind::Signal => {
                    let state = self
                        .lane_signal(a.lane)
                        .map_or(SignalState::Unknown, |s| s.0);
                    let max_decel = a.params.max_decel;
                    match state {
                        SignalState::Red | SignalState::Unknown => {
                            self.actors[i].amber_go = None;
                            // A red it can no longer stop for is run.
                            if need <= max_decel || v < 0.5 {
                                return Some((gap, Hold::Signal));
                            }
                        }
                        SignalState::Amber => {
                            let go = *self.actors[i]
                                .amber_go
                                .get_or_insert(need > AMBER_STOP_DECEL);
                            if !go {
                                return Some((gap, Hold::Signal));
                            }
                        }
                        SignalState::Green => self.actors[i].amber_go = None,
                    }
                }
                StopKind::Stop => {
                    if !self.actors[i].stopped_at_line {
                        if v < 0.3 && gap < 3.0 {
                            self.actors[i].stopped_at_line = true;
                        } else {
                            return Some((gap, Hold::StopSign));
                        }
                    }
                }
                StopKind::Yield => {}
            }
        }
        if yields {
            if let Some(j) = self.must_give_way(i) {
                return Some((gap, Hold::GiveWay(j)));
            }
        }
        if let (Some(st), Some(l)) = (stop, lead) {
            // Enter the box only with room beyond it.
            let a = &self.actors[i];
            let room_from = line_s + st.box_m + a.veh.length + a.params.min_gap_m;
            if l.speed < 2.0 && front + l.gap < room_from {
                return Some((gap, Hold::Box));
            }
        }
        None
    }

    /// True when the ego's box is in actor `i`'s path ahead (its corridor,
    /// within its detection range) crossing or merging into it (heading
    /// more than 30° off the lane's) where the actor has right of way: the
    /// actor's lane does not yield (in force) to a lane the ego is on.
    pub fn ego_in_path_with_priority(&self, i: usize) -> bool {
        let a = &self.actors[i];
        let Some((_, _)) = self.corridor(i).probe(a.veh.center(), &self.ego) else {
            return false;
        };
        let lane = &self.lanes[a.lane];
        let e = self.ego.center();
        let pr = lane.line.project(e);
        let dh = wrap_angle(self.ego.pose.heading - lane.line.heading_at(pr.s)).abs();
        if dh <= 30f64.to_radians() {
            return false;
        }
        if self.yields_in_force(a.lane) {
            let on = |l: usize| {
                let line = &self.lanes[l].line;
                let q = line.project(e);
                (line.point_at(q.s) - e).norm() <= self.lanes[l].half_width + 0.5
            };
            if lane.yield_to.iter().any(|&l| on(l)) {
                return false;
            }
        }
        true
    }

    /// Moves every active actor one step (all decide on the same state
    /// first), counting brake events. A cooperative actor's acceleration is
    /// the lowest of IDM behind its leader and IDM towards its hold point
    /// ([`Hold`]: a red or unknown light it can stop for, an amber it can
    /// stop for at ≤ [`AMBER_STOP_DECEL`], a stop sign until it has
    /// stopped, giving way at a yield or stop line or before a conflict
    /// point, no room beyond the junction box). An actor of an IDM
    /// population decides by [`World::idm_decide`] (its own lane's leader
    /// only, the same hold points, curve speed, MOBIL lane changes). The
    /// ego is moved by the caller.
    pub fn step_actors(&mut self) {
        let n = self.actors.len();
        let mut acc = vec![0.0; n];
        let mut ego_path = vec![false; n];
        let mut changes: Vec<Option<LaneTarget>> = vec![None; n];
        for (i, a) in acc.iter_mut().enumerate() {
            if !self.actors[i].active {
                continue;
            }
            if let Some(pp) = self.actors[i].population.params() {
                let (cmd, change) = self.idm_decide(i, pp);
                changes[i] = change;
                ego_path[i] = self.ego_in_path_with_priority(i);
                *a = cmd;
                continue;
            }
            let lead = self.leader(i);
            let hold = self.rule_hold(i, lead);
            let act = &self.actors[i];
            let p = act.params;
            let v = act.veh.pose.speed;
            let mut cmd = idm_accel(&p, v, lead.map(|l| (l.gap, l.speed)));
            let mut cause = lead.map_or(Cause::Free, |l| Cause::Vehicle(l.vehicle));
            if let Some((gap, why)) = hold {
                let stop = idm_accel(&p, v, Some((gap + p.min_gap_m - LINE_STOP_MARGIN, 0.0)));
                if stop < cmd {
                    cmd = stop;
                    cause = Cause::Hold(why);
                }
            }
            self.actors[i].cause = cause;
            ego_path[i] = self.ego_in_path_with_priority(i);
            *a = cmd;
        }
        self.resolve_changes(&mut changes);
        for (((a, &cmd), &in_path), change) in
            self.actors.iter_mut().zip(&acc).zip(&ego_path).zip(changes)
        {
            if !a.active {
                continue;
            }
            if let Some(to) = change {
                let pp = a.population.params();
                let secs = pp.map_or(4.0, |pp| pp.lane_change_s);
                a.lane_change = Some(LaneChange {
                    from: a.lane,
                    offset0: to.offset,
                    length_m: (a.veh.pose.speed * secs).max(MIN_CHANGE_M),
                    done_m: 0.0,
                });
                a.lane = to.lane;
                a.s = to.s;
                a.lane_changes += 1;
                a.since_change_s = 0.0;
            }
            a.since_change_s += DT;
            let (ds, v1) = integrate(a.veh.pose.speed, cmd);
            a.s += ds;
            let line = &self.lanes[a.lane].line;
            if a.s > line.length() - 1.0 {
                a.active = false;
                continue;
            }
            let p = line.point_at(a.s);
            let pose = match a.lane_change.as_mut() {
                None => Pose {
                    x: p.x,
                    y: p.y,
                    heading: line.heading_at(a.s),
                    speed: v1,
                },
                Some(lc) => {
                    lc.done_m += ds;
                    let h = line.heading_at(a.s);
                    let q = p + V2::from_heading(h).perp().scale(lc.offset());
                    let pose = Pose {
                        x: q.x,
                        y: q.y,
                        heading: wrap_angle(h + lc.slope().atan()),
                        speed: v1,
                    };
                    if lc.done_m >= lc.length_m {
                        a.lane_change = None;
                    }
                    pose
                }
            };
            a.veh.set_pose(pose);
            let braking = a.veh.accel < -BRAKE_DECEL;
            if braking && !a.braking {
                a.brake_events += 1;
                if a.cause == Cause::Vehicle(0) || in_path {
                    a.forced_brakes += 1;
                }
            }
            a.braking = braking;
        }
        self.step += 1;
    }

    /// Of lane changes decided at the same step, drops each (in actor
    /// order) that starts within [`CHANGE_CONFLICT_M`] of one already kept
    /// and shares a lane with it (its lane or the one it changes to):
    /// each decision saw the other vehicle where it was, not where it is
    /// going.
    fn resolve_changes(&self, changes: &mut [Option<LaneTarget>]) {
        let mut kept: Vec<(V2, usize, usize)> = Vec::new();
        for (i, ch) in changes.iter_mut().enumerate() {
            let Some(to) = *ch else {
                continue;
            };
            let a = &self.actors[i];
            let (c, from) = (a.veh.center(), a.lane);
            let clash = kept.iter().any(|&(kc, kf, kt)| {
                (kc - c).norm() < CHANGE_CONFLICT_M
                    && [kf, kt].iter().any(|l| *l == from || *l == to.lane)
            });
            if clash {
                *ch = None;
            } else {
                kept.push((c, from, to.lane));
            }
        }
    }

    /// Vehicles in lane `l` (ego and active actors but `skip`, 0 = ego,
    /// 1 + i = actor i) whose centre lies within its half width of the
    /// centreline (or of the line offset by `offset`, for an actor between
    /// lanes), heading within 45° of the lane's, projected in
    /// `[s_lo, s_hi]` along it: the vehicles that are *in* that lane. An
    /// actor changing lanes is in both: where its centre is and, from the
    /// change's start, in the lane it changes to (judged at its point on
    /// that lane's centreline). On a lane of several laps a vehicle counts
    /// once, at its pass nearest `s_ref`.
    pub fn in_lane(
        &self,
        l: usize,
        offset: f64,
        (s_lo, s_hi): (f64, f64),
        s_ref: f64,
        skip: usize,
    ) -> Vec<InLane> {
        let lane = &self.lanes[l];
        let line = &lane.line;
        let len = line.length();
        let mid = line.point_at(((s_lo + s_hi) / 2.0).clamp(0.0, len));
        let reach = (s_hi - s_lo) / 2.0 + 10.0;
        let mut out = Vec::new();
        for j in 0..=self.actors.len() {
            if j == skip {
                continue;
            }
            let Some(veh) = self.vehicle(j) else {
                continue;
            };
            // Where it is, and for an actor changing lanes where it is
            // going.
            let going = (j > 0)
                .then(|| &self.actors[j - 1])
                .filter(|a| a.lane_change.is_some())
                .map(|a| self.lanes[a.lane].line.point_at(a.s));
            let found = std::iter::once(veh.center())
                .chain(going)
                .filter(|c| (*c - mid).norm() <= reach)
                .filter_map(|c| line.project_window_near(c, s_lo, s_hi, s_ref, 0.05))
                .find(|pr| {
                    pr.s >= s_lo
                        && pr.s <= s_hi
                        && pr.s > 0.0
                        && pr.s < len
                        && (pr.d.abs() <= lane.half_width
                            || (pr.d - offset).abs() <= lane.half_width)
                        && wrap_angle(veh.pose.heading - line.heading_at(pr.s)).abs()
                            <= 45f64.to_radians()
                });
            let Some(pr) = found else {
                continue;
            };
            let dh = wrap_angle(veh.pose.heading - line.heading_at(pr.s));
            out.push(InLane {
                vehicle: j,
                s: pr.s,
                speed: (veh.pose.speed * dh.cos()).max(0.0),
                length: veh.length,
            });
        }
        out
    }

    /// The leader of actor `i` of an IDM population: the nearest vehicle
    /// ahead in its own lane ([`World::in_lane`], within `range` m), the
    /// ego included only when it is such a leader. A vehicle crossing or
    /// nosing into the lane is no leader: right of way decides there.
    pub fn idm_leader(&self, i: usize, range: f64) -> Option<Leader> {
        let a = &self.actors[i];
        let offset = a.lane_change.map_or(0.0, |lc| lc.offset());
        let half = a.veh.length / 2.0;
        self.in_lane(a.lane, offset, (a.s + 1e-6, a.s + half + range), a.s, i + 1)
            .into_iter()
            .map(|v| Leader {
                vehicle: v.vehicle,
                gap: (v.s - v.length / 2.0 - a.s - half).max(0.0),
                speed: v.speed,
            })
            .min_by(|x, y| x.gap.total_cmp(&y.gap))
    }

    /// Curve speed of actor `i` of an IDM population: the highest speed
    /// from which it can slow at its comfortable deceleration b to
    /// √(a_lat / κ) at every vertex ahead within its braking distance
    /// (+ 10 m), and the acceleration (< 0, or +∞ when none is needed)
    /// that reaches the tightest of those curve speeds at its vertex, never
    /// harder than b (an actor that finds itself too fast for a curve
    /// slows down comfortably rather than at its braking limit).
    pub fn curve_limits(&self, i: usize, pp: &PopulationParams) -> (f64, f64) {
        let a = &self.actors[i];
        let lane = &self.lanes[a.lane];
        let v = a.veh.pose.speed;
        let b = pp.comfort_decel.max(0.1);
        let horizon = (v * v / (2.0 * b) + 10.0).max(20.0);
        let cum = lane.line.arc_lengths();
        let first = cum.partition_point(|&c| c <= a.s).saturating_sub(1);
        let (mut cap, mut brake) = (f64::INFINITY, f64::INFINITY);
        for (k, &c) in cum.iter().enumerate().skip(first) {
            let d = (c - a.s).max(0.0);
            if d > horizon {
                break;
            }
            let kappa = lane.curvature[k];
            if kappa < 1e-4 {
                continue;
            }
            let vc = (pp.lat_accel_max / kappa).sqrt();
            cap = cap.min((vc * vc + 2.0 * b * d).sqrt());
            if v > vc {
                brake = brake.min((-(v * v - vc * vc) / (2.0 * d.max(1.0))).max(-b));
            }
        }
        (cap, brake)
    }

    /// One step's decision of actor `i` of an IDM population: its
    /// acceleration (the lowest of IDM behind [`World::idm_leader`] with
    /// the desired speed capped at its lane's limit × `speed_factor` and
    /// the curve speed, IDM towards its hold point (the cooperative actors' hold rules:
    /// the lane's lights, stop and give-way rules with the population's
    /// critical gap) and the curve deceleration) and, unless it holds, a
    /// MOBIL lane change ([`World::mobil`]).
    pub fn idm_decide(&mut self, i: usize, pp: &PopulationParams) -> (f64, Option<LaneTarget>) {
        let lead = self.idm_leader(i, pp.range_m);
        let hold = self.rule_hold(i, lead);
        let (v0_curve, curve_brake) = self.curve_limits(i, pp);
        let act = &self.actors[i];
        let lane = &self.lanes[act.lane];
        let v = act.veh.pose.speed;
        let mut p = act.params;
        p.desired_speed = p
            .desired_speed
            .min(lane.speed_limit * pp.speed_factor)
            .min(v0_curve);
        let follow = idm_accel(&p, v, lead.map(|l| (l.gap, l.speed)));
        let mut cmd = follow;
        let mut cause = lead.map_or(Cause::Free, |l| Cause::Vehicle(l.vehicle));
        if let Some((gap, why)) = hold {
            let stop = idm_accel(&p, v, Some((gap + p.min_gap_m - LINE_STOP_MARGIN, 0.0)));
            if stop < cmd {
                cmd = stop;
                cause = Cause::Hold(why);
            }
        }
        cmd = cmd.min(curve_brake).max(-p.max_decel);
        let change = if hold.is_none() {
            self.mobil(i, pp, &p, lead, follow)
        } else {
            None
        };
        self.actors[i].cause = cause;
        (cmd, change)
    }

    /// MOBIL (Kesting, Treiber & Helbing 2007) for actor `i` with IDM
    /// parameters `p` now accelerating at `a_c` behind `lead`: the best
    /// adjacent lane ([`World::adjacent_lanes`]) where its own gain plus
    /// `politeness` × the new and old followers' gains exceeds
    /// `change_threshold` and the new follower need not brake harder than
    /// `safe_decel` (followers judged by IDM with their own parameters,
    /// the ego with `p` at its lane's limit). None while a change is under
    /// way or within [`CHANGE_COOLDOWN_S`] of the last.
    pub fn mobil(
        &self,
        i: usize,
        pp: &PopulationParams,
        p: &ActorParams,
        lead: Option<Leader>,
        a_c: f64,
    ) -> Option<LaneTarget> {
        let a = &self.actors[i];
        if a.lane_change.is_some() || a.since_change_s < CHANGE_COOLDOWN_S {
            return None;
        }
        let v = a.veh.pose.speed;
        let half = a.veh.length / 2.0;
        let follower_accel = |j: usize, leader: Option<(f64, f64)>, limit: f64| -> f64 {
            match j {
                0 => {
                    let q = ActorParams {
                        desired_speed: limit,
                        ..*p
                    };
                    idm_accel(&q, self.ego.pose.speed, leader)
                }
                _ => {
                    let o = &self.actors[j - 1];
                    idm_accel(&o.params, o.veh.pose.speed, leader)
                }
            }
        };
        // Old follower: the nearest vehicle behind in its own lane.
        let own = &self.lanes[a.lane];
        let behind_own = self
            .in_lane(a.lane, 0.0, (a.s - pp.range_m, a.s - 1e-6), a.s, i + 1)
            .into_iter()
            .max_by(|x, y| x.s.total_cmp(&y.s));
        let old_gain = behind_own.map_or(0.0, |o| {
            let gap = a.s - half - (o.s + o.length / 2.0);
            let now = follower_accel(o.vehicle, Some((gap.max(0.0), v)), own.speed_limit);
            let after = follower_accel(
                o.vehicle,
                lead.map(|l| (gap.max(0.0) + 2.0 * half + l.gap, l.speed)),
                own.speed_limit,
            );
            after - now
        });
        let mut best: Option<(f64, LaneTarget)> = None;
        for to in self.adjacent_lanes(i) {
            let (l, pr_s) = (to.lane, to.s);
            let lane = &self.lanes[l];
            let ahead = self
                .in_lane(l, 0.0, (pr_s + 1e-6, pr_s + half + pp.range_m), pr_s, i + 1)
                .into_iter()
                .min_by(|x, y| x.s.total_cmp(&y.s));
            let behind = self
                .in_lane(l, 0.0, (pr_s - pp.range_m, pr_s - 1e-6), pr_s, i + 1)
                .into_iter()
                .max_by(|x, y| x.s.total_cmp(&y.s));
            let gap_ahead = ahead.map(|x| x.s - x.length / 2.0 - pr_s - half);
            let gap_behind = behind.map(|x| pr_s - half - (x.s + x.length / 2.0));
            if gap_ahead.is_some_and(|g| g <= 0.0) || gap_behind.is_some_and(|g| g <= 0.0) {
                continue;
            }
            let a_new = idm_accel(p, v, ahead.zip(gap_ahead).map(|(x, g)| (g, x.speed)));
            let mut new_gain = 0.0;
            if let (Some(n), Some(gb)) = (behind, gap_behind) {
                let after = follower_accel(n.vehicle, Some((gb, v)), lane.speed_limit);
                if after < -pp.safe_decel {
                    continue;
                }
                let now = follower_accel(
                    n.vehicle,
                    ahead
                        .zip(gap_ahead)
                        .map(|(x, g)| (gb + 2.0 * half + g, x.speed)),
                    lane.speed_limit,
                );
                new_gain = after - now;
            }
            let incentive = a_new - a_c + pp.politeness * (new_gain + old_gain);
            if incentive > pp.change_threshold && best.is_none_or(|b| incentive > b.0) {
                best = Some((incentive, to));
            }
        }
        best.map(|b| b.1)
    }

    /// The lanes actor `i` could change to now: plain lanes (no line, no
    /// `yield_to`, like its own) running its way (heading within 15°) whose
    /// centreline lies beside its centre at (0.75–1.25) × the sum of the
    /// two half widths, that reach at least as far ahead as its own lane
    /// (so no change leads into a lane that ends first); per side the one
    /// reaching furthest. On a loop of several laps the pass is the one
    /// leaving about as much lane ahead as its own.
    pub fn adjacent_lanes(&self, i: usize) -> Vec<LaneTarget> {
        let a = &self.actors[i];
        let own = &self.lanes[a.lane];
        if own.stop.is_some() || !own.yield_to.is_empty() {
            return Vec::new();
        }
        let c = a.veh.center();
        let rest = own.line.length() - a.s;
        let h = own.line.heading_at(a.s);
        let mut sides: [Option<(f64, LaneTarget)>; 2] = [None, None];
        for (l, lane) in self.lanes.iter().enumerate() {
            if l == a.lane || lane.stop.is_some() || !lane.yield_to.is_empty() {
                continue;
            }
            // On a loop of several laps, the pass leaving as much lane
            // ahead as its own (so the followers behind it are seen).
            let len = lane.line.length();
            let Some(pr) = lane.line.project_window_near(c, 0.0, len, len - rest, 0.05) else {
                continue;
            };
            let sum = own.half_width + lane.half_width;
            if pr.d.abs() < 0.75 * sum || pr.d.abs() > 1.25 * sum || pr.s <= 0.0 || pr.s >= len {
                continue;
            }
            if wrap_angle(lane.line.heading_at(pr.s) - h).abs() > 15f64.to_radians() {
                continue;
            }
            let reach = len - pr.s;
            if reach < rest - 1.0 {
                continue;
            }
            let side = &mut sides[(pr.d > 0.0) as usize];
            if side.is_none_or(|b| reach > b.0) {
                *side = Some((
                    reach,
                    LaneTarget {
                        lane: l,
                        s: pr.s,
                        offset: pr.d,
                    },
                ));
            }
        }
        sides.into_iter().flatten().map(|b| b.1).collect()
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

    /// Brake events the ego caused so far, all actors.
    pub fn forced_brakes(&self) -> u32 {
        self.actors.iter().map(|a| a.forced_brakes).sum()
    }

    /// Brake events of all actors so far.
    pub fn brake_events(&self) -> u32 {
        self.actors.iter().map(|a| a.brake_events).sum()
    }
}
