//! The ego's safety envelope: rules that no goal, cost or predicted
//! courtesy can buy out (docs/safety.md).
//!
//! [`SafetyContext::build`] reads the request's map in the planning frame
//! once: the stop lines on the ego's route (stop, give-way, traffic light
//! and its state), the conflict zones where the route crosses or merges
//! with another lane and whether the ego gives way there, and when each
//! actor with right of way reaches each such zone (constant speed along
//! its lane). [`SafetyContext::check`] then tests one ego trajectory
//! against every rule and the actors' forecasts and returns the broken
//! rules as a bitmask of `1 << rp_proto::safety_rule` codes with the first
//! step that breaks one. The objectives never choose a candidate that
//! breaks a rule while one that keeps them exists, the rule planner scores
//! such proposals zero, and the validator checks every answer with it.

use crate::geometry::{obb_overlap, segment_intersection, Obb};
use crate::map::MapContext;
use crate::params::SafetyParams;
use crate::sampler::{AgentInit, NodeSamples};
use glam::Vec2;
use rp_proto::{safety_rule, signal, stop_kind, MAX_ROUTE_LANES, MAX_WAYPOINTS};

/// Margin added to a crossing zone on either side along the route, m.
const ZONE_MARGIN_M: f32 = 1.0;
/// Below this speed at the horizon's end, a box inside a conflict zone is
/// stopping there, m/s.
const CRAWL_MPS: f32 = 0.5;

/// Half window of the yaw rate in the lateral-acceleration check, steps.
const LAT_WINDOW: usize = 3;

/// How many lane links back an arrival at a zone is looked for.
const ARRIVAL_DEPTH: usize = 4;

/// Below this speed a vehicle ahead is queued (it makes no room), m/s.
const BLOCKING_MPS: f32 = 2.0;

/// Most conflict zones kept per request (the nearest along the route).
pub const MAX_ZONES: usize = 64;
/// Most (zone, actor) arrivals kept per request.
pub const MAX_ARRIVALS: usize = 256;

/// What the validator decided about an answer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct ValidatorOutcome {
    /// `rp_proto::validator` code.
    pub verdict: u8,
    /// The first rule the planner's own choice broke.
    pub rule: u8,
    /// The rules the planner's own choice broke.
    pub own_mask: u32,
    /// The rules the sent plan breaks (0 unless no plan kept them all).
    pub sent_mask: u32,
    /// The planner's own choice (stage ≥ 1: an ego sample; stage 0: a
    /// proposal).
    pub own_choice: usize,
    /// The rule-planner proposal sent instead, if any.
    pub sent_proposal: Option<usize>,
}

/// The bit of rule `code` in a violation mask.
pub const fn bit(code: u8) -> u32 {
    1 << code
}

/// What a trajectory breaks: a mask of `1 << safety_rule` bits and the
/// first step that breaks one (the trajectory's length when none).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Verdict {
    /// Broken rules.
    pub mask: u32,
    /// First breaking step.
    pub first_step: usize,
}

impl Verdict {
    fn clean(steps: usize) -> Verdict {
        Verdict {
            mask: 0,
            first_step: steps,
        }
    }

    /// Whether it keeps every rule.
    pub fn passed(&self) -> bool {
        self.mask == 0
    }

    /// The lowest rule code broken (`safety_rule::NONE` when none).
    pub fn first_rule(&self) -> u8 {
        if self.mask == 0 {
            safety_rule::NONE
        } else {
            self.mask.trailing_zeros() as u8
        }
    }

    fn add(&mut self, code: u8, step: usize) {
        self.mask |= bit(code);
        self.first_step = self.first_step.min(step);
    }
}

/// The actors' forecasts a trajectory is checked against: the rule
/// planner's constant-velocity and lane-following forecasts.
#[derive(Clone, Copy)]
pub struct ForecastSet<'a> {
    /// Forecast trajectories (K = forecasts).
    pub view: NodeSamples<'a>,
    /// Per forecast: half length, half width, m.
    pub dims: &'a [(f32, f32)],
    /// Forecasts `0..actors` are of actors, the rest static obstacles.
    pub actors: usize,
}

/// A stop line on the route.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RouteStop {
    /// Route arc length of the line, m.
    pub s: f32,
    /// `rp_proto::stop_kind`.
    pub kind: u8,
    /// `rp_proto::signal`.
    pub signal: u8,
}

/// The ego cuts in on a vehicle once its centre is this close to that
/// vehicle's corridor (its half width plus this), m.
pub const CUT_IN_MARGIN_M: f32 = 0.5;

/// Where another lane crosses or joins the route.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Zone {
    /// Route arc lengths the crossing lane covers, m.
    pub lo: f32,
    /// End (exclusive).
    pub hi: f32,
    /// The crossing lane.
    pub lane: usize,
    /// Arc length of the conflict on the crossing lane, m.
    pub lane_s: f32,
    /// Whether the ego gives way to that lane here.
    pub yields: bool,
    /// A slow or stopped vehicle ahead on the route leaves no room for the
    /// ego past the zone: entering it would block the junction.
    pub blocked: bool,
    /// The crossing lane joins the route here (a merge, not a crossing):
    /// `lo` is where the ego's front reaches the join.
    pub join: bool,
}

/// When an actor with right of way occupies a zone (constant speed).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Arrival {
    /// Zone index.
    pub zone: usize,
    /// Actor node.
    pub node: usize,
    /// Time its front enters, s.
    pub t_in: f32,
    /// Time its rear leaves, s.
    pub t_out: f32,
    /// Distance of its centre to the conflict along its lanes now, m.
    pub d: f32,
    /// Its speed, m/s.
    pub v: f32,
    /// Its half length, m.
    pub half: f32,
}

/// The per-request safety context (preallocated; rebuilding allocates
/// nothing).
#[derive(Debug, Clone)]
pub struct SafetyContext {
    params: SafetyParams,
    dt: f32,
    /// The ego is within `route_leave_m` of its route now.
    on_route: bool,
    /// The goal is the route: leaving it is a violation (with a lane or
    /// point goal the route only places the stop lines and zones).
    route_goal: bool,
    s0: f32,
    route_end: f32,
    hl: f32,
    hw: f32,
    v0: f32,
    /// The ego's lateral acceleration now (a trajectory may keep it).
    lat0: f32,
    stops: Vec<RouteStop>,
    zones: Vec<Zone>,
    arrivals: Vec<Arrival>,
    /// Cumulative arc length of every lane's points (as `lane_points`).
    lane_cum: Vec<f32>,
}

impl Default for SafetyContext {
    fn default() -> Self {
        Self::new()
    }
}

/// Progress of a trajectory along the route at each step.
struct Along {
    s: [f32; MAX_WAYPOINTS],
    n: usize,
}

/// A vehicle behind the ego at one step, as the cut-in rule reads it.
#[derive(Clone, Copy)]
struct Behind {
    /// Its centre, m.
    q: Vec2,
    /// Its unit heading.
    u: Vec2,
    /// Its speed, m/s.
    v: f32,
    /// Its half length and half width, m.
    half: (f32, f32),
}

impl SafetyContext {
    /// A context with buffers for the wire capacities.
    pub fn new() -> SafetyContext {
        SafetyContext {
            params: SafetyParams::default(),
            dt: 0.1,
            on_route: false,
            route_goal: false,
            s0: 0.0,
            route_end: 0.0,
            hl: 0.0,
            hw: 0.0,
            v0: 0.0,
            lat0: 0.0,
            stops: Vec::with_capacity(MAX_ROUTE_LANES),
            zones: Vec::with_capacity(MAX_ZONES),
            arrivals: Vec::with_capacity(MAX_ARRIVALS),
            lane_cum: Vec::with_capacity(rp_proto::MAX_LANES * rp_proto::MAX_LANE_POINTS),
        }
    }

    /// The limits in force.
    pub fn params(&self) -> &SafetyParams {
        &self.params
    }

    /// Stop lines on the route ahead.
    pub fn stops(&self) -> &[RouteStop] {
        &self.stops
    }

    /// Conflict zones on the route ahead.
    pub fn zones(&self) -> &[Zone] {
        &self.zones
    }

    /// Arrivals of actors with right of way at the zones the ego gives way
    /// in.
    pub fn arrivals(&self) -> &[Arrival] {
        &self.arrivals
    }

    /// Whether node `n` arrives with right of way at a crossing or merge
    /// where the ego's route gives way.
    pub fn has_priority_over_ego(&self, n: usize) -> bool {
        self.arrivals
            .iter()
            .any(|a| a.node == n && self.zones.get(a.zone).is_some_and(|z| z.yields))
    }

    /// Reads the map and the actors of one request (planning frame: ego at
    /// the origin heading +x). `horizon_s` bounds how far ahead it looks.
    pub fn build(
        &mut self,
        map: &MapContext,
        inits: &[AgentInit],
        params: &SafetyParams,
        dt: f32,
        horizon_s: f32,
    ) {
        self.params = *params;
        self.dt = dt;
        self.stops.clear();
        self.zones.clear();
        self.arrivals.clear();
        self.lane_cum.clear();
        self.on_route = false;
        let Some(ego) = inits.first() else {
            return;
        };
        self.hl = 0.5 * ego.length;
        self.hw = 0.5 * ego.width;
        self.v0 = ego.speed.max(0.0);
        self.lat0 = ego.speed * ego.yaw_rate.abs();
        if !params.enabled {
            return;
        }
        // Arc lengths of every lane.
        for l in &map.lanes {
            let pts = &map.lane_points[l.start..l.end];
            let mut total = 0.0f32;
            for (i, p) in pts.iter().enumerate() {
                if i > 0 {
                    total += (*p - pts[i - 1]).length();
                }
                self.lane_cum.push(total);
            }
        }
        if !map.has_route() {
            return;
        }
        let (pts, cum) = (&map.route_pts[..], &map.route_cum[..]);
        self.s0 = map.route_s0;
        self.route_end = *cum.last().unwrap_or(&0.0);
        let d0 = crate::map::project(pts, cum, Vec2::ZERO, self.s0 - 1.0, self.s0 + 1.0)
            .map_or(f32::INFINITY, |(_, d)| d);
        self.on_route = d0 <= params.route_leave_m;
        self.route_goal = map.goal_kind == rp_proto::goal_kind::ROUTE;
        if !self.on_route {
            return;
        }
        let reach = self.s0
            + self.v0 * horizon_s
            + 0.5 * crate::sampler::MAX_SAMPLE_ACCEL * horizon_s * horizon_s
            + 30.0;
        let lo = self.s0 - self.hl - 1.0;
        // Stop lines.
        for rl in &map.route_lanes {
            let l = &map.lanes[rl.lane];
            if l.stop_kind == stop_kind::NONE {
                continue;
            }
            let s = (rl.s0 + l.stop_s).min(rl.s1);
            if s >= lo && s <= reach {
                self.stops.push(RouteStop {
                    s,
                    kind: l.stop_kind,
                    signal: l.signal,
                });
            }
        }
        self.find_zones(map, lo, reach);
        self.find_blocked(map, inits);
        self.find_arrivals(map, inits, horizon_s);
    }

    fn on_route_lane(map: &MapContext, li: usize) -> bool {
        map.route_lanes.iter().any(|r| r.lane == li)
    }

    /// Crossings of the route by lanes off it, and joins (a lane ending on
    /// the route where one of its successors is a route lane).
    fn find_zones(&mut self, map: &MapContext, lo: f32, reach: f32) {
        let (pts, cum) = (&map.route_pts[..], &map.route_cum[..]);
        let lane_cum = std::mem::take(&mut self.lane_cum);
        for (li, l) in map.lanes.iter().enumerate() {
            if Self::on_route_lane(map, li) {
                continue;
            }
            let lp = &map.lane_points[l.start..l.end];
            let lc = &lane_cum[l.start..l.end];
            let len = *lc.last().unwrap_or(&0.0);
            // A join: the lane ends on the route and continues on it.
            let joins = map.route_lanes.iter().any(|r| l.has_successor(r.lane));
            if joins {
                if let Some(&end) = lp.last() {
                    if let Some((s, d)) = crate::map::project(pts, cum, end, lo, reach) {
                        if d <= l.half_width.max(1.0) + 0.5 {
                            self.push_zone(map, li, (s - 0.5, s + 2.0 * self.hl + 0.5), len, true);
                        }
                    }
                }
            }
            for j in 0..lp.len().saturating_sub(1) {
                let (a, b) = (lp[j], lp[j + 1]);
                for i in 0..pts.len().saturating_sub(1) {
                    if cum[i + 1] < lo || cum[i] > reach {
                        continue;
                    }
                    let (c, d) = (pts[i], pts[i + 1]);
                    let Some((u, w)) = segment_intersection(c, d, a, b) else {
                        continue;
                    };
                    let s_lane = lc[j] + w * (lc[j + 1] - lc[j]);
                    // Near its first point: a fork off the route; near its
                    // last point when it joins: the join above.
                    if s_lane < 1.5 || (joins && s_lane > len - 1.5) {
                        continue;
                    }
                    let s = cum[i] + u * (cum[i + 1] - cum[i]);
                    let (ur, ul) = ((d - c).normalize_or_zero(), (b - a).normalize_or_zero());
                    let sin = (ur.x * ul.y - ur.y * ul.x).abs().max(0.2);
                    let cos = ur.dot(ul).abs();
                    // Where the ego's front corner meets the lane's edge,
                    // plus a margin for the box turning on a curve.
                    let half = (l.half_width / sin + self.hw * cos / sin).min(15.0) + ZONE_MARGIN_M;
                    self.push_zone(map, li, (s - half, s + half), s_lane, false);
                }
            }
        }
        self.lane_cum = lane_cum;
    }

    /// Adds the conflict zone `lo..hi` (m along `lane`) unless one
    /// overlapping it is there or the zones are full.
    fn push_zone(
        &mut self,
        map: &MapContext,
        lane: usize,
        (lo, hi): (f32, f32),
        lane_s: f32,
        join: bool,
    ) {
        if self.zones.len() >= MAX_ZONES {
            return;
        }
        if self
            .zones
            .iter()
            .any(|z| z.lane == lane && z.lo < hi && lo < z.hi)
        {
            return;
        }
        // The ego gives way when a route lane leading to or holding the
        // zone yields to the crossing lane, to the lane feeding it or to
        // the lane it feeds.
        let other = &map.lanes[lane];
        let yields = map.route_lanes.iter().any(|r| {
            r.s0 <= hi
                && r.s1 >= lo - 40.0
                && map.lanes[r.lane]
                    .yield_to
                    .iter()
                    .take(map.lanes[r.lane].n_yield as usize)
                    .any(|&y| {
                        let y = y as usize;
                        y == lane
                            || other.has_successor(y)
                            || map.lanes.get(y).is_some_and(|q| q.has_successor(lane))
                    })
        });
        self.zones.push(Zone {
            lo,
            hi,
            lane,
            lane_s,
            yields,
            blocked: false,
            join,
        });
    }

    /// Marks the zones past which a slow vehicle on the route leaves less
    /// room than the ego's length and the standstill gap.
    fn find_blocked(&mut self, map: &MapContext, inits: &[AgentInit]) {
        let (pts, cum) = (&map.route_pts[..], &map.route_cum[..]);
        let room_needed = 2.0 * self.hl + self.params.standstill_gap_m + 0.5;
        for a in inits.iter().skip(1) {
            if a.speed >= BLOCKING_MPS {
                continue;
            }
            let pos = Vec2::new(a.x, a.y);
            let Some((s, d)) = crate::map::project(pts, cum, pos, self.s0, f32::INFINITY) else {
                continue;
            };
            if d > self.hw + 0.5 * a.width + 0.5 {
                continue;
            }
            let rear = s - 0.5 * a.length;
            for z in &mut self.zones {
                if rear > z.lo && rear - z.hi < room_needed {
                    z.blocked = true;
                }
            }
        }
    }

    /// For every zone the ego gives way in, when each actor on the crossing
    /// lane (or on a lane feeding it) gets there at its current speed.
    fn find_arrivals(&mut self, map: &MapContext, inits: &[AgentInit], horizon_s: f32) {
        let t_max = 2.0 * horizon_s + self.params.priority_gap_s;
        for (n, a) in inits.iter().enumerate().skip(1) {
            if a.class == rp_proto::class::PEDESTRIAN {
                continue;
            }
            let pos = Vec2::new(a.x, a.y);
            let dir = Vec2::new(a.heading.cos(), a.heading.sin());
            let Some((la, seg, _)) = map.lane_of(pos, dir) else {
                continue;
            };
            let l = &map.lanes[la];
            let lp = &map.lane_points[l.start..l.end];
            let lc = &self.lane_cum[l.start..l.end];
            let (p0, p1) = (lp[seg], lp[seg + 1]);
            let u =
                ((pos - p0).dot(p1 - p0) / (p1 - p0).length_squared().max(1e-9)).clamp(0.0, 1.0);
            let s_here = lc[seg] + u * (lc[seg + 1] - lc[seg]);
            let len_a = *lc.last().unwrap_or(&0.0);
            let v = a.speed.max(0.0);
            for (zi, z) in self.zones.iter().enumerate() {
                if !z.yields || self.arrivals.len() >= MAX_ARRIVALS {
                    continue;
                }
                let Some(ahead) = self.distance_to_lane(map, la, z.lane, ARRIVAL_DEPTH) else {
                    continue;
                };
                let d = if la == z.lane {
                    z.lane_s - s_here
                } else {
                    len_a - s_here + ahead + z.lane_s
                };
                let half = 0.5 * a.length;
                let extent = 0.5 * (z.hi - z.lo).min(8.0);
                if d < -(half + extent) {
                    continue; // past it
                }
                if v < BLOCKING_MPS && d - half > extent + 1.0 {
                    continue; // waiting (or letting the ego go) short of it
                }
                let vv = v.max(0.1);
                let t_in = ((d - half - extent).max(0.0)) / vv;
                let t_out = (d + half + extent) / vv;
                if t_in > t_max {
                    continue;
                }
                self.arrivals.push(Arrival {
                    zone: zi,
                    node: n,
                    t_in,
                    t_out,
                    d,
                    v,
                    half,
                });
            }
        }
    }

    /// Length of the lanes between the end of lane `from` and the start of
    /// lane `to` along successors (0 when `to` follows `from`, `Some(0)`
    /// too when they are the same lane), within `depth` links.
    fn distance_to_lane(
        &self,
        map: &MapContext,
        from: usize,
        to: usize,
        depth: usize,
    ) -> Option<f32> {
        if from == to {
            return Some(0.0);
        }
        if depth == 0 {
            return None;
        }
        let l = &map.lanes[from];
        let mut best: Option<f32> = None;
        for &nx in &l.succ[..(l.n_succ as usize).min(rp_proto::MAX_LANE_LINKS)] {
            let nx = nx as usize;
            if nx >= map.lanes.len() {
                continue;
            }
            let through = if nx == to {
                Some(0.0)
            } else {
                let ln = &map.lanes[nx];
                let len = self
                    .lane_cum
                    .get(ln.end.saturating_sub(1))
                    .copied()
                    .unwrap_or(0.0);
                self.distance_to_lane(map, nx, to, depth - 1)
                    .map(|d| d + len)
            };
            if let Some(d) = through {
                best = Some(best.map_or(d, |b: f32| b.min(d)));
            }
        }
        best
    }

    /// Route arc length at which the ego's front must stop (∞ when none):
    /// a red line, an amber line it can stop for, a stop sign it has not
    /// stopped at, or a zone it gives way in while a vehicle with right of
    /// way would reach it before the ego could clear it. For the rule
    /// planner's virtual stop.
    pub fn stop_before(&self) -> f32 {
        if !self.params.enabled || !self.on_route {
            return f32::INFINITY;
        }
        let p = &self.params;
        let front0 = self.s0 + self.hl;
        let mut best = f32::INFINITY;
        for st in &self.stops {
            let dist = st.s - front0;
            if dist < -0.1 {
                continue;
            }
            let brake = |a: f32| self.v0 * self.v0 / (2.0 * a);
            let stop = match (st.kind, st.signal) {
                (stop_kind::SIGNAL, signal::RED) => brake(p.max_decel) <= dist,
                (stop_kind::SIGNAL, signal::AMBER) => brake(p.amber_decel) <= dist,
                (stop_kind::STOP, _) | (stop_kind::SIGNAL, signal::UNKNOWN) => {
                    // Stopped at the line already: go on (give way below).
                    !(self.v0 < 0.5 && dist < 3.0) && brake(p.max_decel) <= dist
                }
                _ => false,
            };
            if stop {
                best = best.min(st.s);
            }
        }
        for (zi, z) in self.zones.iter().enumerate() {
            if front0 >= z.lo || z.lo >= best {
                continue;
            }
            if z.blocked {
                best = z.lo;
                continue;
            }
            if !z.yields {
                continue;
            }
            // Clearing time from here at 1.5 m/s² up to the current speed
            // or beyond.
            let need = z.hi + self.hl - self.s0;
            let t_clear = (-self.v0 + (self.v0 * self.v0 + 3.0 * need).sqrt()) / 1.5;
            let t_enter = ((z.lo - front0).max(0.0)) / self.v0.max(1.0);
            let blocked = self.arrivals.iter().any(|a| {
                a.zone == zi
                    && t_enter < a.t_out + p.behind_gap_s
                    && a.t_in < t_clear + p.priority_gap_s
            });
            if blocked {
                best = best.min(z.lo);
            }
        }
        best
    }

    /// The ego's route arc length now.
    pub fn route_s0(&self) -> f32 {
        self.s0
    }

    /// Tests trajectory `a` of `ego` (the planning frame; step `i` at
    /// time `(i + 1)·dt`) against every rule. `off_road`: its box touches a
    /// boundary (the map pass already knows).
    pub fn check(
        &self,
        map: &MapContext,
        ego: &NodeSamples<'_>,
        a: usize,
        fc: &ForecastSet<'_>,
        off_road: bool,
    ) -> Verdict {
        let t = ego.t.min(MAX_WAYPOINTS);
        let mut v = Verdict::clean(t);
        if !self.params.enabled || t == 0 {
            return v;
        }
        if off_road {
            v.add(safety_rule::BOUNDARY, 0);
        }
        let along = self.along(map, ego, a, t, &mut v);
        self.check_motion(ego, a, t, &mut v);
        self.check_forecasts(ego, a, t, fc, &mut v);
        if let Some(al) = &along {
            self.check_stops(ego, a, al, &mut v);
            self.check_zones(ego, a, al, &mut v);
        }
        v
    }

    /// Route progress at every step (None off the route); flags leaving it.
    fn along(
        &self,
        map: &MapContext,
        ego: &NodeSamples<'_>,
        a: usize,
        t: usize,
        v: &mut Verdict,
    ) -> Option<Along> {
        if !self.on_route {
            return None;
        }
        let (pts, cum) = (&map.route_pts[..], &map.route_cum[..]);
        let mut al = Along {
            s: [0.0; MAX_WAYPOINTS],
            n: t,
        };
        let mut s_prev = self.s0;
        let mut left = false;
        for step in 0..t {
            let i = step * ego.k + a;
            let q = Vec2::new(ego.x[i], ego.y[i]);
            let reach = ego.v[i].abs() * self.dt * 2.0 + 3.0;
            let (s, d) = crate::map::project(pts, cum, q, s_prev - 3.0, s_prev + reach)
                .unwrap_or((s_prev, f32::INFINITY));
            al.s[step] = s;
            s_prev = s;
            if self.route_goal && !left && d > self.params.route_leave_m && s < self.route_end - 1.0
            {
                left = true;
                v.add(safety_rule::ROUTE, step);
            }
        }
        Some(al)
    }

    /// Lateral acceleration v·ω, with the yaw rate ω taken over
    /// ±[`LAT_WINDOW`] steps (a polyline's corners are not curves).
    fn check_motion(&self, ego: &NodeSamples<'_>, a: usize, t: usize, v: &mut Verdict) {
        let limit = self.params.lat_accel_max.max(self.lat0) + 0.05;
        // Heading at step s, with step -1 the start (heading 0).
        let h = |s: isize| {
            if s < 0 {
                0.0
            } else {
                ego.heading[(s as usize).min(t - 1) * ego.k + a]
            }
        };
        for step in 0..t {
            let (lo, hi) = (step as isize - LAT_WINDOW as isize, step + LAT_WINDOW);
            let span = (hi.min(t - 1) as isize - lo.max(-1)) as f32 * self.dt;
            if span <= 0.0 {
                continue;
            }
            let omega = (h(hi as isize) - h(lo.max(-1))) / span;
            let lat = ego.v[step * ego.k + a].abs() * omega.abs();
            if lat > limit {
                v.add(safety_rule::LATERAL_ACCEL, step);
                return;
            }
        }
    }

    /// At-fault collisions within the collision horizon, the following
    /// distance and the standstill gap.
    fn check_forecasts(
        &self,
        ego: &NodeSamples<'_>,
        a: usize,
        t: usize,
        fc: &ForecastSet<'_>,
        v: &mut Verdict,
    ) {
        let p = &self.params;
        let fv = &fc.view;
        let nf = fv.k.min(fc.dims.len());
        let steps = t.min(fv.t);
        let r_e = (self.hl * self.hl + self.hw * self.hw).sqrt();
        let coll_steps = ((p.collision_s / self.dt).round() as usize).min(steps);
        for f in 0..nf {
            let (hl_f, hw_f) = fc.dims[f];
            let r_f = (hl_f * hl_f + hw_f * hw_f).sqrt();
            let is_actor = f < fc.actors;
            // The gap at the start (ego at the origin heading +x).
            let j0 = f;
            let gap_start = fv.x[j0] - self.hl - hl_f;
            // Whether the ego starts outside this actor's path (then moving
            // in ahead of it is a cut-in).
            let (qf0, uf0) = (Vec2::new(fv.x[j0], fv.y[j0]), Vec2::new(fv.c[j0], fv.s[j0]));
            let in_path_start = (-qf0).perp_dot(uf0).abs() < hw_f + CUT_IN_MARGIN_M;
            for step in 0..steps {
                let i = step * ego.k + a;
                let j = step * fv.k + f;
                let q = Vec2::new(ego.x[i], ego.y[i]);
                let qf = Vec2::new(fv.x[j], fv.y[j]);
                let rel = qf - q;
                let d2 = rel.length_squared();
                if d2 > 3600.0 {
                    continue;
                }
                let u = Vec2::new(ego.c[i], ego.s[i]);
                let uf = Vec2::new(fv.c[j], fv.s[j]);
                let lon = rel.dot(u);
                let same_way = uf.dot(u);
                if step < coll_steps && d2 <= (r_e + r_f) * (r_e + r_f) {
                    let eo = Obb {
                        centre: q,
                        c: u.x,
                        s: u.y,
                        hl: self.hl,
                        hw: self.hw,
                    };
                    let fo = Obb {
                        centre: qf,
                        c: uf.x,
                        s: uf.y,
                        hl: hl_f,
                        hw: hw_f,
                    };
                    // From behind by a car running the ego's way: not the
                    // ego's fault.
                    if obb_overlap(&eo, &fo) && !(is_actor && lon < 0.0 && same_way > 0.87) {
                        v.add(safety_rule::COLLISION, step);
                    }
                }
                // The ego's doing only when it moved across more than the
                // actor did (an actor changing into the ego's lane behind it
                // is not cut in on).
                if is_actor
                    && !in_path_start
                    && lon < 0.0
                    && same_way > 0.7
                    && q.perp_dot(uf0).abs() > (qf - qf0).perp_dot(uf0).abs()
                {
                    let behind = Behind {
                        q: qf,
                        u: uf,
                        v: fv.v[j],
                        half: (hl_f, hw_f),
                    };
                    self.check_cut_in((q, ego.v[i]), &behind, step, v);
                }
                if !is_actor || lon <= 0.0 || same_way < 0.7 {
                    continue;
                }
                let lat = rel.perp_dot(u).abs();
                if lat >= self.hw + hw_f + 0.3 {
                    continue;
                }
                let gap = lon - self.hl - hl_f;
                if gap < p.standstill_gap_m && gap < gap_start - 0.05 {
                    v.add(safety_rule::STANDSTILL_GAP, step);
                }
                let ve = ego.v[i].max(0.0);
                let vl = (fv.v[j] * same_way).max(0.0);
                let lead_stop = vl * vl / (2.0 * p.lead_brake);
                let d_safe = p.standstill_gap_m + ve * p.reaction_s + ve * ve / (2.0 * p.ego_brake)
                    - lead_stop;
                if gap < d_safe - 0.1 && ve > 0.1 {
                    // The proper response: braking at least as hard as it
                    // takes to stop short of where the leader could stop.
                    let room = (gap - p.standstill_gap_m + lead_stop).max(0.1);
                    let needed = (ve * ve / (2.0 * room)).min(p.max_decel);
                    if -ego.accel[i] < needed - 0.3 {
                        v.add(safety_rule::FOLLOWING_DISTANCE, step);
                    }
                }
            }
        }
    }

    /// Stop lines: red, amber it can stop for, stop signs crossed fast.
    fn check_stops(&self, ego: &NodeSamples<'_>, a: usize, al: &Along, v: &mut Verdict) {
        let p = &self.params;
        let front0 = self.s0 + self.hl;
        for st in &self.stops {
            let dist = st.s - front0;
            if dist < -0.1 {
                continue;
            }
            let Some(c) = (0..al.n).find(|&step| al.s[step] + self.hl >= st.s) else {
                continue;
            };
            let brake = |acc: f32| self.v0 * self.v0 / (2.0 * acc);
            let v_cross = ego.v[c * ego.k + a];
            let broken = match (st.kind, st.signal) {
                (stop_kind::SIGNAL, signal::RED) => brake(p.max_decel) <= dist,
                (stop_kind::SIGNAL, signal::AMBER) => brake(p.amber_decel) <= dist,
                (stop_kind::STOP, _) | (stop_kind::SIGNAL, signal::UNKNOWN) => {
                    v_cross > p.stop_line_speed && brake(p.max_decel) <= dist
                }
                _ => false,
            };
            if broken {
                v.add(safety_rule::STOP_LINE, c);
            }
        }
    }

    /// Cutting in: the ego, whose centre started outside the path of a vehicle
    /// behind running its way, is now in that path ahead of it; braking
    /// no harder than `cut_in_brake` to the ego's speed, the vehicle must
    /// keep the standstill gap (no reaction time: the ego has been in its
    /// view all along), or it is a following-distance violation on the
    /// ego's part. The ego at `q` with speed `v_ego`; the vehicle behind
    /// at one step as `behind`.
    fn check_cut_in(&self, (q, v_ego): (Vec2, f32), behind: &Behind, step: usize, v: &mut Verdict) {
        let Behind {
            q: qf,
            u: uf,
            v: v_f,
            half: (hl_f, hw_f),
        } = *behind;
        let p = &self.params;
        let rel = q - qf;
        // The ego's centre in the vehicle's corridor: nosing in to show
        // intent (part of the box across the line) is not yet cutting in.
        if rel.perp_dot(uf).abs() >= hw_f + CUT_IN_MARGIN_M {
            return;
        }
        let gap = rel.dot(uf) - self.hl - hl_f;
        if gap <= -hl_f {
            return; // beside it, not ahead: the collision check's
        }
        let (ve, vf) = (v_ego.max(0.0), v_f.max(0.0));
        // Closing at vf − ve while it brakes to the ego's speed.
        let closing = (vf - ve).max(0.0);
        let need = p.standstill_gap_m + closing * closing / (2.0 * p.cut_in_brake);
        if gap < need {
            v.add(safety_rule::FOLLOWING_DISTANCE, step);
        }
    }

    /// Conflict zones: right of way, and never coming to a stop inside one.
    fn check_zones(&self, ego: &NodeSamples<'_>, a: usize, al: &Along, v: &mut Verdict) {
        let p = &self.params;
        let n = al.n;
        if n == 0 {
            return;
        }
        let (front0, rear0) = (self.s0 + self.hl, self.s0 - self.hl);
        let last = (n - 1) * ego.k + a;
        let v_end = ego.v[last];
        for (zi, z) in self.zones.iter().enumerate() {
            if rear0 >= z.hi {
                continue;
            }
            let (f_end, r_end) = (al.s[n - 1] + self.hl, al.s[n - 1] - self.hl);
            // A merge is not a junction box: waiting at its end is normal.
            if !z.join {
                if v_end < CRAWL_MPS && f_end > z.lo + 0.5 && r_end < z.hi {
                    v.add(safety_rule::STOPS_IN_JUNCTION, n - 1);
                }
                if z.blocked && front0 < z.lo + 0.5 {
                    if let Some(s) = (0..n).find(|&s| al.s[s] + self.hl > z.lo + 0.5) {
                        v.add(safety_rule::STOPS_IN_JUNCTION, s);
                    }
                }
            }
            if !z.yields || front0 >= z.lo {
                continue;
            }
            let Some(enter) = (0..n).find(|&s| al.s[s] + self.hl >= z.lo) else {
                continue;
            };
            let conflict = if z.join {
                self.merge_conflict(ego, a, al, zi, z)
            } else {
                let t_enter = self.dt * (enter + 1) as f32;
                let t_clear = match (0..n).find(|&s| al.s[s] - self.hl >= z.hi) {
                    Some(s) => self.dt * (s + 1) as f32,
                    None if v_end >= 0.5 => self.dt * n as f32 + (z.hi - r_end) / v_end,
                    None => f32::INFINITY,
                };
                self.arrivals.iter().any(|ar| {
                    ar.zone == zi
                        && t_enter < ar.t_out + p.behind_gap_s
                        && ar.t_in < t_clear + p.priority_gap_s
                })
            };
            if conflict {
                v.add(safety_rule::RIGHT_OF_WAY, enter);
            }
        }
    }

    /// Merging in front of a vehicle with right of way: when the ego's rear
    /// passes the join, the vehicle must be far enough behind to follow it
    /// braking no harder than `yield_brake` (with the standstill gap; no
    /// reaction time, the merging ego has been in its view all along), and
    /// not beside it.
    fn merge_conflict(
        &self,
        ego: &NodeSamples<'_>,
        a: usize,
        al: &Along,
        zi: usize,
        z: &Zone,
    ) -> bool {
        let p = &self.params;
        let n = al.n;
        let join = z.lo + 0.5;
        let last = (n - 1) * ego.k + a;
        let v_end = ego.v[last];
        // When the rear passes the join, and at what speed.
        let (t_r, v_r) = match (0..n).find(|&s| al.s[s] - self.hl >= join) {
            Some(s) => (self.dt * (s + 1) as f32, ego.v[s * ego.k + a]),
            None if v_end >= 0.5 => (
                self.dt * n as f32 + (join - (al.s[n - 1] - self.hl)) / v_end,
                v_end,
            ),
            None => (f32::INFINITY, 0.0),
        };
        self.arrivals.iter().filter(|ar| ar.zone == zi).any(|ar| {
            if !t_r.is_finite() {
                // Stuck across the join: in the way of whoever comes.
                return ar.t_in <= self.dt * n as f32 + p.priority_gap_s;
            }
            // Its front's distance behind the join then (constant speed).
            let gap = ar.d - ar.half - ar.v * t_r;
            if gap < -2.0 * ar.half {
                return false; // it is ahead: the ego follows it
            }
            // No reaction time: the ego has been in its view all along.
            let need =
                p.standstill_gap_m + (ar.v * ar.v - v_r * v_r).max(0.0) / (2.0 * p.yield_brake);
            gap < need
        })
    }
}

/// Names of the rules in a mask, lowest code first.
pub fn rule_names(mask: u32) -> impl Iterator<Item = &'static str> {
    (1..safety_rule::COUNT)
        .filter(move |&c| mask & bit(c) != 0)
        .map(safety_rule::name)
}
