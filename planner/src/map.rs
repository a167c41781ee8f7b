//! The scene's map in the planning frame (scene v2): lanes with width,
//! speed limit and successors, drivable-area boundaries as segments, the
//! ego's route as one polyline with arc lengths, the previous plan
//! resampled at the plan's steps, and per agent the lane path it would
//! follow (for the lane-following samples).
//!
//! Everything lives in preallocated vectors sized for the wire capacities,
//! so rebuilding it per request allocates nothing.

use crate::geometry::{point_segment_distance_sq, Obb};
use glam::Vec2;
use rp_proto::{MAX_BOUNDARIES, MAX_BOUNDARY_POINTS, MAX_LANES, MAX_LANE_LINKS, MAX_LANE_POINTS};

/// Most points of one agent's lane path.
pub const MAX_PATH_POINTS: usize = 4 * MAX_LANE_POINTS;
/// Lane paths per agent: up to three branches at a fork (an actor's), or
/// a fork's two or a lane change (the ego's).
pub const MAX_BRANCHES: usize = 3;
/// An agent is on a lane when its centre is this close to a centreline
/// running its way (× the lane's half width, at least 2 m).
pub const ON_LANE_FACTOR: f32 = 1.5;

/// A lane's attributes (its points are in [`MapContext::lane_points`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaneInfo {
    /// Points `start..end` of `lane_points`.
    pub start: usize,
    /// End (exclusive).
    pub end: usize,
    /// Speed limit, m/s.
    pub limit: f32,
    /// Half the lane width, m.
    pub half_width: f32,
    /// Successor lane indices.
    pub succ: [u8; MAX_LANE_LINKS],
    /// Valid entries of `succ`.
    pub n_succ: u8,
    /// Lanes this lane gives way to where they cross or merge.
    pub yield_to: [u8; rp_proto::MAX_YIELD_LINKS],
    /// Valid entries of `yield_to`.
    pub n_yield: u8,
    /// Stop-line kind (`rp_proto::stop_kind`).
    pub stop_kind: u8,
    /// Arc length of the stop line from the lane's first point, m.
    pub stop_s: f32,
    /// Traffic-light state at the stop line (`rp_proto::signal`).
    pub signal: u8,
}

impl LaneInfo {
    /// Whether this lane gives way to lane `other`.
    pub fn yields_to(&self, other: usize) -> bool {
        self.yield_to[..(self.n_yield as usize).min(rp_proto::MAX_YIELD_LINKS)]
            .iter()
            .any(|&j| j as usize == other)
    }

    /// Whether lane `other` is one of its successors.
    pub fn has_successor(&self, other: usize) -> bool {
        self.succ[..(self.n_succ as usize).min(MAX_LANE_LINKS)]
            .iter()
            .any(|&j| j as usize == other)
    }
}

/// One lane of the route on the joined route polyline.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RouteLane {
    /// Lane index.
    pub lane: usize,
    /// Route arc length of the lane's first point, m.
    pub s0: f32,
    /// Route arc length of the lane's last point, m.
    pub s1: f32,
}

/// One lane segment as the unary pass sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaneSeg {
    /// Start point.
    pub a: Vec2,
    /// End point (driving direction a → b).
    pub b: Vec2,
    /// Half width of its lane, m.
    pub half_width: f32,
    /// Speed limit of its lane, m/s.
    pub limit: f32,
    /// The first segment of its lane (the lane is not known before `a`).
    pub first: bool,
    /// The last segment of its lane (the lane is not known past `b`).
    pub last: bool,
}

/// A polyline with cumulative arc lengths.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathRange {
    /// Points `start..end` of the owning point vector.
    pub start: usize,
    /// End (exclusive).
    pub end: usize,
}

impl PathRange {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// True when it has fewer than two points (no path).
    pub fn is_empty(&self) -> bool {
        self.len() < 2
    }
}

/// Position, unit tangent and arc length of the point at arc length `s`
/// along `pts` (cumulative lengths `cum`), extrapolating past either end.
pub fn point_at(pts: &[Vec2], cum: &[f32], s: f32) -> (Vec2, Vec2) {
    let n = pts.len();
    debug_assert!(n >= 2 && cum.len() == n);
    // Segments are few (≤ a few hundred) and s grows along a sample, but a
    // binary search keeps it simple and branch-light.
    let mut lo = 0usize;
    let mut hi = n - 1;
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if cum[mid] <= s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (a, b) = (pts[lo], pts[lo + 1]);
    let len = (cum[lo + 1] - cum[lo]).max(1e-6);
    let dir = (b - a) / len;
    (a + dir * (s - cum[lo]), dir)
}

/// Projection of `p` on the polyline `pts` restricted to arc lengths in
/// `[s_lo, s_hi]`: (arc length, distance). `None` when no segment is in
/// the window.
pub fn project(pts: &[Vec2], cum: &[f32], p: Vec2, s_lo: f32, s_hi: f32) -> Option<(f32, f32)> {
    let mut best: Option<(f32, f32)> = None;
    for i in 0..pts.len().saturating_sub(1) {
        if cum[i + 1] < s_lo || cum[i] > s_hi {
            continue;
        }
        let (a, b) = (pts[i], pts[i + 1]);
        let ab = b - a;
        let l2 = ab.length_squared().max(1e-12);
        let u = ((p - a).dot(ab) / l2).clamp(0.0, 1.0);
        let q = a + ab * u;
        let d2 = (p - q).length_squared();
        if best.is_none_or(|(_, bd)| d2 < bd) {
            best = Some((cum[i] + u * (cum[i + 1] - cum[i]), d2));
        }
    }
    best.map(|(s, d2)| (s, d2.sqrt()))
}

/// Whether the closed box touches the segment `a`–`b` (separating axis
/// test on the box's two axes and the segment's normal; touching counts).
#[inline]
pub fn box_touches_segment(bx: &Obb, a: Vec2, b: Vec2) -> bool {
    let (c, cs, sn, hl, hw) = (bx.centre, bx.c, bx.s, bx.hl, bx.hw);
    let (pa, pb) = (a - c, b - c);
    // Box axis u = (cs, sn).
    let (ua, ub) = (pa.x * cs + pa.y * sn, pb.x * cs + pb.y * sn);
    if ua.min(ub) > hl || ua.max(ub) < -hl {
        return false;
    }
    // Box axis v = (-sn, cs).
    let (va, vb) = (-pa.x * sn + pa.y * cs, -pb.x * sn + pb.y * cs);
    if va.min(vb) > hw || va.max(vb) < -hw {
        return false;
    }
    // Segment normal.
    let d = b - a;
    let n = Vec2::new(-d.y, d.x);
    let ln = n.length();
    if ln < 1e-9 {
        return true; // a point inside both slabs is inside the box
    }
    let n = n / ln;
    let r = hl * (n.x * cs + n.y * sn).abs() + hw * (-n.x * sn + n.y * cs).abs();
    n.dot(pa).abs() <= r
}

/// Distance between the closed box (as for [`box_touches_segment`]) and
/// the segment `a`–`b`, m: 0 when they touch, else the least distance of
/// the segment's end points to the box and of the box's four corners to
/// the segment (two disjoint convex sets are closest at a vertex of one
/// of them). Unlike the centre's distance less the half width, this sees
/// a line ahead of the box's front and a kerb corner by its corner.
#[inline]
pub fn box_segment_distance(bx: &Obb, a: Vec2, b: Vec2) -> f32 {
    let (c, cs, sn, hl, hw) = (bx.centre, bx.c, bx.s, bx.hl, bx.hw);
    if box_touches_segment(bx, a, b) {
        return 0.0;
    }
    let local = |p: Vec2| {
        let d = p - c;
        Vec2::new(d.x * cs + d.y * sn, -d.x * sn + d.y * cs)
    };
    let (la, lb) = (local(a), local(b));
    let to_box = |p: Vec2| {
        let ox = (p.x.abs() - hl).max(0.0);
        let oy = (p.y.abs() - hw).max(0.0);
        ox * ox + oy * oy
    };
    let mut d2 = to_box(la).min(to_box(lb));
    for (x, y) in [(hl, hw), (hl, -hw), (-hl, hw), (-hl, -hw)] {
        d2 = d2.min(crate::geometry::point_segment_distance_sq(
            Vec2::new(x, y),
            la,
            lb,
        ));
    }
    d2.sqrt()
}

/// The map of one request, in the planning frame.
#[derive(Debug, Default, Clone)]
pub struct MapContext {
    /// Every lane's points, concatenated.
    pub lane_points: Vec<Vec2>,
    /// Per lane: where its points are, limit, width, successors.
    pub lanes: Vec<LaneInfo>,
    /// Static obstacle boxes.
    pub obstacles: Vec<crate::geometry::Obb>,
    /// Goal kind code (`rp_proto::goal_kind`).
    pub goal_kind: u8,
    /// Goal point(s).
    pub goal_points: Vec<Vec2>,
    /// Every boundary segment (closed boundaries include the closing one).
    pub boundary_segs: Vec<(Vec2, Vec2)>,
    /// The route's lanes joined into one polyline.
    pub route_pts: Vec<Vec2>,
    /// Cumulative arc length of `route_pts`.
    pub route_cum: Vec<f32>,
    /// Speed limit of the route segment starting at each point.
    pub route_limit: Vec<f32>,
    /// The route's lanes with their arc lengths on `route_pts`.
    pub route_lanes: Vec<RouteLane>,
    /// The ego's arc length on the route now.
    pub route_s0: f32,
    /// Highest speed limit on the route ahead within the horizon's reach.
    pub route_limit_max: f32,
    /// Per plan step 1..=T: where the previous plan is at that time, if
    /// it covers it.
    pub prev_at: Vec<Option<Vec2>>,
    /// Lane-path points of every agent's branches, concatenated.
    pub path_pts: Vec<Vec2>,
    /// Cumulative arc length of `path_pts` (per branch from 0).
    pub path_cum: Vec<f32>,
    /// Speed limit of the lane each point of `path_pts` belongs to, m/s.
    pub path_pt_limit: Vec<f32>,
    /// Per node: its branches (empty ranges when it is on no lane).
    pub paths: Vec<[PathRange; MAX_BRANCHES]>,
    /// Per node and branch: signed lateral offset from the branch's path
    /// at the start, m (left positive).
    pub path_offset: Vec<[f32; MAX_BRANCHES]>,
    /// Per node and branch: over how long that offset fades out, s (a
    /// lane change takes longer than settling on one's own lane).
    pub path_merge_s: Vec<[f32; MAX_BRANCHES]>,
    /// Per node: the lowest speed limit of the lanes on its first path
    /// (∞ without a path), m/s.
    pub path_limit: Vec<f32>,
    /// Weight of the route distance in a point goal's energy, m/m (the
    /// engine copies [`crate::MapParams::point_goal_route`]).
    pub point_goal_route: f32,
    /// Per node: the lane it is on and the segment index in that lane.
    pub node_lane: Vec<Option<(usize, usize)>>,
    /// Per node: the line ahead it must stop at ([`Self::build_stops`];
    /// None for the ego, whose lines the safety envelope keeps).
    pub stop_ahead: Vec<Option<StopAhead>>,
}

/// A stop or give-way line ahead of an actor that the map says it must
/// stop at now: a stop sign, a red, amber (when it can stop) or unknown
/// signal, or a give-way line (or green light where its lane yields) with
/// priority traffic arriving.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopAhead {
    /// The line's centre on the lane's centreline.
    pub at: Vec2,
    /// Unit direction of the lane at the line.
    pub dir: Vec2,
    /// Half the lane's width, m.
    pub half_width: f32,
    /// Distance along the lanes from the actor's projection, m.
    pub distance: f32,
}

/// A line counts for an actor within this many seconds at its speed
/// (plus [`STOP_LOOK_M`]).
pub const STOP_LOOK_S: f32 = 4.0;
/// Distance added to [`STOP_LOOK_S`] at the actor's speed, m.
pub const STOP_LOOK_M: f32 = 15.0;
/// Priority traffic arrives when it is within this many seconds at its
/// speed of the lane it has priority on (plus [`STOP_LOOK_M`]).
pub const PRIORITY_LOOK_S: f32 = 6.0;
/// Moving slower than this and this close to a stop sign's line (m), an
/// actor has stopped at it.
pub const STOPPED_AT_LINE: (f32, f32) = (0.5, 3.0);

impl MapContext {
    /// Storage for the wire capacities and `nodes` agents.
    pub fn with_capacity(nodes: usize) -> MapContext {
        use rp_proto::*;
        let lane_pts = MAX_LANES * MAX_LANE_POINTS;
        MapContext {
            lane_points: Vec::with_capacity(lane_pts),
            lanes: Vec::with_capacity(MAX_LANES),
            obstacles: Vec::with_capacity(MAX_OBSTACLES),
            goal_kind: 0,
            goal_points: Vec::with_capacity(MAX_GOAL_POINTS),
            boundary_segs: Vec::with_capacity(MAX_BOUNDARIES * MAX_BOUNDARY_POINTS),
            route_pts: Vec::with_capacity(MAX_ROUTE_LANES * MAX_LANE_POINTS),
            route_cum: Vec::with_capacity(MAX_ROUTE_LANES * MAX_LANE_POINTS),
            route_limit: Vec::with_capacity(MAX_ROUTE_LANES * MAX_LANE_POINTS),
            route_lanes: Vec::with_capacity(MAX_ROUTE_LANES),
            route_s0: 0.0,
            route_limit_max: 0.0,
            prev_at: Vec::with_capacity(MAX_WAYPOINTS),
            path_pts: Vec::with_capacity(nodes * MAX_BRANCHES * MAX_PATH_POINTS),
            path_cum: Vec::with_capacity(nodes * MAX_BRANCHES * MAX_PATH_POINTS),
            path_pt_limit: Vec::with_capacity(nodes * MAX_BRANCHES * MAX_PATH_POINTS),
            paths: Vec::with_capacity(nodes),
            path_offset: Vec::with_capacity(nodes),
            path_merge_s: Vec::with_capacity(nodes),
            path_limit: Vec::with_capacity(nodes),
            point_goal_route: 0.0,
            node_lane: Vec::with_capacity(nodes),
            stop_ahead: Vec::with_capacity(nodes),
        }
    }

    /// Empties it, keeping capacity.
    pub fn clear(&mut self) {
        self.lane_points.clear();
        self.lanes.clear();
        self.obstacles.clear();
        self.goal_kind = 0;
        self.goal_points.clear();
        self.boundary_segs.clear();
        self.route_pts.clear();
        self.route_cum.clear();
        self.route_limit.clear();
        self.route_lanes.clear();
        self.route_s0 = 0.0;
        self.route_limit_max = 0.0;
        self.prev_at.clear();
        self.path_pts.clear();
        self.path_cum.clear();
        self.path_pt_limit.clear();
        self.paths.clear();
        self.path_offset.clear();
        self.path_merge_s.clear();
        self.path_limit.clear();
        self.node_lane.clear();
        self.stop_ahead.clear();
    }

    /// Points of lane `i`.
    pub fn lane(&self, i: usize) -> &[Vec2] {
        let l = &self.lanes[i];
        &self.lane_points[l.start..l.end]
    }

    /// Speed limit of the lane nearest to `p` (None without lanes).
    pub fn speed_limit_near(&self, p: Vec2) -> Option<f32> {
        let mut best = (f32::INFINITY, None);
        for (i, l) in self.lanes.iter().enumerate() {
            let d = crate::geometry::point_polyline_distance(p, self.lane(i));
            if d < best.0 {
                best = (d, Some(l.limit));
            }
        }
        best.1
    }

    /// The nearest lane running the way of `dir` (within 60°) whose
    /// centreline is within `ON_LANE_FACTOR` half widths of `p`: (lane,
    /// segment index in the lane, signed lateral offset, left positive).
    pub fn lane_of(&self, p: Vec2, dir: Vec2) -> Option<(usize, usize, f32)> {
        self.lane_near(p, dir, None, ON_LANE_FACTOR)
    }

    /// As [`Self::lane_of`], skipping lane `except`, within `factor` half
    /// widths.
    fn lane_near(
        &self,
        p: Vec2,
        dir: Vec2,
        except: Option<usize>,
        factor: f32,
    ) -> Option<(usize, usize, f32)> {
        let mut best: Option<(usize, usize, f32, f32)> = None;
        for (li, l) in self.lanes.iter().enumerate() {
            if except == Some(li) {
                continue;
            }
            let pts = &self.lane_points[l.start..l.end];
            let reach = (factor * l.half_width).max(2.0);
            for (si, w) in pts.windows(2).enumerate() {
                let seg = w[1] - w[0];
                let len = seg.length();
                if len < 1e-6 || seg.dot(dir) < 0.5 * len * dir.length() {
                    continue;
                }
                let d2 = point_segment_distance_sq(p, w[0], w[1]);
                if d2 > reach * reach || best.is_some_and(|b| d2 >= b.3) {
                    continue;
                }
                let side = (seg.x * (p - w[0]).y - seg.y * (p - w[0]).x) / len;
                best = Some((li, si, side, d2));
            }
        }
        best.map(|(l, s, side, _)| (l, s, side))
    }

    /// Appends the lane path starting at segment `seg` of lane `lane` and
    /// continuing through successors (`choose` picks the successor at each
    /// lane end, given the lane and its successors) until `length` m are
    /// covered or the points run out. Returns its range.
    fn push_path(
        &mut self,
        lane: usize,
        seg: usize,
        length: f32,
        mut choose: impl FnMut(usize, &[u8]) -> Option<usize>,
    ) -> (PathRange, f32) {
        let start = self.path_pts.len();
        let mut limit = f32::INFINITY;
        let cap = start + MAX_PATH_POINTS;
        let (mut li, mut from) = (lane, seg);
        let mut total = 0.0f32;
        let mut hops = 0;
        loop {
            let l = self.lanes[li];
            limit = limit.min(l.limit);
            for i in l.start + from..l.end {
                if self.path_pts.len() >= cap {
                    break;
                }
                let q = self.lane_points[i];
                if let Some(&prev) = self.path_pts[start..].last() {
                    let d = (q - prev).length();
                    if d < 1e-3 {
                        continue;
                    }
                    total += d;
                }
                self.path_pts.push(q);
                self.path_cum.push(total);
                self.path_pt_limit.push(l.limit);
            }
            hops += 1;
            if total >= length || self.path_pts.len() >= cap || hops > MAX_LANES {
                break;
            }
            match choose(li, &l.succ[..l.n_succ as usize]) {
                Some(next) if next < self.lanes.len() => {
                    li = next;
                    from = 0;
                }
                _ => break,
            }
        }
        (
            PathRange {
                start,
                end: self.path_pts.len(),
            },
            limit,
        )
    }

    /// Builds node `n`'s lane paths (pushes exactly one entry to `paths`
    /// and to `node_lane`):
    /// from the lane it is on, through successors, `length` m long; a fork
    /// within reach gives a second branch. For the ego (`route` given) the
    /// route's next lane is taken where it is a successor, and without a
    /// fork the second branch is a lane change to the neighbouring lane of
    /// its direction that leads towards the goal (a route lane first).
    pub fn build_paths(&mut self, pos: Vec2, heading: f32, length: f32, route: Option<&[u8]>) {
        let dir = Vec2::new(heading.cos(), heading.sin());
        let mut ranges = [PathRange::default(); MAX_BRANCHES];
        let mut offset = [0.0; MAX_BRANCHES];
        let mut merge_s = [crate::motion::LANE_MERGE_S; MAX_BRANCHES];
        let mut limit = f32::INFINITY;
        let is_ego = route.is_some();
        let on = self.lane_of(pos, dir);
        self.node_lane.push(on.map(|(l, s, _)| (l, s)));
        if let Some((lane, seg, side)) = on {
            offset = [side; MAX_BRANCHES];
            // The paths start at the segment's start: cover `length` from
            // the agent's projection on it.
            let l = self.lanes[lane];
            let (a, b) = (
                self.lane_points[l.start + seg],
                self.lane_points[l.start + seg + 1],
            );
            let ab = b - a;
            let u = ((pos - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            let length = length + u * ab.length();
            let route: &[u8] = route.unwrap_or(&[]);
            let along_route = |li: usize, succ: &[u8]| -> Option<usize> {
                let at = route.iter().position(|&r| r as usize == li)?;
                let next = *route.get(at + 1)?;
                succ.contains(&next).then_some(next as usize)
            };
            (ranges[0], limit) = self.push_path(lane, seg, length, |li, succ| {
                along_route(li, succ).or_else(|| succ.first().map(|&s| s as usize))
            });
            // Further branches: the other successors at the first fork (one
            // for the ego, whose second branch may be a lane change instead).
            let n_branches = if is_ego { 2 } else { MAX_BRANCHES };
            let mut forked = false;
            for b in 1..n_branches {
                // The first fork's (b)-th other successor, if it has one.
                let mut alternative = None;
                let (r, _) = self.push_path(lane, seg, length, |li, succ| {
                    if alternative.is_none() && succ.len() >= 2 {
                        let first = along_route(li, succ).unwrap_or(succ[0] as usize);
                        let alt = succ
                            .iter()
                            .map(|&s| s as usize)
                            .filter(|&s| s != first)
                            .nth(b - 1);
                        // A fork without this many alternatives ends the search.
                        alternative = Some(alt);
                        alt
                    } else {
                        along_route(li, succ).or_else(|| succ.first().map(|&s| s as usize))
                    }
                });
                if !matches!(alternative, Some(Some(_))) {
                    // No such branch: the path duplicates the first; drop it.
                    self.path_pts.truncate(r.start);
                    self.path_cum.truncate(r.start);
                    self.path_pt_limit.truncate(r.start);
                    break;
                }
                ranges[b] = r;
                forked = true;
            }
            if !forked && is_ego {
                if let Some((nl, nseg, nside)) = self.change_target(pos, dir, lane, route, length) {
                    (ranges[1], _) = self.push_path(nl, nseg, length, |li, succ| {
                        along_route(li, succ).or_else(|| succ.first().map(|&s| s as usize))
                    });
                    offset[1] = nside;
                    merge_s[1] = crate::motion::LANE_CHANGE_S;
                }
            }
            // Start the path at the agent's projection, not at the segment start.
            for r in ranges.iter_mut().filter(|r| !r.is_empty()) {
                let pts = &self.path_pts[r.start..r.end];
                let (a, b) = (pts[0], pts[1]);
                let ab = b - a;
                let u = ((pos - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
                let s0 = u * self.path_cum[r.start + 1];
                for c in &mut self.path_cum[r.start..r.end] {
                    *c -= s0;
                }
            }
        }
        self.paths.push(ranges);
        self.path_offset.push(offset);
        self.path_merge_s.push(merge_s);
        self.path_limit.push(limit);
    }

    /// Finds, after [`Self::build_paths`] for every node, each actor's
    /// line ahead that it must stop at (pushes one entry per node to
    /// `stop_ahead`; the ego's is None). The line is searched on the lane
    /// the actor is on and the next two of its first path, within
    /// `STOP_LOOK_S` at its speed plus `STOP_LOOK_M`.
    pub fn build_stops(&mut self, inits: &[crate::motion::AgentInit]) {
        use rp_proto::{signal, stop_kind};
        for (n, init) in inits.iter().enumerate() {
            let found = if n == 0 { None } else { self.stop_of(n, init) };
            let must = found.and_then(|(stop, lane, kind, sig)| {
                let v = init.speed.max(0.0);
                let d = stop.distance;
                let must = match (kind, sig) {
                    (stop_kind::STOP, _) => {
                        let stopped = v < STOPPED_AT_LINE.0 && d < STOPPED_AT_LINE.1;
                        !stopped || self.priority_arriving(n, lane, inits)
                    }
                    (stop_kind::SIGNAL, signal::RED | signal::UNKNOWN) => true,
                    // Amber: stop when the line is reachable at a comfortable
                    // deceleration.
                    (stop_kind::SIGNAL, signal::AMBER) => {
                        v * v <= 2.0 * crate::motion::COMFORT_DECEL.abs() * d.max(0.0)
                    }
                    (stop_kind::SIGNAL, _) | (stop_kind::YIELD, _) => {
                        self.priority_arriving(n, lane, inits)
                    }
                    _ => false,
                };
                must.then_some(stop)
            });
            self.stop_ahead.push(must);
        }
    }

    /// The first line ahead of node `n` within reach: (line, its lane,
    /// stop kind, signal).
    fn stop_of(
        &self,
        n: usize,
        init: &crate::motion::AgentInit,
    ) -> Option<(StopAhead, usize, u8, u8)> {
        let (mut li, seg) = self.node_lane.get(n).copied().flatten()?;
        let pos = Vec2::new(init.x, init.y);
        let reach = init.speed.max(0.0) * STOP_LOOK_S + STOP_LOOK_M;
        // The actor's arc length on its lane.
        let pts = self.lane(li);
        let mut s_here = 0.0;
        for w in pts[..=seg].windows(2) {
            s_here += (w[1] - w[0]).length();
        }
        let (a, b) = (pts[seg], pts[seg + 1]);
        let ab = b - a;
        s_here += ((pos - a).dot(ab) / ab.length().max(1e-6)).clamp(0.0, ab.length());
        let mut before = -s_here; // distance from the actor to this lane's start
        for _ in 0..3 {
            let l = self.lanes[li];
            if l.stop_kind != rp_proto::stop_kind::NONE && l.stop_kind < rp_proto::stop_kind::COUNT
            {
                let d = before + l.stop_s;
                if (-0.5..=reach).contains(&d) {
                    let pts = self.lane(li);
                    let last = pts.len() - 2;
                    let mut acc = 0.0f32;
                    for (i, w) in pts.windows(2).enumerate() {
                        let len = (w[1] - w[0]).length();
                        if acc + len >= l.stop_s || i == last {
                            let dir = (w[1] - w[0]) / len.max(1e-6);
                            let stop = StopAhead {
                                at: w[0] + dir * (l.stop_s - acc).clamp(0.0, len),
                                dir,
                                half_width: l.half_width,
                                distance: d.max(0.0),
                            };
                            return Some((stop, li, l.stop_kind, l.signal));
                        }
                        acc += len;
                    }
                }
            }
            let lane_len: f32 = self
                .lane(li)
                .windows(2)
                .map(|w| (w[1] - w[0]).length())
                .sum();
            before += lane_len;
            if before > reach || l.n_succ == 0 {
                return None;
            }
            let next = l.succ[0] as usize;
            if next >= self.lanes.len() {
                return None;
            }
            li = next;
        }
        None
    }

    /// Whether another agent is arriving on a lane that lane `lane` (a
    /// line's lane) or one of its successors yields to: on that lane, or
    /// on a lane up to two links before it and within [`PRIORITY_LOOK_S`]
    /// at its speed plus [`STOP_LOOK_M`] of its start.
    fn priority_arriving(&self, n: usize, lane: usize, inits: &[crate::motion::AgentInit]) -> bool {
        let l = self.lanes[lane];
        let yields_to = |p: usize| {
            l.yields_to(p)
                || l.succ[..l.n_succ as usize].iter().any(|&s| {
                    (s as usize) < self.lanes.len() && self.lanes[s as usize].yields_to(p)
                })
        };
        for (m, other) in inits.iter().enumerate() {
            if m == n {
                continue;
            }
            let Some((ol, _)) = self.node_lane.get(m).copied().flatten() else {
                continue;
            };
            // The priority lane it is on or leads into within two links.
            let mut target = None;
            if yields_to(ol) {
                target = Some(ol);
            } else {
                let o = self.lanes[ol];
                for &s1 in &o.succ[..o.n_succ as usize] {
                    let s1 = s1 as usize;
                    if s1 >= self.lanes.len() {
                        continue;
                    }
                    if yields_to(s1) {
                        target = Some(s1);
                        break;
                    }
                    let o1 = self.lanes[s1];
                    if let Some(&s2) = o1.succ[..o1.n_succ as usize]
                        .iter()
                        .find(|&&s2| (s2 as usize) < self.lanes.len() && yields_to(s2 as usize))
                    {
                        target = Some(s2 as usize);
                        break;
                    }
                }
            }
            let Some(t) = target else { continue };
            if t == ol {
                return true;
            }
            let start = self.lane_points[self.lanes[t].start];
            let d = (Vec2::new(other.x, other.y) - start).length();
            if d <= other.speed.max(0.0) * PRIORITY_LOOK_S + STOP_LOOK_M {
                return true;
            }
        }
        false
    }

    /// The neighbouring lane (same direction, centreline within 2.5 of
    /// the own lane's half widths × 2) a lane change should aim for: a
    /// route lane if one is near, else, when the own lane ends without a
    /// successor within `length`, the one that runs on furthest past that
    /// end, else the one nearest the goal; none without a goal or route.
    fn change_target(
        &self,
        pos: Vec2,
        dir: Vec2,
        own: usize,
        route: &[u8],
        length: f32,
    ) -> Option<(usize, usize, f32)> {
        let factor = 5.0;
        // How far ahead the own lane ends when it has no successor.
        let own_lane = &self.lanes[own];
        let own_end = (own_lane.n_succ == 0)
            .then(|| self.lane_points[own_lane.end - 1])
            .map(|e| (e - pos).dot(dir))
            .filter(|&d| d < length);
        let mut best: Option<((usize, usize, f32), f32)> = None;
        let mut except = own;
        // Up to the two nearest other lanes, scored.
        for _ in 0..2 {
            let Some(c) = self.lane_near(pos, dir, Some(except), factor) else {
                break;
            };
            if c.2.abs() < 1.0 {
                break; // an overlapping duplicate of the own lane
            }
            let l = &self.lanes[c.0];
            let (a, b) = (
                self.lane_points[l.start + c.1],
                self.lane_points[l.start + c.1 + 1],
            );
            let ab = b - a;
            let p = a + ab * ((pos - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            // How far the candidate runs on past the own lane's end.
            let runs_on = own_end.map(|d| {
                let cl = &self.lanes[c.0];
                (self.lane_points[cl.end - 1] - pos).dot(dir) - d
            });
            let score = if route.contains(&(c.0 as u8)) {
                -1.0
            } else if let Some(r) = runs_on.filter(|&r| r > 1.0) {
                -1.0 - r
            } else {
                match self.goal_kind {
                    rp_proto::goal_kind::POINT => {
                        let g = self.goal_points[0];
                        (p - g).length() - (pos - g).length()
                    }
                    rp_proto::goal_kind::LANE if self.goal_points.len() >= 2 => {
                        crate::geometry::point_polyline_distance(p, &self.goal_points)
                            - crate::geometry::point_polyline_distance(pos, &self.goal_points)
                    }
                    _ => f32::INFINITY,
                }
            };
            if score.is_finite() && best.is_none_or(|b| score < b.1) {
                best = Some((c, score));
            }
            except = c.0;
        }
        // Only change towards a lane that is nearer the goal than one's own
        // position (by more than a metre).
        best.filter(|(_, sc)| *sc < -1.0).map(|(c, _)| c)
    }

    /// Points and cumulative lengths of a path range.
    pub fn path(&self, r: PathRange) -> (&[Vec2], &[f32]) {
        (
            &self.path_pts[r.start..r.end],
            &self.path_cum[r.start..r.end],
        )
    }

    /// Joins the route's lanes into one polyline and finds the ego's arc
    /// length on it (projection within the first lane's reach).
    pub fn build_route(&mut self, route: &[u8], ego: Vec2, reach: f32) {
        let mut total = 0.0f32;
        for &li in route {
            let Some(l) = self.lanes.get(li as usize).copied() else {
                continue;
            };
            let mut s0 = None;
            for i in l.start..l.end {
                let q = self.lane_points[i];
                if let Some(&prev) = self.route_pts.last() {
                    let d = (q - prev).length();
                    if d < 1e-3 {
                        continue;
                    }
                    total += d;
                }
                s0.get_or_insert(total);
                self.route_pts.push(q);
                self.route_cum.push(total);
                self.route_limit.push(l.limit);
            }
            self.route_lanes.push(RouteLane {
                lane: li as usize,
                s0: s0.unwrap_or(total),
                s1: total,
            });
        }
        if self.route_pts.len() < 2 {
            self.route_pts.clear();
            self.route_cum.clear();
            self.route_limit.clear();
            self.route_lanes.clear();
            return;
        }
        let (pts, cum) = (&self.route_pts, &self.route_cum);
        self.route_s0 = project(pts, cum, ego, f32::NEG_INFINITY, f32::INFINITY)
            .map(|(s, _)| s)
            .unwrap_or(0.0);
        let (lo, hi) = (self.route_s0 - 1.0, self.route_s0 + reach);
        self.route_limit_max = (0..pts.len() - 1)
            .filter(|&i| cum[i + 1] >= lo && cum[i] <= hi)
            .map(|i| self.route_limit[i])
            .fold(0.0, f32::max);
    }

    /// True when the route is usable.
    pub fn has_route(&self) -> bool {
        self.route_pts.len() >= 2
    }
}

/// Compile-time check that the capacities used above fit the wire's.
const _: () = assert!(MAX_BOUNDARIES * MAX_BOUNDARY_POINTS >= 64);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_segment_touching_cases() {
        // Unit heading +x, 4 × 2 box at the origin.
        let bx = Obb::new(0.0, 0.0, 0.0, 4.0, 2.0);
        let t = |a: [f32; 2], b: [f32; 2]| box_touches_segment(&bx, Vec2::from(a), Vec2::from(b));
        assert!(t([-5.0, 0.5], [5.0, 0.5]), "crosses the box");
        assert!(t([-5.0, 1.0], [5.0, 1.0]), "touches the long side");
        assert!(!t([-5.0, 1.01], [5.0, 1.01]), "just clear of it");
        assert!(!t([2.5, -5.0], [2.5, 5.0]), "beyond the front");
        assert!(t([2.0, -5.0], [2.0, 5.0]), "touches the front");
        // Diagonal lines x + y = c near the corner (2, 1), where x + y = 3.
        assert!(t([1.4, 1.5], [2.9, 0.0]), "clips the corner");
        assert!(!t([1.6, 1.5], [3.1, 0.0]), "misses the corner");
        // Segment ending before the box.
        assert!(!t([-5.0, 0.0], [-2.5, 0.0]));
        // Rotated box: 45°, corner along +x at 2.12 m.
        let turned = Obb {
            c: std::f32::consts::FRAC_1_SQRT_2,
            s: std::f32::consts::FRAC_1_SQRT_2,
            ..bx
        };
        let r =
            |a: [f32; 2], b: [f32; 2]| box_touches_segment(&turned, Vec2::from(a), Vec2::from(b));
        assert!(r([2.0, -5.0], [2.0, 5.0]));
        assert!(!r([2.2, -5.0], [2.2, 5.0]));
    }

    /// A xorshift stream of uniform numbers in [0, 1) for random test cases.
    fn uniform_stream(mut st: u64) -> impl FnMut() -> f32 {
        move || {
            st ^= st << 13;
            st ^= st >> 7;
            st ^= st << 17;
            (st >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    #[test]
    fn box_segment_agrees_with_dense_point_sampling() {
        // Brute force: sample the segment densely, test points in the box
        // (with a tolerance band around the decision boundary).
        let mut rnd = uniform_stream(0x1234_5678_9abc_def0u64);
        let mut checked = 0;
        for _ in 0..5000 {
            let h = rnd() * 6.3;
            let (sn, cs) = h.sin_cos();
            let (hl, hw) = (1.0 + 2.0 * rnd(), 0.5 + rnd());
            let a = Vec2::new(8.0 * rnd() - 4.0, 8.0 * rnd() - 4.0);
            let b = Vec2::new(8.0 * rnd() - 4.0, 8.0 * rnd() - 4.0);
            let inside = |p: Vec2, m: f32| {
                let u = p.x * cs + p.y * sn;
                let v = -p.x * sn + p.y * cs;
                u.abs() <= hl + m && v.abs() <= hw + m
            };
            let hit_in = (0..=2000).any(|i| inside(a + (b - a) * (i as f32 / 2000.0), -0.01));
            let hit_out = (0..=2000).any(|i| inside(a + (b - a) * (i as f32 / 2000.0), 0.01));
            let bx = Obb {
                centre: Vec2::ZERO,
                c: cs,
                s: sn,
                hl,
                hw,
            };
            let got = box_touches_segment(&bx, a, b);
            if hit_in {
                assert!(got, "missed {a} {b}");
            }
            if !hit_out {
                assert!(!got, "false hit {a} {b}");
            }
            checked += 1;
        }
        assert_eq!(checked, 5000);
    }

    #[test]
    fn box_segment_distance_agrees_with_dense_point_sampling() {
        // Brute force: the least point-to-box distance over points densely
        // spaced along the segment (≤ 3 mm apart).
        let mut rnd = uniform_stream(0x0fed_cba9_8765_4321u64);
        for _ in 0..2000 {
            let h = rnd() * 6.3;
            let (sn, cs) = h.sin_cos();
            let (hl, hw) = (1.0 + 2.0 * rnd(), 0.5 + rnd());
            let c = Vec2::new(rnd() - 0.5, rnd() - 0.5);
            let a = Vec2::new(8.0 * rnd() - 4.0, 8.0 * rnd() - 4.0);
            let b = Vec2::new(8.0 * rnd() - 4.0, 8.0 * rnd() - 4.0);
            let bx = Obb {
                centre: c,
                c: cs,
                s: sn,
                hl,
                hw,
            };
            let brute = (0..=4000)
                .map(|i| {
                    crate::geometry::point_box_distance(a + (b - a) * (i as f32 / 4000.0), &bx)
                })
                .fold(f32::INFINITY, f32::min);
            let got = box_segment_distance(&bx, a, b);
            assert!(
                got <= brute + 1e-4 && got >= brute - 3e-3,
                "{a} {b}: {got} vs {brute}"
            );
        }
    }

    #[test]
    fn box_segment_distance_hand_values() {
        // 4.8 × 1.9 box at the origin heading +x: front at x = 2.4, sides
        // at y = ±0.95.
        let bx = Obb::new(0.0, 0.0, 0.0, 4.8, 1.9);
        let d = |a: [f32; 2], b: [f32; 2]| box_segment_distance(&bx, Vec2::from(a), Vec2::from(b));
        // A lane-end line 3 cm ahead of the front: the centre is 2.43 m
        // away (2.43 − 0.95 = 1.48 m by centre distance less half width).
        assert!((d([2.43, -2.0], [2.43, 2.0]) - 0.03).abs() < 1e-5);
        // 3 cm into the box: touching.
        assert_eq!(d([2.37, -2.0], [2.37, 2.0]), 0.0);
        // Beside the box: the side's gap, 0.5 m.
        assert!((d([-5.0, 1.45], [5.0, 1.45]) - 0.5).abs() < 1e-5);
        // A kerb whose end point sits off the front-left corner (2.4, 0.95)
        // by (0.1, 0.05): √(0.01 + 0.0025).
        assert!((d([2.5, 1.0], [5.0, 3.0]) - 0.0125f32.sqrt()).abs() < 1e-5);
        // A diagonal kerb x + y = 3.45 + 0.2·√2, closest to the corner:
        // 0.2 m.
        let o = 3.35 + 0.2 * std::f32::consts::SQRT_2;
        assert!((d([o - 3.0, 3.0], [o + 3.0, -3.0]) - 0.2).abs() < 1e-4);
        // Rotated by 90° (heading +y), the same line now lies beside the
        // box: 2.43 − 0.95.
        assert!(
            (box_segment_distance(
                &Obb {
                    c: 0.0,
                    s: 1.0,
                    ..bx
                },
                Vec2::new(2.43, -2.0),
                Vec2::new(2.43, 2.0)
            ) - 1.48)
                .abs()
                < 1e-5
        );
    }

    #[test]
    fn projection_and_point_at_follow_a_turning_polyline() {
        let pts = [
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 10.0),
        ];
        let cum = [0.0, 10.0, 20.0];
        let (p, d) = point_at(&pts, &cum, 15.0);
        assert!((p - Vec2::new(10.0, 5.0)).length() < 1e-5 && (d - Vec2::Y).length() < 1e-5);
        // A point beside the second leg projects there (arc length 15), not
        // onto the straight line between the ends.
        let (s, dist) = project(&pts, &cum, Vec2::new(11.0, 5.0), -1.0, 100.0).unwrap();
        assert!((s - 15.0).abs() < 1e-4 && (dist - 1.0).abs() < 1e-4);
        // The window restricts the search.
        assert!(project(&pts, &cum, Vec2::new(11.0, 5.0), 30.0, 40.0).is_none());
    }
}
