//! Oriented boxes and distances: the fast scalar forms used in the inner
//! loops, checked against parry2d in the tests.

use glam::Vec2;

/// An oriented box: centre, unit heading (cos, sin), half extents.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obb {
    /// Centre.
    pub centre: Vec2,
    /// cos(heading).
    pub c: f32,
    /// sin(heading).
    pub s: f32,
    /// Half length (along heading).
    pub hl: f32,
    /// Half width.
    pub hw: f32,
}

impl Obb {
    /// A box from centre, heading and full extents.
    pub fn new(x: f32, y: f32, heading: f32, length: f32, width: f32) -> Obb {
        let (s, c) = heading.sin_cos();
        Obb {
            centre: Vec2::new(x, y),
            c,
            s,
            hl: 0.5 * length,
            hw: 0.5 * width,
        }
    }

    /// Half diagonal: radius of the enclosing circle.
    pub fn radius(&self) -> f32 {
        (self.hl * self.hl + self.hw * self.hw).sqrt()
    }
}

/// Distance from a point to a closed oriented box (0 inside).
/// Branch-free (the innermost pair kernel calls it per step).
#[inline(always)]
pub fn point_box_distance(p: Vec2, b: &Obb) -> f32 {
    let dx = p.x - b.centre.x;
    let dy = p.y - b.centre.y;
    let lx = (dx * b.c + dy * b.s).abs() - b.hl;
    let ly = (-dx * b.s + dy * b.c).abs() - b.hw;
    let ox = lx.max(0.0);
    let oy = ly.max(0.0);
    (ox * ox + oy * oy).sqrt()
}

/// Where segments a–b and c–d cross (closed: touching counts): the
/// fractions along a–b and along c–d; None when they are parallel or
/// miss each other.
pub fn segment_intersection(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> Option<(f32, f32)> {
    let r = b - a;
    let s = d - c;
    let den = r.x * s.y - r.y * s.x;
    if den.abs() < 1e-9 {
        return None;
    }
    let ac = c - a;
    let u = (ac.x * s.y - ac.y * s.x) / den;
    let w = (ac.x * r.y - ac.y * r.x) / den;
    ((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&w)).then_some((u, w))
}

/// True when two oriented boxes intersect (closed sets: touching counts).
/// Separating-axis test on the four face normals.
#[inline]
pub fn obb_overlap(a: &Obb, b: &Obb) -> bool {
    let d = b.centre - a.centre;
    // Axes of a.
    let (ax, ay) = (Vec2::new(a.c, a.s), Vec2::new(-a.s, a.c));
    let (bx, by) = (Vec2::new(b.c, b.s), Vec2::new(-b.s, b.c));
    let proj_b = |axis: Vec2| b.hl * bx.dot(axis).abs() + b.hw * by.dot(axis).abs();
    let proj_a = |axis: Vec2| a.hl * ax.dot(axis).abs() + a.hw * ay.dot(axis).abs();
    d.dot(ax).abs() <= a.hl + proj_b(ax)
        && d.dot(ay).abs() <= a.hw + proj_b(ay)
        && d.dot(bx).abs() <= b.hl + proj_a(bx)
        && d.dot(by).abs() <= b.hw + proj_a(by)
}

/// Squared distance from a point to a segment (no square root, for
/// taking minima over many segments).
#[inline]
pub fn point_segment_distance_sq(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length_squared()
}

/// Distance from a point to a polyline (∞ for an empty one; the point
/// distance for a single vertex).
pub fn point_polyline_distance(p: Vec2, pts: &[Vec2]) -> f32 {
    match pts.len() {
        0 => f32::INFINITY,
        1 => (p - pts[0]).length(),
        _ => pts
            .windows(2)
            .map(|w| point_segment_distance_sq(p, w[0], w[1]))
            .fold(f32::INFINITY, f32::min)
            .sqrt(),
    }
}

/// Rigid 2-D transform into a local frame (origin, heading) and back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Origin of the local frame in world coordinates.
    pub origin: Vec2,
    /// Heading of the local x axis in the world.
    pub heading: f32,
    c: f32,
    s: f32,
}

impl Frame {
    /// The frame at `origin` rotated by `heading`.
    pub fn new(origin: Vec2, heading: f32) -> Frame {
        let (s, c) = heading.sin_cos();
        Frame {
            origin,
            heading,
            c,
            s,
        }
    }

    /// World → local.
    #[inline]
    pub fn to_local(self, p: Vec2) -> Vec2 {
        let d = p - self.origin;
        Vec2::new(d.x * self.c + d.y * self.s, -d.x * self.s + d.y * self.c)
    }

    /// Local → world.
    #[inline]
    pub fn to_world(self, p: Vec2) -> Vec2 {
        Vec2::new(p.x * self.c - p.y * self.s, p.x * self.s + p.y * self.c) + self.origin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_intersection_finds_crossings_only() {
        let f = |a: [f32; 2], b: [f32; 2], c: [f32; 2], d: [f32; 2]| {
            segment_intersection(Vec2::from(a), Vec2::from(b), Vec2::from(c), Vec2::from(d))
        };
        let (u, w) = f([0.0, 0.0], [10.0, 0.0], [4.0, -1.0], [4.0, 1.0]).unwrap();
        assert!((u - 0.4).abs() < 1e-6 && (w - 0.5).abs() < 1e-6);
        assert!(f([0.0, 0.0], [10.0, 0.0], [11.0, -1.0], [11.0, 1.0]).is_none());
        assert!(f([0.0, 0.0], [10.0, 0.0], [0.0, 1.0], [10.0, 1.0]).is_none());
    }
    use parry2d::math::{Pose, Vector};
    use parry2d::query;
    use parry2d::shape::Cuboid;

    fn parry_pose(b: &Obb) -> Pose {
        Pose::new(Vector::new(b.centre.x, b.centre.y), b.s.atan2(b.c))
    }

    fn lcg(state: &mut u64) -> f32 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 40) as f32) / (1u64 << 24) as f32
    }

    fn random_box(st: &mut u64) -> Obb {
        Obb::new(
            lcg(st) * 20.0 - 10.0,
            lcg(st) * 20.0 - 10.0,
            lcg(st) * 7.0 - 3.5,
            0.5 + lcg(st) * 8.0,
            0.5 + lcg(st) * 3.0,
        )
    }

    #[test]
    fn overlap_agrees_with_parry() {
        let mut st = 42u64;
        let mut hits = 0;
        for _ in 0..20000 {
            let a = random_box(&mut st);
            let b = random_box(&mut st);
            let ca = Cuboid::new(Vector::new(a.hl, a.hw));
            let cb = Cuboid::new(Vector::new(b.hl, b.hw));
            let want = query::intersection_test(&parry_pose(&a), &ca, &parry_pose(&b), &cb)
                .unwrap()
                .intersecting;
            let got = obb_overlap(&a, &b);
            // Ignore near-touching cases where float rounding decides.
            let dist = query::distance(&parry_pose(&a), &ca, &parry_pose(&b), &cb)
                .unwrap()
                .distance;
            if dist > 1e-3 || want && dist == 0.0 {
                assert_eq!(got, want, "{a:?} {b:?} dist={dist}");
            }
            hits += want as usize;
        }
        assert!(
            hits > 1000 && hits < 19000,
            "test must cover both outcomes: {hits}"
        );
    }

    #[test]
    fn point_distance_agrees_with_parry() {
        let mut st = 7u64;
        for _ in 0..20000 {
            let b = random_box(&mut st);
            let p = Vec2::new(lcg(&mut st) * 30.0 - 15.0, lcg(&mut st) * 30.0 - 15.0);
            let cb = Cuboid::new(Vector::new(b.hl, b.hw));
            let proj = query::PointQuery::distance_to_point(
                &cb,
                &parry_pose(&b),
                Vector::new(p.x, p.y),
                true,
            );
            let got = point_box_distance(p, &b);
            assert!(
                (got - proj).abs() < 1e-3,
                "{p:?} {b:?} got {got} parry {proj}"
            );
        }
    }

    #[test]
    fn hand_made_overlaps() {
        let a = Obb::new(0.0, 0.0, 0.0, 4.0, 2.0);
        assert!(obb_overlap(&a, &Obb::new(3.9, 0.0, 0.0, 4.0, 2.0)));
        assert!(!obb_overlap(&a, &Obb::new(4.1, 0.0, 0.0, 4.0, 2.0)));
        // Rotated 45°: corner reach is sqrt(2)·1 = 1.414 beyond its centre.
        let r = Obb::new(3.5, 0.0, std::f32::consts::FRAC_PI_4, 2.0, 2.0);
        assert!(!obb_overlap(&a, &r));
        let r = Obb::new(3.3, 0.0, std::f32::consts::FRAC_PI_4, 2.0, 2.0);
        assert!(obb_overlap(&a, &r));
        assert!(obb_overlap(&a, &Obb::new(2.9, 0.0, 0.0, 2.0, 2.0)));
        assert!(!obb_overlap(&a, &Obb::new(3.1, 0.0, 0.0, 2.0, 2.0)));
    }

    #[test]
    fn frame_round_trip() {
        let f = Frame::new(Vec2::new(100.0, -50.0), 1.2);
        let p = Vec2::new(3.0, 4.0);
        let q = f.to_world(f.to_local(p));
        assert!((p - q).length() < 1e-4);
        assert!(f.to_local(f.origin).length() < 1e-6);
    }

    #[test]
    fn polyline_distance() {
        let pts = [
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 10.0),
        ];
        assert!((point_polyline_distance(Vec2::new(5.0, 2.0), &pts) - 2.0).abs() < 1e-6);
        assert!((point_polyline_distance(Vec2::new(12.0, 5.0), &pts) - 2.0).abs() < 1e-6);
        assert!((point_polyline_distance(Vec2::new(-3.0, 4.0), &pts) - 5.0).abs() < 1e-6);
    }
}
