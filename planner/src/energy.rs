//! Energies of the joint model: actor-specific (unary) features and
//! weights, the ego's goal energy, and the pairwise interaction energy
//! (collision γ plus speed-weighted safety-distance violation) with exact
//! culling, so the cost follows the number of near (a, b, t) triples.

use crate::geometry::{
    obb_overlap, point_box_distance, point_polyline_distance, point_segment_distance_sq, Obb,
};
use crate::math::lt_mask;
use crate::params::{ModelParams, UnaryWeights};
use crate::sampler::{AgentInit, NodeSamples};
use glam::Vec2;

pub use crate::map::MapContext;
use crate::map::{box_segment_distance, box_touches_segment, project, LaneSeg, StopAhead};

/// Whose unary pass it is, with what only that role has.
#[derive(Clone, Copy, Debug)]
pub enum NodeRole<'a> {
    /// The ego: the previous plan per step (its consistency term) and the
    /// boundary clearance on the box (`NodeMap::box_clearance`).
    Ego {
        /// Where the previous plan is at each step, if it covers it.
        prev_at: &'a [Option<Vec2>],
    },
    /// An actor: the line ahead it must stop at, if any.
    Actor {
        /// [`MapContext::stop_ahead`] of its node.
        stop: Option<StopAhead>,
    },
}

impl<'a> NodeRole<'a> {
    /// Node `n`'s role in `map`: the ego is node 0.
    pub fn of(map: &'a MapContext, n: usize) -> NodeRole<'a> {
        if n == 0 {
            NodeRole::Ego {
                prev_at: &map.prev_at,
            }
        } else {
            NodeRole::Actor {
                stop: map.stop_ahead.get(n).copied().flatten(),
            }
        }
    }

    /// Whether it is the ego's.
    pub fn is_ego(&self) -> bool {
        matches!(self, NodeRole::Ego { .. })
    }
}

/// Feature vector of one sample (each a horizon average unless noted).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UnaryFeatures {
    /// Mean squared deviation from sample 0 (the CV/CTRV continuation), m².
    pub deviation: f32,
    /// Mean squared acceleration (actors: its difference from the observed
    /// acceleration decaying over `OBSERVED_ACCEL_DECAY_S`).
    pub accel: f32,
    /// Mean squared jerk.
    pub jerk: f32,
    /// Mean squared lateral acceleration (actors: its excess over the
    /// observed one, speed × yaw rate).
    pub lat_accel: f32,
    /// Mean squared speed above the limit (actors: above the limit or
    /// their current speed, whichever is higher).
    pub overspeed: f32,
    /// Mean squared speed below the limit.
    pub underspeed: f32,
    /// Mean squared distance to the nearest lane centreline running the
    /// sample's way, capped at [`LANE_OFFSET_CAP_M`] (3 probe steps).
    pub lane_offset: f32,
    /// Mean squared obstacle-clearance violation.
    pub obstacle: f32,
    /// 1 if the box hits a static obstacle at some step.
    pub obstacle_hit: f32,
    /// 1 if the box touches a drivable-area boundary at some step.
    pub offroad: f32,
    /// Mean squared violation of the boundary clearance, m²: of the box's
    /// distance to each boundary segment for the ego
    /// (`box_segment_distance`: its corners count), of the centre's
    /// distance less the half width for actors (the feature their weights
    /// were fitted with).
    pub boundary: f32,
    /// 1 if at some step the speed exceeds the lane's limit plus the
    /// tolerance while not braking towards it at 2.5 m/s² or more.
    pub speed_hard: f32,
    /// Mean squared distance beyond the lane's own edge (centreline offset
    /// minus half the lane width plus half the box width, less
    /// [`LANE_EDGE_SLACK_M`]), at the 3 probes, m², the offset capped at
    /// [`LANE_OFFSET_CAP_M`]; a probe charges 0 without a lane of the
    /// sample's direction within reach, or when the nearest one is a lane
    /// continued past its first or last point ([`beyond_lane_end`]: the
    /// scene does not say where that lane runs there).
    pub out_of_lane: f32,
    /// Mean squared deviation from the previous plan over the steps it
    /// covers, each capped at `consistency_cap_m`², m².
    pub consistency: f32,
    /// 1 if the sample passes a line the actor must stop at
    /// (`crate::map::StopAhead`) faster than `STOP_PASS_SPEED`.
    pub stop_line: f32,
}

/// Passing a line the actor must stop at slower than this (m/s) is
/// stopping at it.
pub const STOP_PASS_SPEED: f32 = 1.5;

impl UnaryFeatures {
    /// The motion-model part of [`UnaryFeatures::energy`]: deviation from
    /// the history's continuation, acceleration, jerk, lateral
    /// acceleration (what a sample says about how the agent moves, as
    /// opposed to where: the map terms).
    pub fn motion_energy(&self, w: &UnaryWeights) -> f32 {
        w.deviation * self.deviation
            + w.accel * self.accel
            + w.jerk * self.jerk
            + w.lat_accel * self.lat_accel
    }

    /// The weighted energy (obstacle hits, boundary contact and the hard
    /// speed limit cost `gamma` times their weights; running a line the
    /// map says to stop at costs `gamma`, like a hit).
    pub fn energy(&self, w: &UnaryWeights, gamma: f32) -> f32 {
        w.deviation * self.deviation
            + w.accel * self.accel
            + w.jerk * self.jerk
            + w.lat_accel * self.lat_accel
            + w.overspeed * self.overspeed
            + w.underspeed * self.underspeed
            + w.lane_offset * self.lane_offset
            + w.obstacle * self.obstacle
            + gamma * self.obstacle_hit
            + gamma * w.offroad * self.offroad
            + w.boundary * self.boundary
            + gamma * w.speed_hard * self.speed_hard
            + w.out_of_lane * self.out_of_lane
            + w.consistency * self.consistency
            + gamma * self.stop_line
    }
}

/// A lane segment runs a sample's way when their directions are within
/// 60° (cos 60° = 0.5).
pub const LANE_DIRECTION_COS: f32 = 0.5;

/// Lane offset charged beyond the nearest centreline when no lane nearby
/// runs the sample's way (wrong-way driving), m: one lane width.
pub const WRONG_WAY_M: f32 = 3.5;

/// Lane offsets saturate here, m (two lane widths): farther from every
/// lane of one's direction is uniformly "off the map", which also lets the
/// per-probe segment lists hold only segments this close to the samples.
pub const LANE_OFFSET_CAP_M: f32 = 7.0;

/// Deceleration a sample above the limit must at least show to escape the
/// hard speed term, m/s² (a faster agent entering a slower zone brakes).
pub const LIMIT_BRAKE: f32 = 2.5;

/// How far past its lane's edge a box may reach before the out-of-lane
/// term starts, m (ordinary weaving within the lane costs nothing).
pub const LANE_EDGE_SLACK_M: f32 = 0.5;

/// When `p` lies before the first point of `sg`'s lane or past its last
/// one (projected on `sg`: a lane window's clipped end, or a lane that
/// stops), the squared distance from `p` to the segment's line, that is to
/// the lane continued straight; `None` otherwise. Where that continuation
/// is the nearest lane of the sample's way, the scene does not say where
/// the lane runs, and the out-of-lane term charges nothing.
pub fn beyond_lane_end(p: Vec2, sg: &LaneSeg) -> Option<f32> {
    if !(sg.first || sg.last) {
        return None;
    }
    let d = sg.b - sg.a;
    let l2 = d.length_squared();
    let r = p - sg.a;
    let u = r.dot(d);
    if l2 <= 0.0 || !((sg.first && u < 0.0) || (sg.last && u > l2)) {
        return None;
    }
    let cross = d.perp_dot(r);
    Some(cross * cross / l2)
}

/// How far past a lane's first and last points the per-probe segment lists
/// look for its continuation, m (beyond a horizon's travel).
pub const LANE_END_REACH_M: f32 = 100.0;

/// The steps at which the lane offset is probed (a third, two thirds and
/// the end of the horizon).
pub fn lane_probes(t: usize) -> [usize; 3] {
    [t / 3, (2 * t) / 3, t - 1]
}

/// Map scratch of the unary pass: nearby lane segments, per lane-probe
/// step those within [`LANE_OFFSET_CAP_M`] of the node's samples, nearby
/// obstacles, and per step the boundary segments within reach.
#[derive(Debug, Default)]
pub struct MapScratch {
    near: Vec<LaneSeg>,
    probe: Vec<LaneSeg>,
    obs: Vec<Obb>,
    bnear: Vec<(Vec2, Vec2)>,
    bstep: Vec<(Vec2, Vec2)>,
    bends: Vec<usize>,
}

impl MapScratch {
    /// Storage for `segments` lane segments, `obstacles` obstacles and
    /// `boundary` boundary segments.
    pub fn with_capacity(segments: usize, obstacles: usize, boundary: usize) -> MapScratch {
        MapScratch {
            near: Vec::with_capacity(segments),
            probe: Vec::with_capacity(3 * segments),
            obs: Vec::with_capacity(obstacles),
            bnear: Vec::with_capacity(boundary),
            bstep: Vec::with_capacity(4 * boundary),
            bends: Vec::with_capacity(rp_proto::MAX_WAYPOINTS + 1),
        }
    }
}

/// What the unary pass of one node sees of the map (borrowed lists).
#[derive(Clone, Copy)]
pub struct NodeMap<'a> {
    /// Speed limit of the lane nearest the agent now.
    pub speed_limit: Option<f32>,
    /// Per probe step, the lane segments near the samples.
    pub lane_segments: [&'a [LaneSeg]; 3],
    /// Nearby obstacles.
    pub obstacles: &'a [Obb],
    /// Boundary segments near step `s`: `bseg[bends[s]..bends[s + 1]]`.
    pub bseg: &'a [(Vec2, Vec2)],
    /// Offsets into `bseg` per step (len T + 1), empty without boundaries.
    pub bends: &'a [usize],
    /// Previous plan positions per step (ego only; empty otherwise).
    pub prev_at: &'a [Option<Vec2>],
    /// Whether any lane segment is near.
    pub has_lanes: bool,
    /// Whether the boundary clearance is measured on the box (the ego's)
    /// rather than from the centre less the half width (actors').
    pub box_clearance: bool,
    /// The line ahead the agent must stop at (actors).
    pub stop: Option<StopAhead>,
}

/// The observed acceleration that an actor's acceleration feature is
/// measured against decays with this time constant, s.
pub const OBSERVED_ACCEL_DECAY_S: f32 = 1.0;

/// Features of sample `a` of a node.
pub fn unary_features(
    ns: &NodeSamples<'_>,
    a: usize,
    init: &AgentInit,
    m: &NodeMap<'_>,
    w: &UnaryWeights,
    p: &ModelParams,
) -> UnaryFeatures {
    let (k, t) = (ns.k, ns.t);
    let dt = p.model.dt;
    let clearance = w.obstacle_clearance;
    let obstacles = m.obstacles;
    let inv_t = 1.0 / t as f32;
    let mut f = UnaryFeatures::default();
    let mut prev_a = init.accel;
    let hw = 0.5 * init.width;
    let hl = 0.5 * init.length;
    // What an agent that follows its observed motion (an actor) does now
    // is free: its acceleration (decaying), its lateral acceleration and
    // its speed; only more is charged.
    let (mut a_ref, a_decay, lat_ref, v_ref) = if init.follows_observed {
        (
            init.accel,
            (-dt / OBSERVED_ACCEL_DECAY_S).exp(),
            (init.speed.max(0.0) * init.yaw_rate).abs(),
            init.speed,
        )
    } else {
        (0.0, 0.0, 0.0, 0.0)
    };
    for step in 0..t {
        let i = step * k + a;
        let r = step * k;
        let dx = ns.x[i] - ns.x[r];
        let dy = ns.y[i] - ns.y[r];
        f.deviation += dx * dx + dy * dy;
        let acc = ns.accel[i];
        a_ref *= a_decay;
        let da = acc - a_ref;
        f.accel += da * da;
        let j = (acc - prev_a) / dt;
        f.jerk += j * j;
        prev_a = acc;
        let v = ns.v[i];
        let lat = ((v * v * ns.curv[i]).abs() - lat_ref).max(0.0);
        f.lat_accel += lat * lat;
        if let Some(lim) = m.speed_limit {
            let o = (v - lim.max(v_ref)).max(0.0);
            let u = (lim - v).max(0.0);
            f.overspeed += o * o;
            f.underspeed += u * u;
        }
        if !obstacles.is_empty() {
            let me = Obb {
                centre: Vec2::new(ns.x[i], ns.y[i]),
                c: ns.c[i],
                s: ns.s[i],
                hl,
                hw,
            };
            for o in obstacles {
                let d = (crate::geometry::point_box_distance(me.centre, o) - hw).max(0.0);
                let viol = (clearance - d).max(0.0);
                f.obstacle += viol * viol;
                if f.obstacle_hit == 0.0 && obb_overlap(&me, o) {
                    f.obstacle_hit = 1.0;
                }
            }
        }
        if m.bends.len() > step + 1 {
            let c = Vec2::new(ns.x[i], ns.y[i]);
            let sample_box = Obb {
                centre: c,
                c: ns.c[i],
                s: ns.s[i],
                hl,
                hw,
            };
            let bc = w.boundary_clearance;
            for &(s0, s1) in &m.bseg[m.bends[step]..m.bends[step + 1]] {
                if m.box_clearance {
                    let d = box_segment_distance(&sample_box, s0, s1);
                    if d == 0.0 {
                        f.offroad = 1.0;
                    }
                    let viol = (bc - d).max(0.0);
                    f.boundary += viol * viol;
                    continue;
                }
                if f.offroad == 0.0 && box_touches_segment(&sample_box, s0, s1) {
                    f.offroad = 1.0;
                }
                if bc > 0.0 {
                    let d = point_segment_distance_sq(c, s0, s1).sqrt() - hw;
                    let viol = (bc - d).max(0.0);
                    f.boundary += viol * viol;
                }
            }
        }
        if let Some(st) = m.stop {
            // Crossing the line (its lateral extent plus a metre) this step.
            let now = Vec2::new(ns.x[i], ns.y[i]) - st.at;
            let before = if step == 0 {
                Vec2::new(init.x, init.y) - st.at
            } else {
                Vec2::new(ns.x[i - k], ns.y[i - k]) - st.at
            };
            let (a0, a1) = (before.dot(st.dir), now.dot(st.dir));
            let lateral = now.perp_dot(st.dir).abs();
            if a0 <= 0.0 && a1 > 0.0 && lateral <= st.half_width + 1.0 && v > STOP_PASS_SPEED {
                f.stop_line = 1.0;
            }
        }
        if let Some(Some(q)) = m.prev_at.get(step) {
            let d2 = (Vec2::new(ns.x[i], ns.y[i]) - *q).length_squared();
            f.consistency += d2.min(p.objective.consistency_cap_m * p.objective.consistency_cap_m);
        }
    }
    if m.has_lanes {
        let probes = lane_probes(t);
        let mut limits = [f32::INFINITY; 3];
        for (pi, (&step, segs)) in probes.iter().zip(m.lane_segments).enumerate() {
            let i = step * k + a;
            let p = Vec2::new(ns.x[i], ns.y[i]);
            let f_dir = Vec2::new(ns.c[i], ns.s[i]);
            // Only lanes running the sample's way count: a car on the
            // oncoming lane (or swerving onto it) is not "on a lane".
            let (mut same, mut any) = (f32::INFINITY, f32::INFINITY);
            let mut same_seg = LaneSeg::default();
            // The out-of-lane distance: as `same`, but past a lane's first
            // or last point the distance to its (straight) continuation,
            // and then unknown.
            let (mut ool, mut ool_hw, mut ool_known) = (f32::INFINITY, 0.0f32, false);
            let c2 = LANE_DIRECTION_COS * LANE_DIRECTION_COS;
            for sg in segs {
                let d2 = point_segment_distance_sq(p, sg.a, sg.b);
                any = any.min(d2);
                // cos(angle) ≥ LANE_DIRECTION_COS without a square root.
                let seg = sg.b - sg.a;
                let dot = seg.dot(f_dir);
                if dot >= 0.0 && dot * dot >= c2 * seg.length_squared() {
                    if d2 < same {
                        same = d2;
                        same_seg = *sg;
                    }
                    let (e2, known) = match beyond_lane_end(p, sg) {
                        Some(l2) => (l2, false),
                        None => (d2, true),
                    };
                    if e2 < ool {
                        (ool, ool_hw, ool_known) = (e2, sg.half_width, known);
                    }
                }
            }
            let d_same = same.sqrt();
            let d = d_same.min(any.sqrt() + WRONG_WAY_M).min(LANE_OFFSET_CAP_M);
            f.lane_offset += d * d;
            if same.is_finite() {
                limits[pi] = same_seg.limit;
            }
            if ool_known && ool_hw > 0.0 {
                let edge = (ool_hw - hw).max(0.0) + LANE_EDGE_SLACK_M;
                let excess = (ool.sqrt().min(LANE_OFFSET_CAP_M) - edge).max(0.0);
                f.out_of_lane += excess * excess;
            }
        }
        f.lane_offset /= 3.0;
        f.out_of_lane /= 3.0;
        if w.speed_hard > 0.0 {
            // The limit of step s: that of the first probe at or after it
            // (a lower limit ahead is anticipated up to a third of the
            // horizon), or the agent's own lane's.
            let v0 = init.speed;
            for step in 0..t {
                let pi = probes.iter().position(|&q| q >= step).unwrap_or(2);
                let lim = limits[pi].min(m.speed_limit.unwrap_or(f32::INFINITY));
                if !lim.is_finite() {
                    continue;
                }
                let allowed =
                    (lim + p.map.speed_tolerance).max(v0 - LIMIT_BRAKE * dt * (step + 1) as f32);
                if ns.v[step * k + a] > allowed {
                    f.speed_hard = 1.0;
                    break;
                }
            }
        }
    }
    f.deviation *= inv_t;
    f.accel *= inv_t;
    f.jerk *= inv_t;
    f.lat_accel *= inv_t;
    f.overspeed *= inv_t;
    f.underspeed *= inv_t;
    f.obstacle *= inv_t;
    f.boundary *= inv_t;
    let covered = m.prev_at.iter().take(t).filter(|q| q.is_some()).count();
    if covered > 0 {
        f.consistency /= covered as f32;
    }
    f
}

/// Lane segments, obstacles and boundary segments within reach of an
/// agent (so the unary pass does not scan the whole map per sample).
pub fn nearby_map(
    init: &AgentInit,
    map: &MapContext,
    horizon_s: f32,
    segs: &mut Vec<LaneSeg>,
    obs: &mut Vec<Obb>,
    bsegs: &mut Vec<(Vec2, Vec2)>,
) {
    segs.clear();
    obs.clear();
    bsegs.clear();
    let p = Vec2::new(init.x, init.y);
    let reach = (init.speed + 3.0 * horizon_s) * horizon_s + init.radius() + 10.0;
    for (i, l) in map.lanes.iter().enumerate() {
        let pts = map.lane(i);
        let last = pts.len().saturating_sub(2);
        for (j, w) in pts.windows(2).enumerate() {
            if point_segment_distance_sq(p, w[0], w[1]) <= reach * reach {
                segs.push(LaneSeg {
                    a: w[0],
                    b: w[1],
                    half_width: l.half_width,
                    limit: l.limit,
                    first: j == 0,
                    last: j == last,
                });
            }
        }
    }
    for o in &map.obstacles {
        if (o.centre - p).length() <= reach + o.radius() {
            obs.push(*o);
        }
    }
    for &(a, b) in &map.boundary_segs {
        if point_segment_distance_sq(p, a, b) <= reach * reach {
            bsegs.push((a, b));
        }
    }
}

/// The AABB of a node's sample centres at `step`.
fn step_aabb(ns: &NodeSamples<'_>, step: usize) -> (f32, f32, f32, f32) {
    let (xs, ys) = (
        &ns.x[step * ns.k..(step + 1) * ns.k],
        &ns.y[step * ns.k..(step + 1) * ns.k],
    );
    (
        xs.iter().copied().fold(f32::INFINITY, f32::min),
        xs.iter().copied().fold(f32::NEG_INFINITY, f32::max),
        ys.iter().copied().fold(f32::INFINITY, f32::min),
        ys.iter().copied().fold(f32::NEG_INFINITY, f32::max),
    )
}

/// Squared gap between a segment's AABB and an AABB (0 when they overlap).
fn seg_aabb_gap2(a: Vec2, b: Vec2, bb: (f32, f32, f32, f32)) -> f32 {
    let (x0, x1, y0, y1) = bb;
    let gx = (a.x.min(b.x) - x1).max(x0 - a.x.max(b.x)).max(0.0);
    let gy = (a.y.min(b.y) - y1).max(y0 - a.y.max(b.y)).max(0.0);
    gx * gx + gy * gy
}

/// One node's inputs to its unary pass: its samples, start state and
/// class weights, the map, the parameters and its role.
#[derive(Clone, Copy)]
pub struct UnaryInputs<'a> {
    /// The node's samples.
    pub samples: NodeSamples<'a>,
    /// Its start state (history, class, size).
    pub init: &'a AgentInit,
    /// Its class's unary weights.
    pub weights: &'a UnaryWeights,
    /// The map in the planning frame.
    pub map: &'a MapContext,
    /// The model parameters.
    pub params: &'a ModelParams,
    /// Ego or actor, with what only that role has.
    pub role: NodeRole<'a>,
}

/// Writes the unary energy of every sample of a node into `out` (len K).
/// `off_road`: per sample whether it touches a boundary (len K; the
/// ego's pass fills it, see `crate::objective::ObjectiveTerms::reset`).
pub fn unary_node(
    node: &UnaryInputs<'_>,
    scratch: &mut MapScratch,
    out: &mut [f32],
    mut off_road: Option<&mut [bool]>,
) {
    let (ns, init, w, p) = (&node.samples, node.init, node.weights, node.params);
    with_node_map(node, scratch, |nm| {
        for (a, o) in out.iter_mut().enumerate().take(ns.k) {
            let f = unary_features(ns, a, init, nm, w, p);
            if let Some(off) = off_road.as_deref_mut() {
                off[a] = f.offroad > 0.0;
            }
            *o = f.energy(w, p.model.gamma);
        }
    });
}

/// Computes the [`UnaryFeatures`] of every sample of a node (the ones
/// [`unary_node`] weighs) and hands each to `visit(sample, features)`, for
/// dumps and training. The weights select the map lists (clearances,
/// which terms are on).
pub fn unary_node_features(
    node: &UnaryInputs<'_>,
    scratch: &mut MapScratch,
    mut visit: impl FnMut(usize, &UnaryFeatures),
) {
    let (ns, init, w, p) = (&node.samples, node.init, node.weights, node.params);
    with_node_map(node, scratch, |nm| {
        for a in 0..ns.k {
            visit(a, &unary_features(ns, a, init, nm, w, p));
        }
    });
}

/// Gathers what a node's unary pass needs of the map into `scratch` and
/// hands it to `f`.
fn with_node_map(node: &UnaryInputs<'_>, scratch: &mut MapScratch, f: impl FnOnce(&NodeMap<'_>)) {
    let (ns, init, w, map, p, role) = (
        &node.samples,
        node.init,
        node.weights,
        node.map,
        node.params,
        node.role,
    );
    let (prev_at, box_clearance, stop): (&[Option<Vec2>], bool, _) = match role {
        NodeRole::Ego { prev_at } => (prev_at, true, None),
        NodeRole::Actor { stop } => (&[], false, stop),
    };
    let horizon_s = p.model.dt * ns.t as f32;
    let MapScratch {
        near,
        probe,
        obs,
        bnear,
        bstep,
        bends,
    } = scratch;
    nearby_map(init, map, horizon_s, near, obs, bnear);
    let limit = map.speed_limit_near(Vec2::new(init.x, init.y));
    // Per probe step, the segments that can be within the cap of a sample
    // (segment AABB against the samples' AABB: a lower bound of distance);
    // a lane's first and last segments with their straight continuation
    // ([`LANE_END_REACH_M`]), which the out-of-lane term measures past
    // the lane's ends.
    probe.clear();
    let mut ends = [0usize; 3];
    for (pi, &step) in lane_probes(ns.t).iter().enumerate() {
        let bb = step_aabb(ns, step);
        for sg in near.iter() {
            let (mut a, mut b) = (sg.a, sg.b);
            if sg.first || sg.last {
                let dir = (b - a).normalize_or_zero() * LANE_END_REACH_M;
                if sg.first {
                    a -= dir;
                }
                if sg.last {
                    b += dir;
                }
            }
            if seg_aabb_gap2(a, b, bb) <= LANE_OFFSET_CAP_M * LANE_OFFSET_CAP_M {
                probe.push(*sg);
            }
        }
        ends[pi] = probe.len();
    }
    // Per step, the boundary segments a box (or its clearance) can reach.
    bstep.clear();
    bends.clear();
    let use_boundaries = !bnear.is_empty() && (w.offroad > 0.0 || w.boundary > 0.0);
    if use_boundaries {
        let r = init.radius() + w.boundary_clearance.max(0.0) + 0.5 * init.width;
        bends.push(0);
        for step in 0..ns.t {
            let bb = step_aabb(ns, step);
            for &(a, b) in bnear.iter() {
                if seg_aabb_gap2(a, b, bb) <= r * r {
                    bstep.push((a, b));
                }
            }
            bends.push(bstep.len());
        }
    }
    let nm = NodeMap {
        speed_limit: limit,
        lane_segments: [
            &probe[..ends[0]],
            &probe[ends[0]..ends[1]],
            &probe[ends[1]..ends[2]],
        ],
        obstacles: obs,
        bseg: bstep,
        bends,
        prev_at,
        has_lanes: !near.is_empty(),
        box_clearance,
        stop,
    };
    f(&nm);
}

/// Goal energy G of every ego sample (not weighted). Point goal: distance
/// of the final waypoint, but no closer than what the speed limit allows
/// (`reach_cap`: the farthest the ego may legally get, m; ∞ without a
/// limit), so that a goal cannot pay for speeding. Lane goal: mean
/// waypoint distance to the polyline. Route goal: the progress along the
/// route short of the legal reach plus the mean distance from the route.
pub fn goal_energy(ns: &NodeSamples<'_>, map: &MapContext, reach_cap: f32, out: &mut [f32]) {
    let (k, t) = (ns.k, ns.t);
    let d0 = map.goal_points.first().map(|g| g.length()).unwrap_or(0.0);
    let point_floor = (d0 - reach_cap).max(0.0);
    for (a, o) in out.iter_mut().enumerate().take(k) {
        *o = match map.goal_kind {
            rp_proto::goal_kind::POINT => {
                let i = (t - 1) * k + a;
                let d = (Vec2::new(ns.x[i], ns.y[i]) - map.goal_points[0])
                    .length()
                    .max(point_floor);
                if map.point_goal_route > 0.0 && map.has_route() {
                    d + map.point_goal_route * route_distance(ns, a, map)
                } else {
                    d
                }
            }
            rp_proto::goal_kind::LANE => {
                let mut s = 0.0;
                for step in 0..t {
                    let i = step * k + a;
                    s += point_polyline_distance(Vec2::new(ns.x[i], ns.y[i]), &map.goal_points);
                }
                s / t as f32
            }
            rp_proto::goal_kind::ROUTE if map.has_route() => route_goal(ns, a, map, reach_cap),
            _ => 0.0,
        };
    }
}

/// A waypoint farther than this from the route gains no route progress,
/// m (half a 4 m lane): a path that leaves the route (through a junction
/// instead of turning) is not paid for the arc length its projection
/// sweeps.
pub const ROUTE_CORRIDOR_M: f32 = 2.0;

/// Route goal of sample `a`: `cap − min(progress, cap)` plus the mean
/// distance of the waypoints from the route, where progress is the arc
/// length gained along the route by waypoints within
/// [`ROUTE_CORRIDOR_M`] of it (projections searched only ahead of the
/// previous step's, so a route that turns or loops is followed, not cut).
pub fn route_goal(ns: &NodeSamples<'_>, a: usize, map: &MapContext, reach_cap: f32) -> f32 {
    let (s_end, lateral) = follow_route(ns, a, map, f32::INFINITY);
    let progress = s_end - map.route_s0;
    let cum = &map.route_cum[..];
    let cap = reach_cap.min(cum[cum.len() - 1] - map.route_s0).max(0.0);
    (cap - progress.min(cap)) + lateral / ns.t as f32
}

/// Follows sample `a` along the route: each waypoint is projected only
/// ahead of the previous step's projection (advanced by waypoints within
/// [`ROUTE_CORRIDOR_M`]), so a route that turns or loops is followed, not
/// cut. Returns the last projection's arc length and the sum over steps
/// of the distance from the route, each capped at `lateral_cap` (a
/// waypoint with no projection counts [`LANE_OFFSET_CAP_M`]).
fn follow_route(ns: &NodeSamples<'_>, a: usize, map: &MapContext, lateral_cap: f32) -> (f32, f32) {
    let (k, t) = (ns.k, ns.t);
    let (pts, cum) = (&map.route_pts[..], &map.route_cum[..]);
    let mut s_prev = map.route_s0;
    let mut lateral = 0.0;
    for step in 0..t {
        let i = step * k + a;
        let p = Vec2::new(ns.x[i], ns.y[i]);
        let step_reach = 2.0 * ns.v[i].max(1.0) * 0.5 + 5.0;
        match project(pts, cum, p, s_prev - 1.0, s_prev + step_reach) {
            Some((s, d)) => {
                if d <= ROUTE_CORRIDOR_M {
                    s_prev = s_prev.max(s);
                }
                lateral += d.min(lateral_cap);
            }
            None => lateral += LANE_OFFSET_CAP_M,
        }
    }
    (s_prev, lateral)
}

/// Mean distance of sample `a`'s waypoints from the route (projections
/// searched ahead of the previous step's as in [`route_goal`]), m.
pub fn route_distance(ns: &NodeSamples<'_>, a: usize, map: &MapContext) -> f32 {
    follow_route(ns, a, map, LANE_OFFSET_CAP_M).1 / ns.t as f32
}

/// Per-node culling data and a sample-major copy of the poses: per-step
/// AABB of all sample centres; per chunk of `LANES` steps the chunk's
/// AABB, and per sample its chord over the chunk (start, per-step
/// displacement, largest deviation of a pose from the chord) and the
/// chunk's poses as eight lanes.
#[derive(Debug, Default, Clone)]
pub struct NodeBounds {
    /// Per step: [min x, max x, min y, max y].
    pub step_aabb: Vec<[f32; 4]>,
    /// Per chunk: AABB over the chunk's steps.
    pub chunk_aabb: Vec<[f32; 4]>,
    /// Per chunk, per sample (index `chunk * K8 + a`, K8 = K rounded up to
    /// a multiple of `LANES`; the padding samples start at x = y = ∞, so
    /// no chord test passes them): chord start x.
    pub x0: Vec<f32>,
    /// Chord start y.
    pub y0: Vec<f32>,
    /// Chord displacement per step, x.
    pub ux: Vec<f32>,
    /// Chord displacement per step, y.
    pub uy: Vec<f32>,
    /// Largest distance of a pose of the chunk from its chord point,
    /// inflated against rounding.
    pub dev: Vec<f32>,
    /// Per chunk, per sample (index `chunk * K + a`, so a chunk's samples
    /// are one slice): x, y, cos, sin, speed of the chunk's steps as lanes
    /// (steps past T repeat the last).
    pub lanes: Vec<ChunkLanes>,
    /// The chords of `x0` … `dev` per block of eight samples (index
    /// `chunk * K8 / 8 + a / 8`, lane `a % 8`): one block of the chord test
    /// is one struct.
    pub chords: Vec<ChordBlock>,
}

/// The chords of eight samples over one chunk (see [`NodeBounds`]).
#[derive(Debug, Default, Clone, Copy)]
pub struct ChordBlock {
    /// Chord start x.
    pub x0: [f32; LANES],
    /// Chord start y.
    pub y0: [f32; LANES],
    /// Chord displacement per step, x.
    pub ux: [f32; LANES],
    /// Chord displacement per step, y.
    pub uy: [f32; LANES],
    /// Largest distance of a pose from its chord point, inflated.
    pub dev: [f32; LANES],
}

/// Steps per chunk of the coarse-to-fine interaction test, and SIMD lanes
/// of its exact pass (eight f32 = one AVX2 register).
pub const LANES: usize = 8;

/// One sample's poses over one chunk, one lane per step.
#[derive(Debug, Default, Clone, Copy)]
pub struct ChunkLanes {
    /// x, m.
    pub x: [f32; LANES],
    /// y, m.
    pub y: [f32; LANES],
    /// cos(heading).
    pub c: [f32; LANES],
    /// sin(heading).
    pub s: [f32; LANES],
    /// Speed, m/s.
    pub v: [f32; LANES],
}

/// Number of chunks for T steps.
pub fn num_chunks(t: usize) -> usize {
    t.div_ceil(LANES)
}

/// Absolute slack (m) added to chord deviations: covers f32 rounding of
/// coordinates up to the 10 km the wire accepts.
const CHORD_SLACK: f32 = 0.01;

fn bbox_of(xs: impl Iterator<Item = (f32, f32)>) -> [f32; 4] {
    let mut bb = [
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
    ];
    for (x, y) in xs {
        bb[0] = bb[0].min(x);
        bb[1] = bb[1].max(x);
        bb[2] = bb[2].min(y);
        bb[3] = bb[3].max(y);
    }
    bb
}

impl NodeBounds {
    /// Storage for K samples and T steps.
    pub fn with_capacity(k: usize, t: usize) -> NodeBounds {
        let c = num_chunks(t);
        NodeBounds {
            step_aabb: Vec::with_capacity(t),
            chunk_aabb: Vec::with_capacity(c),
            x0: Vec::with_capacity(c * k.next_multiple_of(LANES)),
            y0: Vec::with_capacity(c * k.next_multiple_of(LANES)),
            ux: Vec::with_capacity(c * k.next_multiple_of(LANES)),
            uy: Vec::with_capacity(c * k.next_multiple_of(LANES)),
            dev: Vec::with_capacity(c * k.next_multiple_of(LANES)),
            lanes: Vec::with_capacity(c * k),
            chords: Vec::with_capacity(c * k.div_ceil(LANES)),
        }
    }

    /// Recomputes the bounds and lanes of a node's samples.
    #[inline(never)] // a frame of its own for instruction counts per stage
    pub fn compute(&mut self, ns: &NodeSamples<'_>) {
        let (k, t) = (ns.k, ns.t);
        let nc = num_chunks(t);
        self.step_aabb.clear();
        for step in 0..t {
            let o = step * k;
            let bb = bbox_of(
                ns.x[o..o + k]
                    .iter()
                    .copied()
                    .zip(ns.y[o..o + k].iter().copied()),
            );
            self.step_aabb.push(bb);
        }
        self.chunk_aabb.clear();
        for c in 0..nc {
            let (t0, t1) = (c * LANES, ((c + 1) * LANES).min(t));
            let bb = bbox_of(
                self.step_aabb[t0..t1]
                    .iter()
                    .flat_map(|s| [(s[0], s[2]), (s[1], s[3])]),
            );
            self.chunk_aabb.push(bb);
        }
        let kp = k.next_multiple_of(LANES);
        for (v, pad) in [
            (&mut self.x0, f32::INFINITY),
            (&mut self.y0, f32::INFINITY),
            (&mut self.ux, 0.0),
            (&mut self.uy, 0.0),
            (&mut self.dev, 0.0),
        ] {
            v.clear();
            v.resize(nc * kp, pad);
        }
        self.lanes.clear();
        self.lanes.resize(nc * k, ChunkLanes::default());
        // Sample-inner loops (a node's step is one slice over the samples):
        // the same operations per sample as one sample at a time.
        for c in 0..nc {
            let (t0, t1) = (c * LANES, ((c + 1) * LANES).min(t));
            let lanes = &mut self.lanes[c * k..(c + 1) * k];
            for l in 0..LANES {
                let o = (t0 + l).min(t1 - 1) * k;
                let cols = ns.x[o..o + k]
                    .iter()
                    .zip(&ns.y[o..o + k])
                    .zip(ns.c[o..o + k].iter().zip(&ns.s[o..o + k]))
                    .zip(&ns.v[o..o + k]);
                for (lane, (((&x, &y), (&c, &s)), &v)) in lanes.iter_mut().zip(cols) {
                    lane.x[l] = x;
                    lane.y[l] = y;
                    lane.c[l] = c;
                    lane.s[l] = s;
                    lane.v[l] = v;
                }
            }
            let span = (t1 - t0 - 1).max(1) as f32;
            let q = c * kp;
            let (oa, ob) = (t0 * k, (t1 - 1) * k);
            let x0 = &mut self.x0[q..q + k];
            let y0 = &mut self.y0[q..q + k];
            let ux = &mut self.ux[q..q + k];
            let uy = &mut self.uy[q..q + k];
            let dev = &mut self.dev[q..q + k];
            x0.copy_from_slice(&ns.x[oa..oa + k]);
            y0.copy_from_slice(&ns.y[oa..oa + k]);
            for (u, (&xb, &xa)) in ux.iter_mut().zip(ns.x[ob..ob + k].iter().zip(&*x0)) {
                *u = (xb - xa) / span;
            }
            for (u, (&yb, &ya)) in uy.iter_mut().zip(ns.y[ob..ob + k].iter().zip(&*y0)) {
                *u = (yb - ya) / span;
            }
            // Largest squared distance of a pose from its chord point,
            // accumulated in `dev` in step order.
            dev.fill(0.0);
            for (n, st) in (t0..t1).enumerate() {
                let o = st * k;
                let nf = n as f32;
                let pts = ns.x[o..o + k].iter().zip(&ns.y[o..o + k]);
                let chord = x0.iter().zip(&*y0).zip(ux.iter().zip(&*uy));
                for (d2, ((&x, &y), ((&xs, &ys), (&ux, &uy)))) in dev.iter_mut().zip(pts.zip(chord))
                {
                    let dx = x - (xs + nf * ux);
                    let dy = y - (ys + nf * uy);
                    *d2 = d2.max(dx * dx + dy * dy);
                }
            }
            for d in dev.iter_mut() {
                *d = d.sqrt() * 1.001 + CHORD_SLACK;
            }
        }
        self.chords.clear();
        let blocks = self
            .x0
            .chunks_exact(LANES)
            .zip(self.y0.chunks_exact(LANES))
            .zip(self.ux.chunks_exact(LANES).zip(self.uy.chunks_exact(LANES)))
            .zip(self.dev.chunks_exact(LANES));
        for (((x0, y0), (ux, uy)), dev) in blocks {
            self.chords.push(ChordBlock {
                x0: x0.try_into().unwrap(),
                y0: y0.try_into().unwrap(),
                ux: ux.try_into().unwrap(),
                uy: uy.try_into().unwrap(),
                dev: dev.try_into().unwrap(),
            });
        }
    }
}

/// Box sizes of a pair and the reach beyond which nothing interacts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairGeom {
    /// Half length / half width of i.
    pub hl_i: f32,
    /// Half width of i.
    pub hw_i: f32,
    /// Half length of j.
    pub hl_j: f32,
    /// Half width of j.
    pub hw_j: f32,
    /// Centre distance below which boxes may touch: r_i + r_j.
    pub touch: f32,
    /// Centre distance at or beyond which the energy is exactly 0:
    /// max(d_safe + max(r_i, r_j), r_i + r_j).
    pub reach: f32,
}

impl PairGeom {
    /// Geometry of agents i and j.
    pub fn new(i: &AgentInit, j: &AgentInit, d_safe: f32) -> PairGeom {
        let (ri, rj) = (i.radius(), j.radius());
        PairGeom {
            hl_i: 0.5 * i.length,
            hw_i: 0.5 * i.width,
            hl_j: 0.5 * j.length,
            hw_j: 0.5 * j.width,
            touch: ri + rj,
            reach: (d_safe + ri.max(rj)).max(ri + rj) * 1.0001 + 1e-3,
        }
    }
}

fn aabb_gap(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let gx = (b[0] - a[1]).max(a[0] - b[1]).max(0.0);
    let gy = (b[2] - a[3]).max(a[2] - b[3]).max(0.0);
    (gx * gx + gy * gy).sqrt()
}

/// True when the per-step sample AABBs of two nodes come within `reach` at
/// some step (otherwise the edge is exactly zero and dropped).
pub fn may_interact(bi: &NodeBounds, bj: &NodeBounds, reach: f32) -> bool {
    bi.step_aabb
        .iter()
        .zip(&bj.step_aabb)
        .any(|(a, b)| aabb_gap(a, b) < reach)
}

/// Scratch for one interaction matrix computation.
#[derive(Debug, Default, Clone)]
pub struct PairScratch {
    /// Per block of eight b, the chord test's comparison mask.
    masks: Vec<u8>,
}

impl PairScratch {
    /// Storage for K samples.
    pub fn with_capacity(k: usize) -> PairScratch {
        PairScratch {
            masks: vec![0; k.div_ceil(LANES).max(1)],
        }
    }
}

/// One sample of a node at one step: box centre (m), heading as cos / sin,
/// speed (m/s); what the safety term reads of each side of a pair.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepPose {
    pub(crate) x: f32,
    pub(crate) y: f32,
    pub(crate) c: f32,
    pub(crate) s: f32,
    pub(crate) v: f32,
}

impl StepPose {
    /// Entry `i` (`step * k + sample`) of a node's samples.
    #[inline(always)]
    pub(crate) fn of(n: &NodeSamples<'_>, i: usize) -> StepPose {
        StepPose {
            x: n.x[i],
            y: n.y[i],
            c: n.c[i],
            s: n.s[i],
            v: n.v[i],
        }
    }
}

impl StepPose {
    /// The box centre, m.
    #[inline(always)]
    pub(crate) fn centre(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }

    /// The box of half extents `hl`, `hw` at this pose.
    #[inline(always)]
    pub(crate) fn obb(&self, hl: f32, hw: f32) -> Obb {
        Obb {
            centre: self.centre(),
            c: self.c,
            s: self.s,
            hl,
            hw,
        }
    }
}

/// Energy of one (a, b, t) triple without the collision term: speed-weighted
/// squared safety-distance violation of both centres against the other box
/// (`a` is node i of `g`, `b` node j).
#[inline(always)]
pub(crate) fn safety_term(a: StepPose, b: StepPose, g: &PairGeom, d_safe: f32) -> f32 {
    let dab = point_box_distance(a.centre(), &b.obb(g.hl_j, g.hw_j));
    let dba = point_box_distance(b.centre(), &a.obb(g.hl_i, g.hw_i));
    let ha = (d_safe - dab).max(0.0);
    let hb = (d_safe - dba).max(0.0);
    a.v * ha * ha + b.v * hb * hb
}

/// Sum of eight lanes as a tree (a fixed order, fewer dependent adds than
/// a left fold).
#[inline(always)]
fn hsum(v: &[f32; LANES]) -> f32 {
    ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]))
}

/// Exact energy terms of one (a, b) pair over one chunk, all steps as
/// lanes: the safety sum over the `valid` steps and whether the boxes
/// overlapped at one of them (tested only when `want_hit`). Branch-free
/// per lane so it vectorises. A lane whose centres are `reach` or more
/// apart adds exactly 0 (the penalty needs a centre within `d_safe` of the
/// other box, and `reach` exceeds `d_safe` plus either half diagonal), so
/// no lane is gated for the penalty. The box test runs only when at some
/// valid lane each centre is within its own half diagonal `reach_i` /
/// `reach_j` (inflated against rounding) of the other box, which holds
/// wherever the boxes overlap (a common point is within i's half diagonal
/// of i's centre and inside j's box); `open[l]` is 0 on valid lanes and −∞
/// on padding.
#[inline(always)]
fn chunk_terms(
    (a, b): (&ChunkLanes, &ChunkLanes),
    (valid, open): (&[f32; LANES], &[f32; LANES]),
    (reach_i, reach_j): (f32, f32),
    g: &PairGeom,
    d_safe: f32,
    want_hit: bool,
) -> (f32, bool) {
    let (hl_i, hw_i, hl_j, hw_j) = (g.hl_i, g.hw_i, g.hl_j, g.hw_j);
    let mut pen = [0.0f32; LANES];
    let mut gate = [0.0f32; LANES];
    for l in 0..LANES {
        let dx = b.x[l] - a.x[l];
        let dy = b.y[l] - a.y[l];
        let (ca, sa, cb, sb) = (a.c[l], a.s[l], b.c[l], b.s[l]);
        // The centre offset on b's axes (a's centre in b's frame, negated:
        // |·| is symmetric) and on a's axes.
        let pb1 = (dx * cb + dy * sb).abs();
        let pb2 = (-dx * sb + dy * cb).abs();
        let pa1 = (dx * ca + dy * sa).abs();
        let pa2 = (-dx * sa + dy * ca).abs();
        let (ox, oy) = ((pb1 - hl_j).max(0.0), (pb2 - hw_j).max(0.0));
        let dab = (ox * ox + oy * oy).sqrt();
        let (px, py) = ((pa1 - hl_i).max(0.0), (pa2 - hw_i).max(0.0));
        let dba = (px * px + py * py).sqrt();
        let ha = (d_safe - dab).max(0.0);
        let hb = (d_safe - dba).max(0.0);
        pen[l] = valid[l] * (a.v[l] * ha * ha + b.v[l] * hb * hb);
        // < 0 where both centres are within reach of the other box.
        let (gi, gj) = (dab - reach_i, dba - reach_j);
        gate[l] = if gi > gj { gi } else { gj };
    }
    let sum = hsum(&pen);
    if !want_hit || lt_mask(&gate, open) == 0 {
        return (sum, false);
    }
    // The separating-axis test (the same closed-set formulas as
    // `geometry::obb_overlap`, using |a_x · b_x| = |a_y · b_y| and
    // |a_x · b_y| = |a_y · b_x|, which hold exactly in floating point: the
    // products and sums are the same up to commutation and sign).
    // 1.0 on the lanes whose boxes overlap, else 0.0: reduced by one
    // comparison mask (a bool array costs a byte-packing shuffle chain).
    let mut hit = [0.0f32; LANES];
    for l in 0..LANES {
        let dx = b.x[l] - a.x[l];
        let dy = b.y[l] - a.y[l];
        let (ca, sa, cb, sb) = (a.c[l], a.s[l], b.c[l], b.s[l]);
        let pb1 = (dx * cb + dy * sb).abs();
        let pb2 = (-dx * sb + dy * cb).abs();
        let pa1 = (dx * ca + dy * sa).abs();
        let pa2 = (-dx * sa + dy * ca).abs();
        // |axis_a · axis_b| terms.
        let cc = (ca * cb + sa * sb).abs();
        let cs = (-ca * sb + sa * cb).abs();
        let s1 = pa1 <= hl_i + (hl_j * cc + hw_j * cs);
        let s2 = pa2 <= hw_i + (hl_j * cs + hw_j * cc);
        let s3 = pb1 <= hl_j + (hl_i * cc + hw_i * cs);
        let s4 = pb2 <= hw_j + (hl_i * cs + hw_i * cc);
        hit[l] = if s1 & s2 & s3 & s4 & (valid[l] > 0.0) {
            1.0
        } else {
            0.0
        };
    }
    (sum, lt_mask(&[0.0; LANES], &hit) != 0)
}

/// One node of a pair as the interaction kernel reads it: its samples,
/// their per-chunk bounds and (approximate mode) which samples are kept.
#[derive(Clone, Copy)]
pub struct PairSide<'a> {
    /// The node's samples.
    pub samples: NodeSamples<'a>,
    /// Their per-chunk bounds ([`NodeBounds::compute`]).
    pub bounds: &'a NodeBounds,
    /// Per sample 1.0 if kept, 0.0 if pruned; read only by
    /// [`interaction_matrix_kept`] (empty otherwise).
    pub keep: &'a [f32],
}

impl<'a> PairSide<'a> {
    /// A side whose samples are all kept.
    pub fn all(samples: NodeSamples<'a>, bounds: &'a NodeBounds) -> PairSide<'a> {
        PairSide {
            samples,
            bounds,
            keep: &[],
        }
    }
}

/// Fills `out` (K×K, row = sample of i) with E_ij and returns whether any
/// entry is non-zero (a zero edge is dropped). Exact: per chunk of
/// `LANES` steps, a sample a is skipped when its chord cannot reach j's
/// chunk AABB, and a pair (a, b) when the closest approach of their chords
/// (less both deviations) stays beyond `reach`; the rest is evaluated at
/// every step, eight steps at a time. K ≤ [`rp_proto::MAX_SAMPLES`] and
/// T ≤ [`rp_proto::MAX_WAYPOINTS`] (what the wire accepts).
pub fn interaction_matrix(
    i: &PairSide<'_>,
    j: &PairSide<'_>,
    g: &PairGeom,
    p: &ModelParams,
    scratch: &mut PairScratch,
    out: &mut [f32],
) -> bool {
    interaction_matrix_of::<false>(i, j, g, p, scratch, (out, &mut []))
}

/// [`interaction_matrix`] (or, with `kept`, [`interaction_matrix_kept`])
/// that also writes the contacts: `contacts[a * K + b]` is 1 where samples
/// a and b collide at some step (the pairs charged γ), else 0. The planning
/// energy of an ego edge adds its planning γ's excess at these contacts
/// without a second pass.
pub(crate) fn interaction_matrix_and_contacts(
    (i, j, g, p): (&PairSide<'_>, &PairSide<'_>, &PairGeom, &ModelParams),
    kept: bool,
    scratch: &mut PairScratch,
    (out, contacts): (&mut [f32], &mut [u8]),
) -> bool {
    if kept {
        interaction_matrix_of::<true>(i, j, g, p, scratch, (out, contacts))
    } else {
        interaction_matrix_of::<false>(i, j, g, p, scratch, (out, contacts))
    }
}

/// [`interaction_matrix`] over the kept samples only (approximate mode,
/// [`crate::LbpParams::prune_mass`]): each side's `keep[a]` is 1.0 for a
/// kept sample and 0.0 for a pruned one, whose row / column stays 0 (a
/// pruned sample has no mass, so its energies are never used).
pub fn interaction_matrix_kept(
    i: &PairSide<'_>,
    j: &PairSide<'_>,
    g: &PairGeom,
    p: &ModelParams,
    scratch: &mut PairScratch,
    out: &mut [f32],
) -> bool {
    interaction_matrix_of::<true>(i, j, g, p, scratch, (out, &mut []))
}

/// The kernel; `contacts` is empty or K×K (see
/// [`interaction_matrix_and_contacts`]).
#[inline(always)]
fn interaction_matrix_of<const KEPT: bool>(
    i: &PairSide<'_>,
    j: &PairSide<'_>,
    g: &PairGeom,
    p: &ModelParams,
    scratch: &mut PairScratch,
    (out, contacts): (&mut [f32], &mut [u8]),
) -> bool {
    let (ni, nj, bi, bj) = (&i.samples, &j.samples, i.bounds, j.bounds);
    let (keep_i, keep_j) = (i.keep, j.keep);
    let (k, t) = (ni.k, ni.t);
    debug_assert!(nj.k == k && nj.t == t);
    let ws_dt = p.model.w_s * p.model.dt;
    let (gamma, d_safe) = (p.model.gamma, p.model.d_safe);
    let mut any = false;
    let nc = num_chunks(t);
    let mut active = [false; rp_proto::MAX_WAYPOINTS.div_ceil(LANES)];
    let mut any_active = false;
    for (c, act) in active.iter_mut().enumerate().take(nc) {
        *act = aabb_gap(&bi.chunk_aabb[c], &bj.chunk_aabb[c]) < g.reach;
        any_active |= *act;
    }
    let with_contacts = !contacts.is_empty();
    if !any_active {
        out[..k * k].fill(0.0);
        if with_contacts {
            contacts[..k * k].fill(0);
        }
        return false;
    }
    // Per chunk: which of its lanes are real steps (the last chunk of a
    // horizon that is not a multiple of eight is padded).
    let mut valid = [[0.0f32; LANES]; rp_proto::MAX_WAYPOINTS.div_ceil(LANES)];
    for (c, v) in valid.iter_mut().enumerate().take(nc) {
        for (l, x) in v.iter_mut().enumerate() {
            *x = if c * LANES + l < t { 1.0 } else { 0.0 };
        }
    }
    // Per chunk: 0 on real steps, −∞ (never passed) on padding; and the
    // half diagonals, inflated against rounding (see `chunk_terms`).
    let mut open = [[f32::NEG_INFINITY; LANES]; rp_proto::MAX_WAYPOINTS.div_ceil(LANES)];
    for (o, v) in open.iter_mut().zip(&valid).take(nc) {
        for (x, &vl) in o.iter_mut().zip(v) {
            if vl > 0.0 {
                *x = 0.0;
            }
        }
    }
    let half_diag = |hl: f32, hw: f32| (hl * hl + hw * hw).sqrt() * 1.0001 + 1e-3;
    let reaches = (half_diag(g.hl_i, g.hw_i), half_diag(g.hl_j, g.hw_j));
    let reach = g.reach;
    // Candidate tests run over whole blocks of eight b: the padding past K
    // never passes (its chords start at infinity, see [`NodeBounds`]).
    let kp = k.next_multiple_of(LANES);
    // Per block of eight b, which passed the chord test.
    let masks = &mut scratch.masks[..kp / LANES];
    for a in 0..k {
        let row = &mut out[a * k..(a + 1) * k];
        row.fill(0.0);
        if KEPT && keep_i[a] == 0.0 {
            if with_contacts {
                contacts[a * k..(a + 1) * k].fill(0);
            }
            continue;
        }
        // Which b have collided with a so far.
        let mut hits_all = [0u8; rp_proto::MAX_SAMPLES];
        let hits = &mut hits_all[..k];
        // Some candidate of this row was evaluated.
        let mut touched = false;
        for c in (0..nc).filter(|&c| active[c]) {
            let (t0, t1) = (c * LANES, ((c + 1) * LANES).min(t));
            let span = (t1 - t0 - 1) as f32;
            let q = c * kp + a;
            let (xa, ya, uxa, uya, ea) = (bi.x0[q], bi.y0[q], bi.ux[q], bi.uy[q], bi.dev[q]);
            // a's chord box (plus deviation) against j's chunk AABB.
            let jb = &bj.chunk_aabb[c];
            let (xe, ye) = (xa + span * uxa, ya + span * uya);
            let abox = [
                xa.min(xe) - ea,
                xa.max(xe) + ea,
                ya.min(ye) - ea,
                ya.max(ye) + ea,
            ];
            if aabb_gap(&abox, jb) >= reach {
                continue;
            }
            // Closest approach of the two chords over the chunk, eight b at a
            // time: one comparison mask per block of eight b (the padding
            // past K never passes). A pass of its own keeps the chord
            // test's values in registers.
            let nb = kp / LANES;
            let chords = &bj.chords[c * nb..(c + 1) * nb];
            let mut any_pass = 0u32;
            for (blk, (mask, cb)) in masks.iter_mut().zip(chords).enumerate() {
                let (x0, y0, ux, uy, dev) = (&cb.x0, &cb.y0, &cb.ux, &cb.uy, &cb.dev);
                let mut d2 = [0.0f32; LANES];
                let mut r2 = [0.0f32; LANES];
                for l in 0..LANES {
                    let (dx, dy) = (xa - x0[l], ya - y0[l]);
                    let (vx, vy) = (span * (uxa - ux[l]), span * (uya - uy[l]));
                    let vv = vx * vx + vy * vy;
                    let tau = if vv > 0.0 {
                        (-(dx * vx + dy * vy) / vv).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let (qx, qy) = (dx + tau * vx, dy + tau * vy);
                    d2[l] = qx * qx + qy * qy;
                    let r = reach + ea + dev[l];
                    r2[l] = r * r;
                }
                if KEPT {
                    // A pruned b gets r² = 0, which d² never passes.
                    for (l, r) in r2.iter_mut().enumerate() {
                        if let Some(&kj) = keep_j.get(blk * LANES + l) {
                            *r *= kj;
                        }
                    }
                }
                let m = lt_mask(&d2, &r2);
                *mask = m as u8;
                any_pass |= m;
            }
            if any_pass == 0 {
                continue;
            }
            touched = true;
            // The b that passed, straight from the masks, in increasing b.
            let la = &bi.lanes[c * k + a];
            let lanes_j = &bj.lanes[c * k..(c + 1) * k];
            for (blk, &mask) in masks.iter().enumerate() {
                let mut m = mask as u32;
                while m != 0 {
                    let b = blk * LANES + m.trailing_zeros() as usize;
                    m &= m - 1;
                    // One bounds check for the row, the flags and the lanes
                    // (the candidates are below K).
                    if b >= k {
                        break;
                    }
                    let lb = &lanes_j[b];
                    // Collision is an indicator over time: counted at the
                    // first chunk with an overlap only.
                    let want_hit = hits[b] == 0;
                    let (pen, hit) = chunk_terms(
                        (la, lb),
                        (&valid[c], &open[c]),
                        reaches,
                        g,
                        d_safe,
                        want_hit,
                    );
                    hits[b] |= hit as u8;
                    // Branch-free: adding 0.0 leaves a non-negative entry as
                    // it is, so this is the sum of before.
                    row[b] = (row[b] + ws_dt * pen) + if hit { gamma } else { 0.0 };
                }
            }
        }
        if with_contacts {
            contacts[a * k..(a + 1) * k].copy_from_slice(hits);
        }
        // Entries only grow from 0, so the row has a positive entry when
        // its largest is > 0 (eight lanes at a time, padded with 0).
        if touched && !any {
            any = row_has_positive(row);
        }
    }
    any
}

/// True when some entry of `row` is > 0 (a comparison mask over blocks of
/// eight, the tail padded with 0).
#[inline(always)]
fn row_has_positive(row: &[f32]) -> bool {
    let blocks = row.chunks_exact(LANES);
    let mut tail = [0.0f32; LANES];
    tail[..blocks.remainder().len()].copy_from_slice(blocks.remainder());
    blocks
        .map(|blk| -> &[f32; LANES] { blk.try_into().unwrap() })
        .chain(std::iter::once(&tail))
        .any(|blk| lt_mask(&[0.0; LANES], blk) != 0)
}

/// Reference implementation of E_ij(a, b) straight from the definition
/// (every step, no culling); used by tests and the stage-0 scorer.
pub fn pair_energy(
    ni: &NodeSamples<'_>,
    a: usize,
    nj: &NodeSamples<'_>,
    b: usize,
    g: &PairGeom,
    p: &ModelParams,
) -> f32 {
    let (ki, kj, t) = (ni.k, nj.k, ni.t.min(nj.t));
    let mut collide = false;
    let mut pen = 0.0;
    for step in 0..t {
        let ia = step * ki + a;
        let ib = step * kj + b;
        pen += safety_term(
            StepPose::of(ni, ia),
            StepPose::of(nj, ib),
            g,
            p.model.d_safe,
        );
        if !collide {
            let oa = Obb {
                centre: Vec2::new(ni.x[ia], ni.y[ia]),
                c: ni.c[ia],
                s: ni.s[ia],
                hl: g.hl_i,
                hw: g.hw_i,
            };
            let ob = Obb {
                centre: Vec2::new(nj.x[ib], nj.y[ib]),
                c: nj.c[ib],
                s: nj.s[ib],
                hl: g.hl_j,
                hw: g.hw_j,
            };
            collide = obb_overlap(&oa, &ob);
        }
    }
    p.model.gamma * collide as u8 as f32 + p.model.w_s * p.model.dt * pen
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A route north to the origin, a quarter turn left (radius 6 m, centre
    /// (−6, 0)) and west; polyline with 1° steps on the arc.
    fn turning_route() -> MapContext {
        let mut m = MapContext::with_capacity(1);
        let mut pts = vec![Vec2::new(0.0, -20.0)];
        for i in 0..=90 {
            let a = (i as f32).to_radians();
            pts.push(Vec2::new(-6.0 + 6.0 * a.cos(), 6.0 * a.sin()));
        }
        pts.push(Vec2::new(-40.0, 6.0));
        let mut cum = vec![0.0];
        for w in pts.windows(2) {
            cum.push(cum.last().unwrap() + (w[1] - w[0]).length());
        }
        m.route_pts = pts;
        m.route_cum = cum;
        m.route_s0 = 10.0; // the ego at (0, −10)
        m
    }

    /// Distance of `p` from the route and the arc length there, by dense
    /// sampling of the route (independent of `map::project`).
    fn brute_projection(m: &MapContext, p: Vec2) -> (f32, f32) {
        let mut best = (f32::INFINITY, 0.0);
        for (w, c) in m.route_pts.windows(2).zip(&m.route_cum) {
            for i in 0..=200 {
                let u = i as f32 / 200.0;
                let q = w[0] + (w[1] - w[0]) * u;
                let d = (p - q).length();
                if d < best.0 {
                    best = (d, c + u * (w[1] - w[0]).length());
                }
            }
        }
        best
    }

    /// A point goal 70 m ahead of two samples 4 m apart (the route's lane
    /// and the neighbouring one): by distance alone they differ by
    /// √(70² + 4²) − 70 ≈ 0.11 m; with the route term the neighbour pays
    /// its 4 m from the route (`point_goal_route` = 1), and a sample 10 m
    /// off pays the cap [`LANE_OFFSET_CAP_M`].
    #[test]
    fn point_goal_with_a_route_prefers_the_route_lane() {
        let mut m = MapContext::with_capacity(1);
        m.route_pts = vec![Vec2::new(-20.0, 0.0), Vec2::new(200.0, 0.0)];
        m.route_cum = vec![0.0, 220.0];
        m.route_s0 = 20.0; // the ego at the origin
        m.goal_kind = rp_proto::goal_kind::POINT;
        m.goal_points = vec![Vec2::new(100.0, 0.0)];
        assert!(m.has_route());
        let (k, t) = (3, 30);
        let mut cols = vec![vec![0.0f32; k * t]; 8];
        for step in 0..t {
            for (a, y) in [0.0f32, 4.0, 10.0].into_iter().enumerate() {
                let i = step * k + a;
                cols[0][i] = (step + 1) as f32; // 10 m/s east, ends at x = 30
                cols[1][i] = y;
                cols[2][i] = 1.0;
                cols[4][i] = 10.0;
            }
        }
        let ns = NodeSamples::from_columns(&cols, k, t);
        let mut g = [0.0f32; 3];
        m.point_goal_route = 0.0;
        goal_energy(&ns, &m, f32::INFINITY, &mut g);
        let near = (70.0f32 * 70.0 + 16.0).sqrt();
        assert!(
            (g[0] - 70.0).abs() < 1e-3 && (g[1] - near).abs() < 1e-3,
            "{g:?}"
        );
        m.point_goal_route = 1.0;
        goal_energy(&ns, &m, f32::INFINITY, &mut g);
        assert!((g[0] - 70.0).abs() < 1e-3, "{g:?}");
        assert!((g[1] - (near + 4.0)).abs() < 1e-3, "{g:?}");
        let far = (70.0f32 * 70.0 + 100.0).sqrt();
        assert!((g[2] - (far + LANE_OFFSET_CAP_M)).abs() < 1e-3, "{g:?}");
    }

    /// A path that runs straight north through the junction instead of
    /// turning earns the route's arc length only while it is within
    /// [`ROUTE_CORRIDOR_M`] of the route; the lateral term counts every
    /// waypoint. Checked against a brute-force projection.
    #[test]
    fn route_progress_stops_where_a_path_leaves_the_route() {
        let m = turning_route();
        let t = 30;
        // One sample: (0, −10) north at 10 m/s, ending at (0, 20).
        let mut cols = vec![vec![0.0f32; t]; 8];
        for step in 0..t {
            cols[1][step] = -10.0 + (step + 1) as f32;
            cols[3][step] = 1.0;
            cols[4][step] = 10.0;
            cols[5][step] = std::f32::consts::FRAC_PI_2;
        }
        let ns = NodeSamples::from_columns(&cols, 1, t);
        let got = route_goal(&ns, 0, &m, f32::INFINITY);
        let mut progress = 0.0f32;
        let mut lateral = 0.0;
        for step in 0..t {
            let (d, s) = brute_projection(&m, Vec2::new(0.0, cols[1][step]));
            if d <= ROUTE_CORRIDOR_M {
                progress = progress.max(s - m.route_s0);
            }
            lateral += d;
        }
        let cap = m.route_cum.last().unwrap() - m.route_s0;
        let want = cap - progress + lateral / t as f32;
        assert!((got - want).abs() < 0.05, "{got} vs {want}");
        // It leaves the corridor at y ≈ 5.3 (√(36 + y²) = 8): its last
        // waypoint inside, y = 5, is 6·atan(5/6) ≈ 4.2 m into the turn; the
        // end (0, 20) would project 6·atan(20/6) ≈ 7.7 m into it.
        let inside = 10.0 + 6.0 * (5.0f32 / 6.0).atan();
        assert!((progress - inside).abs() < 0.05, "{progress} vs {inside}");
    }

    /// Out of lane against a lane that stops at x = 20 (as a scene's lane
    /// window is clipped): three samples along y = 0, 3 and 12 m from
    /// x = 0 at 10 m/s, probed at x = 11, 21 and 30. Past the lane's end
    /// nothing is charged (the straight continuation is the nearest lane
    /// of their way); on the known part the excess beyond the edge,
    /// the distance capped at [`LANE_OFFSET_CAP_M`]. Expected values from
    /// the definition by hand.
    #[test]
    fn out_of_lane_ignores_what_lies_past_a_lane_end_and_saturates() {
        let mut m = MapContext::with_capacity(1);
        m.lane_points = vec![
            Vec2::new(-50.0, 0.0),
            Vec2::new(0.0, 0.0),
            Vec2::new(20.0, 0.0),
        ];
        m.lanes = vec![crate::map::LaneInfo {
            start: 0,
            end: 3,
            limit: 15.0,
            half_width: 1.75,
            ..Default::default()
        }];
        let (k, t) = (3, 30);
        let ys = [0.0f32, 3.0, 12.0];
        let mut cols = vec![vec![0.0f32; k * t]; 8];
        for step in 0..t {
            for (a, &y) in ys.iter().enumerate() {
                let i = step * k + a;
                cols[0][i] = (step + 1) as f32;
                cols[1][i] = y;
                cols[2][i] = 1.0;
                cols[4][i] = 10.0;
            }
        }
        let ns = NodeSamples::from_columns(&cols, k, t);
        let init = AgentInit {
            speed: 10.0,
            length: 4.5,
            width: 1.9,
            ..Default::default()
        };
        let w = crate::params::Weights::default().vehicle;
        let p = ModelParams::default();
        let mut scratch = MapScratch::default();
        let mut got = [0.0f32; 3];
        unary_node_features(
            &UnaryInputs {
                samples: ns,
                init: &init,
                weights: &w,
                map: &m,
                params: &p,
                role: NodeRole::Actor { stop: None },
            },
            &mut scratch,
            |a, f| got[a] = f.out_of_lane,
        );
        assert_eq!(lane_probes(t), [10, 20, 29]);
        let edge = 1.75 - 0.95 + LANE_EDGE_SLACK_M;
        let want = [
            0.0,
            (3.0 - edge) * (3.0 - edge) / 3.0,
            (LANE_OFFSET_CAP_M - edge) * (LANE_OFFSET_CAP_M - edge) / 3.0,
        ];
        for a in 0..3 {
            assert!(
                (got[a] - want[a]).abs() < 1e-4,
                "sample {a}: {got:?} vs {want:?}"
            );
        }
    }

    /// The ego's boundary clearance is measured on its box: a lane-end line
    /// 3 cm ahead of the front and a kerb end 0.11 m off the front corner
    /// are seen, though the centre is 2.43 m from the line (1.48 m less
    /// the half width, clear of the 0.4 m clearance); a front 3 cm over
    /// the line is off the road. Actors keep the centre's measure.
    #[test]
    fn ego_boundary_clearance_sees_the_box_corners() {
        let (k, t) = (3, 10);
        // Sample 0 stands with its front at x = 32.4, sample 1 at 32.46,
        // sample 2 far back (front at 22.4).
        let xs = [30.0f32, 30.06, 20.0];
        let mut cols = vec![vec![0.0f32; k * t]; 8];
        for step in 0..t {
            for (a, &x) in xs.iter().enumerate() {
                let i = step * k + a;
                cols[0][i] = x;
                cols[2][i] = 1.0;
            }
        }
        let ns = NodeSamples::from_columns(&cols, k, t);
        let init = AgentInit {
            x: 25.0,
            length: 4.8,
            width: 1.9,
            ..Default::default()
        };
        let mut w = crate::params::Weights::default().ego;
        w.offroad = 1.0;
        w.boundary = 2.0;
        w.boundary_clearance = 0.4;
        let p = ModelParams::default();
        let mut scratch = MapScratch::default();
        let run = |m: &MapContext, ego: bool, scratch: &mut MapScratch| {
            let mut got = [(0.0f32, 0.0f32); 3];
            let role = if ego {
                NodeRole::Ego { prev_at: &[] }
            } else {
                NodeRole::Actor { stop: None }
            };
            unary_node_features(
                &UnaryInputs {
                    samples: ns,
                    init: &init,
                    weights: &w,
                    map: m,
                    params: &p,
                    role,
                },
                scratch,
                |a, f| got[a] = (f.boundary, f.offroad),
            );
            got
        };
        // A lane-end line across the lane at x = 32.43.
        let mut line = MapContext::with_capacity(1);
        line.boundary_segs = vec![(Vec2::new(32.43, -2.0), Vec2::new(32.43, 2.0))];
        let ego = run(&line, true, &mut scratch);
        let v = 0.4f32 - 0.03;
        assert!(
            (ego[0].0 - v * v).abs() < 1e-4 && ego[0].1 == 0.0,
            "{ego:?}"
        );
        assert!(
            (ego[1].0 - 0.16).abs() < 1e-5 && ego[1].1 == 1.0,
            "over the line: off road, all the clearance violated"
        );
        assert_eq!(ego[2], (0.0, 0.0));
        let actor = run(&line, false, &mut scratch);
        assert_eq!(actor[0], (0.0, 0.0), "the centre's measure misses it");
        assert_eq!(actor[1].1, 1.0);
        // A kerb ending 0.1 m ahead of and 0.05 m beside sample 0's front
        // left corner (32.4, 0.95).
        let mut kerb = MapContext::with_capacity(1);
        kerb.boundary_segs = vec![(Vec2::new(32.5, 1.0), Vec2::new(35.0, 3.0))];
        let ego = run(&kerb, true, &mut scratch);
        let v = 0.4f32 - 0.0125f32.sqrt();
        assert!(
            (ego[0].0 - v * v).abs() < 1e-4 && ego[0].1 == 0.0,
            "{ego:?}"
        );
        assert_eq!(run(&kerb, false, &mut scratch)[0].0, 0.0);
        // The ego's unary pass flags the sample over the line.
        let mut u = [0.0f32; 3];
        let mut off = [false; 3];
        unary_node(
            &UnaryInputs {
                samples: ns,
                init: &init,
                weights: &w,
                map: &line,
                params: &p,
                role: NodeRole::Ego { prev_at: &[] },
            },
            &mut scratch,
            &mut u,
            Some(&mut off),
        );
        assert_eq!(off, [false, true, false]);
        assert!(u[1] - u[0] > 0.99 * p.model.gamma, "{u:?}");
    }
}
