//! The map near the ego: the boundary and lane segments within reach of the
//! rollouts, where a boundary or the safety envelope's stop first crosses
//! each path, and per chunk of steps the segments and forecasts whose boxes
//! meet a proposal's (the culling the scoring's checks run on).

use super::{RulePlanner, CHUNK};
use crate::geometry::segment_intersection;
use crate::map::{LaneSeg, MapContext};
use crate::params::{ModelParams, RuleParams};
use crate::safety::SafetyContext;
use crate::sampler::NodeSamples;
use crate::sampler::{self, AgentInit};
use glam::Vec2;

impl RulePlanner {
    pub(super) fn gather_map(
        &mut self,
        ego: &AgentInit,
        map: &MapContext,
        p: &ModelParams,
        tr: usize,
        safety: &SafetyContext,
    ) {
        let horizon = p.model.dt * tr as f32;
        let reach = ego.speed.max(0.0) * horizon
            + 0.5 * sampler::MAX_SAMPLE_ACCEL * horizon * horizon
            + ego.radius()
            + 10.0;
        self.segs.clear();
        self.seg_box.clear();
        for &(a, b) in &map.boundary_segs {
            if crate::geometry::point_segment_distance_sq(Vec2::ZERO, a, b) <= reach * reach {
                self.segs.push((a, b));
                self.seg_box
                    .push([a.x.min(b.x), a.y.min(b.y), a.x.max(b.x), a.y.max(b.y)]);
            }
        }
        self.lane_segs.clear();
        self.lane_box.clear();
        for (li, l) in map.lanes.iter().enumerate() {
            for w in map.lane(li).windows(2) {
                if crate::geometry::point_segment_distance_sq(Vec2::ZERO, w[0], w[1])
                    <= reach * reach
                {
                    self.lane_segs.push(LaneSeg {
                        a: w[0],
                        b: w[1],
                        half_width: l.half_width,
                        limit: l.limit,
                        ..LaneSeg::default()
                    });
                    let r = l.half_width + 0.5;
                    self.lane_box.push([
                        w[0].x.min(w[1].x) - r,
                        w[0].y.min(w[1].y) - r,
                        w[0].x.max(w[1].x) + r,
                        w[0].y.max(w[1].y) + r,
                    ]);
                }
            }
        }
        // Where a boundary first crosses each path ahead of the ego.
        for b in 0..2 {
            self.stop_s[b] = f32::INFINITY;
            if b >= self.n_paths {
                continue;
            }
            let (pts, cum, _) = self.refs.get(map, b);
            for i in 0..pts.len().saturating_sub(1) {
                if cum[i + 1] < 0.0 {
                    continue;
                }
                if cum[i] > reach {
                    break;
                }
                let (a, c) = (pts[i], pts[i + 1]);
                for &(q1, q2) in &self.segs {
                    if let Some((u, _)) = segment_intersection(a, c, q1, q2) {
                        let s = cum[i] + u * (cum[i + 1] - cum[i]);
                        if s > 0.0 {
                            self.stop_s[b] = self.stop_s[b].min(s);
                        }
                    }
                }
            }
        }
        // Where the safety envelope stops the ego on its route: a stop
        // line, or a zone it must give way in (the route is path 0, its
        // arc length 0 at the ego).
        if self.refs.use_route {
            let line = safety.stop_before() - map.route_s0;
            if line.is_finite() {
                self.stop_s[0] = self.stop_s[0].min(line.max(0.0) + 0.5 * ego.length);
            }
        }
    }

    /// Per chunk of steps: the near forecasts, boundary segments and lane
    /// segments whose boxes meet the box of every proposal's ego discs
    /// (radius `r_e`) and TTC continuations in it.
    pub(super) fn gather_chunk_unions(&mut self, rp: &RuleParams, r_e: f32, tr: usize) {
        let k = self.kinds.len();
        let nch = tr.div_ceil(CHUNK);
        let props = self.props.node(0);
        self.union_segs.clear();
        self.union_lanes.clear();
        self.union_fc.clear();
        for c in 0..nch {
            let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(tr));
            let mut eb = EMPTY_BOX;
            for st in lo..hi {
                for a in 0..k {
                    grow_by_step(&mut eb, &props, st * k + a, r_e, rp.ttc_s);
                }
            }
            self.union_fc_off[c] = self.union_fc.len();
            for ni in 0..self.near.len() {
                if aabb_overlap(&eb, &self.fc_box[ni * nch + c]) {
                    self.union_fc.push(ni);
                }
            }
            self.union_seg_off[c] = self.union_segs.len();
            for (si, sb) in self.seg_box.iter().enumerate() {
                if aabb_overlap(&eb, sb) {
                    self.union_segs.push(si);
                }
            }
            self.union_lane_off[c] = self.union_lanes.len();
            for (li, lb) in self.lane_box.iter().enumerate() {
                if aabb_overlap(&eb, lb) {
                    self.union_lanes.push(li);
                }
            }
        }
        self.union_seg_off[nch] = self.union_segs.len();
        self.union_fc_off[nch] = self.union_fc.len();
        self.union_lane_off[nch] = self.union_lanes.len();
    }
}

#[inline]
/// Whether two boxes [min x, min y, max x, max y] meet.
pub(super) fn aabb_overlap(a: &[f32; 4], b: &[f32; 4]) -> bool {
    a[0] <= b[2] && b[0] <= a[2] && a[1] <= b[3] && b[1] <= a[3]
}

/// A box that contains nothing (grows from the first point).
pub(super) const EMPTY_BOX: [f32; 4] = [
    f32::INFINITY,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::NEG_INFINITY,
];

#[inline]
/// Grows box `b` to hold the disc of radius `r` around `p`.
pub(super) fn grow(b: &mut [f32; 4], p: Vec2, r: f32) {
    b[0] = b[0].min(p.x - r);
    b[1] = b[1].min(p.y - r);
    b[2] = b[2].max(p.x + r);
    b[3] = b[3].max(p.y + r);
}

/// The ego's box in the collision and TTC checks: half length and half
/// width inflated by [`RuleParams::collision_margin_m`], and the radius of
/// its bounding disc.
#[derive(Debug, Clone, Copy)]
pub(super) struct EgoBox {
    pub(super) hl: f32,
    pub(super) hw: f32,
    pub(super) r: f32,
}

impl EgoBox {
    pub(super) fn of(ego: &AgentInit, rp: &RuleParams) -> EgoBox {
        let (hl, hw) = (
            0.5 * ego.length + rp.collision_margin_m,
            0.5 * ego.width + rp.collision_margin_m,
        );
        EgoBox {
            hl,
            hw,
            r: (hl * hl + hw * hw).sqrt(),
        }
    }
}

/// Grows `eb` by the ego's disc at rollout entry `i` and at its
/// constant-velocity continuation over the TTC threshold.
#[inline]
pub(super) fn grow_by_step(
    eb: &mut [f32; 4],
    props: &NodeSamples<'_>,
    i: usize,
    r_e: f32,
    ttc_s: f32,
) {
    let q = Vec2::new(props.x[i], props.y[i]);
    grow(eb, q, r_e);
    let f = Vec2::new(props.c[i], props.s[i]) * (props.v[i] * ttc_s);
    grow(eb, q + f, r_e);
}
