//! The ego's reference paths and the polyline walks on them: arc-length
//! cursors, signed projections, curvature and segment crossings.

use crate::map::MapContext;
use glam::Vec2;

use crate::params::RuleParams;

/// The ego's reference paths: path 0 is the route's centreline (the
/// route's lanes joined, arc length 0 at the ego) when there is a route,
/// else its lane path; path 1 its second lane path; a straight line along
/// its heading when it has neither.
#[derive(Debug)]
pub(super) struct PathRefs {
    straight: ([Vec2; 2], [f32; 2], [f32; 2]),
    route_pts: Vec<Vec2>,
    route_cum: Vec<f32>,
    route_lim: Vec<f32>,
    pub(super) use_route: bool,
    /// Per path: the ego's signed lateral offset from it (left positive)
    /// and the time over which it fades, s.
    pub(super) e0: [f32; 2],
    pub(super) settle: [f32; 2],
}

impl PathRefs {
    pub(super) fn new() -> PathRefs {
        let n = rp_proto::MAX_ROUTE_LANES * rp_proto::MAX_LANE_POINTS;
        PathRefs {
            straight: (
                [Vec2::ZERO, Vec2::new(2000.0, 0.0)],
                [0.0, 2000.0],
                [f32::INFINITY; 2],
            ),
            route_pts: Vec::with_capacity(n),
            route_cum: Vec::with_capacity(n),
            route_lim: Vec::with_capacity(n),
            use_route: false,
            e0: [0.0; 2],
            settle: [1.0; 2],
        }
    }

    fn lane_path(map: &MapContext, b: usize) -> Option<(&[Vec2], &[f32], &[f32])> {
        let r = map.paths.first()?[b];
        if r.is_empty() || r.end > map.path_pt_limit.len() {
            return None;
        }
        let (p, c) = map.path(r);
        Some((p, c, &map.path_pt_limit[r.start..r.end]))
    }

    pub(super) fn build(&mut self, map: &MapContext, rp: &RuleParams) {
        self.route_pts.clear();
        self.route_cum.clear();
        self.route_lim.clear();
        self.use_route = map.has_route();
        if self.use_route {
            self.route_pts.extend_from_slice(&map.route_pts);
            self.route_cum
                .extend(map.route_cum.iter().map(|c| c - map.route_s0));
            self.route_lim.extend_from_slice(&map.route_limit);
            self.e0[0] = project_signed(
                &self.route_pts,
                &self.route_cum,
                Vec2::ZERO,
                f32::NEG_INFINITY,
                f32::INFINITY,
            )
            .map_or(0.0, |(_, d, _)| d);
            self.settle[0] = rp.settle_s;
        } else {
            let on = Self::lane_path(map, 0).is_some();
            self.e0[0] = if on { map.path_offset[0][0] } else { 0.0 };
            self.settle[0] = rp.settle_s;
        }
        let on1 = Self::lane_path(map, 1).is_some();
        self.e0[1] = if on1 { map.path_offset[0][1] } else { 0.0 };
        self.settle[1] = if on1 {
            map.path_merge_s[0][1]
        } else {
            rp.settle_s
        };
        for s in &mut self.settle {
            *s = s.max(0.1);
        }
    }

    /// Points, arc lengths (0 at the ego) and speed limits of path `b`.
    pub(super) fn get<'m>(
        &'m self,
        map: &'m MapContext,
        b: usize,
    ) -> (&'m [Vec2], &'m [f32], &'m [f32]) {
        if b == 0 && self.use_route {
            return (&self.route_pts, &self.route_cum, &self.route_lim);
        }
        Self::lane_path(map, b).unwrap_or((&self.straight.0, &self.straight.1, &self.straight.2))
    }
}

/// Index of the path segment holding arc length `s` (clamped).
pub(super) fn seg_at(cum: &[f32], s: f32) -> usize {
    let n = cum.len();
    if n < 2 {
        return 0;
    }
    let (mut lo, mut hi) = (0usize, n - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if cum[mid] <= s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Segment index holding arc length `s`, walking from `from` (arc
/// lengths visited in order need no search).
#[inline]
pub(super) fn seg_from(cum: &[f32], s: f32, from: usize) -> usize {
    let n = cum.len();
    if n < 2 {
        return 0;
    }
    let mut i = from.min(n - 2);
    while i + 2 < n && cum[i + 1] <= s {
        i += 1;
    }
    while i > 0 && cum[i] > s {
        i -= 1;
    }
    i
}

/// [`point_at`] through a forward cursor (`seg` is advanced).
#[inline]
pub(super) fn point_at_cursor(pts: &[Vec2], cum: &[f32], s: f32, seg: &mut usize) -> (Vec2, Vec2) {
    *seg = seg_from(cum, s, *seg);
    let lo = *seg;
    let (a, b) = (pts[lo], pts[lo + 1]);
    let len = (cum[lo + 1] - cum[lo]).max(1e-6);
    let dir = (b - a) / len;
    (a + dir * (s - cum[lo]), dir)
}

/// Projection of `p` on the polyline within arc lengths `[lo, hi]`:
/// (arc length, signed offset left positive, unit direction).
pub(super) fn project_signed(
    pts: &[Vec2],
    cum: &[f32],
    p: Vec2,
    lo: f32,
    hi: f32,
) -> Option<(f32, f32, Vec2)> {
    let n = pts.len();
    if n < 2 {
        return None;
    }
    let start = if lo.is_finite() { seg_at(cum, lo) } else { 0 };
    let mut best: Option<(f32, f32, Vec2, f32)> = None;
    for i in start..n - 1 {
        if cum[i] > hi {
            break;
        }
        let (a, b) = (pts[i], pts[i + 1]);
        let ab = b - a;
        let l2 = ab.length_squared();
        if l2 < 1e-12 {
            continue;
        }
        let u = ((p - a).dot(ab) / l2).clamp(0.0, 1.0);
        let q = a + ab * u;
        let d2 = (p - q).length_squared();
        if best.is_none_or(|x| d2 < x.3) {
            let dir = ab / l2.sqrt();
            let side = dir.x * (p - a).y - dir.y * (p - a).x;
            let d = d2.sqrt().copysign(side);
            best = Some((cum[i] + u * (cum[i + 1] - cum[i]), d, dir, d2));
        }
    }
    best.map(|(s, d, dir, _)| (s, d, dir))
}

#[inline]
pub(super) fn smoothstep(u: f32) -> f32 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Half the length over which the curve speed's curvature is averaged, m
/// (about a car length and a half: a polyline's corner is not a curve).
const CURVE_HALF_WINDOW_M: f32 = 6.0;

/// Curvature of a path around arc length `s`: the heading change between
/// [`CURVE_HALF_WINDOW_M`] before and after, over the window (1/m,
/// unsigned).
pub(super) fn path_curvature(pts: &[Vec2], cum: &[f32], s: f32) -> f32 {
    if pts.len() < 2 {
        return 0.0;
    }
    let (_, d0) = crate::map::point_at(pts, cum, s - CURVE_HALF_WINDOW_M);
    let (_, d1) = crate::map::point_at(pts, cum, s + CURVE_HALF_WINDOW_M);
    d0.perp_dot(d1).atan2(d0.dot(d1)).abs() / (2.0 * CURVE_HALF_WINDOW_M)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signed_projection_is_left_positive_and_windowed() {
        let pts = [
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.0),
            Vec2::new(20.0, 0.0),
        ];
        let cum = [0.0, 10.0, 20.0];
        let (s, d, _) = project_signed(&pts, &cum, Vec2::new(12.0, 2.0), 5.0, 15.0).unwrap();
        assert!((s - 12.0).abs() < 1e-5 && (d - 2.0).abs() < 1e-5);
        let (_, d, _) =
            project_signed(&pts, &cum, Vec2::new(3.0, -1.5), f32::NEG_INFINITY, 30.0).unwrap();
        assert!((d + 1.5).abs() < 1e-5);
    }
}
