//! Features of the interaction energy per sample pair, split so that a
//! learned model can say *who reacts to whom* (DESIGN §6): the collision
//! and safety terms by which of the two is behind the other in the other's
//! frame, how early the first contact is, and the closing speed at it.
//!
//! `E_ij(a, b) = γ·collision + w_s·safety + Σ_f w_f·f(a, b)` with the `f`
//! of [`PairFeatures`] and the weights of [`InteractionWeights`]. Every
//! extra feature is 0 where both the collision and the safety term are 0,
//! so culled and dropped edges stay exact; with all its weights 0 (the
//! default) the engine never calls this module and E_ij is the symmetric
//! energy of [`crate::energy`] bit for bit.
//!
//! On an edge (i, j) the *first* agent is i (the ego on ego edges). On
//! actor–actor edges the order is only the nodes' order, so there the
//! behind/ahead features count with the mean of their two weights (the
//! energy does not depend on which actor is listed first).

use crate::energy::{safety_term, PairGeom, StepPose};
use crate::geometry::obb_overlap;
use crate::params::InteractionWeights;
use crate::sampler::NodeSamples;
use glam::Vec2;

/// Features of one sample pair (a of i, b of j).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairFeatures {
    /// 1 if the boxes overlap at some step.
    pub collision: f32,
    /// `dt · Σ_t [v_i·h(d(c_i, box_j)) + v_j·h(d(c_j, box_i))]`, the term
    /// that `w_s` multiplies.
    pub safety: f32,
    /// Collision with i behind j at the first contact.
    pub collision_behind: f32,
    /// Collision with j behind i at the first contact.
    pub collision_ahead: f32,
    /// The safety term over the steps where i is behind j.
    pub safety_behind: f32,
    /// The safety term over the steps where j is behind i.
    pub safety_ahead: f32,
    /// Collision × (T − t_c)/T with t_c the 0-based step of first contact.
    pub conflict_time: f32,
    /// Collision × closing speed at the first contact (≥ 0), m/s.
    pub closing_speed: f32,
}

/// True when the centre `p` lies in the rear quarter (±45°) of the agent
/// at `q` heading `(c, s)`: it is behind that agent.
#[inline]
pub fn is_behind(p: Vec2, q: Vec2, c: f32, s: f32) -> bool {
    let d = p - q;
    let lon = d.x * c + d.y * s;
    let lat = -d.x * s + d.y * c;
    -lon > lat.abs()
}

/// The two nodes of an edge (i, j) with what their features are measured
/// against: the boxes' geometry, the safety distance and the step.
#[derive(Clone, Copy)]
pub struct SamplePair<'a> {
    /// Node i's samples (the ego on ego edges).
    pub i: NodeSamples<'a>,
    /// Node j's samples.
    pub j: NodeSamples<'a>,
    /// Both boxes' sizes and reach.
    pub geom: PairGeom,
    /// Safety distance d_safe, m.
    pub d_safe: f32,
    /// Step, s.
    pub dt: f32,
}

/// The features of sample `a` of node i against sample `b` of node j,
/// straight from the definitions (every step).
pub fn pair_features(pair: &SamplePair<'_>, a: usize, b: usize) -> PairFeatures {
    let (ni, nj, g) = (&pair.i, &pair.j, &pair.geom);
    let (d_safe, dt) = (pair.d_safe, pair.dt);
    let t = ni.t.min(nj.t);
    let mut f = PairFeatures::default();
    let mut first: Option<usize> = None;
    for step in 0..t {
        let ia = step * ni.k + a;
        let ib = step * nj.k + b;
        let (step_a, step_b) = (StepPose::of(ni, ia), StepPose::of(nj, ib));
        let pen = safety_term(step_a, step_b, g, d_safe);
        let (pa, pb) = (step_a.centre(), step_b.centre());
        let (ca, sa, va) = (step_a.c, step_a.s, step_a.v);
        let (cb, sb, vb) = (step_b.c, step_b.s, step_b.v);
        let i_behind = is_behind(pa, pb, cb, sb);
        let j_behind = is_behind(pb, pa, ca, sa);
        f.safety += pen;
        if i_behind {
            f.safety_behind += pen;
        }
        if j_behind {
            f.safety_ahead += pen;
        }
        if first.is_none() {
            let (oa, ob) = (step_a.obb(g.hl_i, g.hw_i), step_b.obb(g.hl_j, g.hw_j));
            if obb_overlap(&oa, &ob) {
                first = Some(step);
                f.collision = 1.0;
                f.collision_behind = i_behind as u8 as f32;
                f.collision_ahead = j_behind as u8 as f32;
                f.conflict_time = (t - step) as f32 / t as f32;
                let d = pb - pa;
                let n = d.length();
                if n > 1e-6 {
                    let vrel = Vec2::new(cb, sb) * vb - Vec2::new(ca, sa) * va;
                    f.closing_speed = (-vrel.dot(d) / n).max(0.0);
                }
            }
        }
    }
    f.safety *= dt;
    f.safety_behind *= dt;
    f.safety_ahead *= dt;
    f
}

impl PairFeatures {
    /// The extra energy of the "who reacts to whom" features (not the
    /// symmetric γ / w_s terms). `ego_edge`: i is the ego (else the
    /// behind/ahead weights enter as their mean).
    pub fn extra_energy(&self, w: &InteractionWeights, ego_edge: bool) -> f32 {
        let (cb, ca, sb, sa) = if ego_edge {
            (
                w.collision_behind,
                w.collision_ahead,
                w.safety_behind,
                w.safety_ahead,
            )
        } else {
            let c = 0.5 * (w.collision_behind + w.collision_ahead);
            let s = 0.5 * (w.safety_behind + w.safety_ahead);
            (c, c, s, s)
        };
        cb * self.collision_behind
            + ca * self.collision_ahead
            + sb * self.safety_behind
            + sa * self.safety_ahead
            + w.conflict_time * self.conflict_time
            + w.closing_speed * self.closing_speed
    }
}

/// Adds the extra feature energies to an edge's K×K matrix `out` (row =
/// sample of i) at every entry where the symmetric energy is non-zero
/// (everywhere a feature can be non-zero while γ > 0 and w_s > 0).
/// Returns whether any entry is non-zero.
pub fn add_extra_energy(
    pair: &SamplePair<'_>,
    w: &InteractionWeights,
    ego_edge: bool,
    out: &mut [f32],
) -> bool {
    let (k, kj) = (pair.i.k, pair.j.k);
    let mut any = false;
    for a in 0..k {
        for b in 0..kj {
            let e = &mut out[a * kj + b];
            if *e > 0.0 {
                let f = pair_features(pair, a, b);
                *e += f.extra_energy(w, ego_edge);
            }
            any |= *e != 0.0;
        }
    }
    any
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::pair_energy;
    use crate::params::ModelParams;
    use crate::sampler::{sample_node, AgentInit, Samples};

    fn init(x: f32, y: f32, heading: f32, speed: f32) -> AgentInit {
        AgentInit {
            x,
            y,
            heading,
            speed,
            length: 4.6,
            width: 1.9,
            ..Default::default()
        }
    }

    #[test]
    fn split_features_sum_to_the_symmetric_energy() {
        let p = ModelParams::default();
        let (k, t) = (16, 30);
        let mut s = Samples::with_capacity(2, k, t);
        s.reshape(2, k, t);
        // Crossing paths (a left turn across oncoming traffic) and a
        // follower closing in on a leader.
        for (ia, ib) in [
            (init(0.0, 0.0, 0.0, 8.0), init(30.0, 1.0, 3.1, 8.0)),
            (init(0.0, 0.0, 0.0, 12.0), init(12.0, 0.3, 0.0, 6.0)),
        ] {
            sample_node(&ia, &p, k, t, 11, s.block_mut(0));
            sample_node(&ib, &p, k, t, 12, s.block_mut(1));
            let (ni, nj) = (s.node(0), s.node(1));
            let g = PairGeom::new(&ia, &ib, p.model.d_safe);
            let (mut hits, mut behind) = (0, 0);
            for a in 0..k {
                for b in 0..k {
                    let pair = SamplePair {
                        i: ni,
                        j: nj,
                        geom: g,
                        d_safe: p.model.d_safe,
                        dt: p.model.dt,
                    };
                    let f = pair_features(&pair, a, b);
                    let e = p.model.gamma * f.collision + p.model.w_s * f.safety;
                    let r = pair_energy(&ni, a, &nj, b, &g, &p);
                    assert!(
                        (e - r).abs() <= 1e-4 * r.abs().max(1.0),
                        "{a},{b}: {e} vs {r}"
                    );
                    // Each split is a part of its term (both can hold at
                    // once: two cars that have passed head-on).
                    assert!(f.safety_behind.max(f.safety_ahead) <= f.safety);
                    assert!(f.collision_behind.max(f.collision_ahead) <= f.collision);
                    if f.collision == 0.0 && f.safety == 0.0 {
                        assert_eq!(f, PairFeatures::default());
                    }
                    hits += f.collision as u32;
                    behind += (f.collision_behind > 0.0) as u32;
                    assert!((0.0..=1.0).contains(&f.conflict_time));
                    assert!(f.closing_speed >= 0.0);
                }
            }
            assert!(hits > 0, "the cases must contain collisions");
            let _ = behind;
        }
    }

    #[test]
    fn behind_means_the_rear_quarter() {
        let q = Vec2::ZERO;
        assert!(is_behind(Vec2::new(-5.0, 1.0), q, 1.0, 0.0));
        assert!(!is_behind(Vec2::new(5.0, 0.0), q, 1.0, 0.0));
        assert!(!is_behind(Vec2::new(-1.0, 3.0), q, 1.0, 0.0));
        // Heading +y: behind is -y.
        assert!(is_behind(Vec2::new(0.5, -4.0), q, 0.0, 1.0));
    }

    #[test]
    fn extra_energy_is_linear_and_symmetric_off_the_ego() {
        let f = PairFeatures {
            collision: 1.0,
            safety: 2.0,
            collision_behind: 1.0,
            collision_ahead: 0.0,
            safety_behind: 1.5,
            safety_ahead: 0.5,
            conflict_time: 0.5,
            closing_speed: 4.0,
        };
        let w = InteractionWeights {
            collision_behind: 10.0,
            collision_ahead: 2.0,
            safety_behind: 1.0,
            safety_ahead: 3.0,
            conflict_time: 4.0,
            closing_speed: 0.5,
            ..Default::default()
        };
        assert_eq!(f.extra_energy(&w, true), 10.0 + 1.5 + 1.5 + 2.0 + 2.0);
        // Off the ego: mean weights, so swapping the roles changes nothing.
        let swapped = PairFeatures {
            collision_behind: 0.0,
            collision_ahead: 1.0,
            safety_behind: 0.5,
            safety_ahead: 1.5,
            ..f
        };
        assert_eq!(f.extra_energy(&w, false), swapped.extra_energy(&w, false));
        assert_eq!(f.extra_energy(&InteractionWeights::default(), true), 0.0);
    }
}
