//! Rollouts: each proposal simulated with IDM along its path (arc length
//! from the IDM speed, the start's lateral offset blending into the
//! proposal's, heading from the motion, curvature clamped to κ_max).

use super::paths::{path_curvature, point_at_cursor, seg_at, seg_from, smoothstep};
use super::{RulePlanner, N_FIXED};
use crate::map::MapContext;
use crate::params::{ModelParams, RuleParams};
use crate::sampler::{self, AgentInit};
use glam::Vec2;

/// Share of the lateral-acceleration limit the rule planner's curve speed
/// targets.
const CURVE_SPEED_SHARE: f32 = 1.0;

impl RulePlanner {
    pub(super) fn rollout(
        &mut self,
        ego: &AgentInit,
        map: &MapContext,
        p: &ModelParams,
        tr: usize,
    ) {
        let rp = p.rule;
        let dt = p.model.dt;
        let k = self.kinds.len();

        let (hl_e, hw_e) = (0.5 * ego.length, 0.5 * ego.width);
        for a in N_FIXED..k {
            let kind = self.kinds[a];
            let b = kind.path.unwrap_or(0) as usize;
            let (pts, cum, lims) = self.refs.get(map, b);
            let (e0, settle) = (self.refs.e0[b], self.refs.settle[b]);
            let stop_s = self.stop_s[b.min(1)];
            let (mut s, mut v) = (0.0f32, ego.speed.max(0.0));
            let mut prev = Vec2::ZERO;
            let mut h = 0.0f32;
            let (mut seg, mut seg_look) = (seg_at(cum, 0.0), seg_at(cum, 0.0));
            let block = self.props.block_mut(0);
            let m = k * tr;
            for step in 0..tr {
                let t0 = dt * step as f32;
                let e_now = kind.offset_m + (e0 - kind.offset_m) * (1.0 - smoothstep(t0 / settle));
                // Leader: a boundary across the path, or the nearest
                // forecast in the corridor ahead.
                let mut leader: Option<(f32, f32)> = if stop_s.is_finite() {
                    Some((stop_s - s - hl_e, 0.0))
                } else {
                    None
                };
                let j = b * (tr + 1) + step;
                for pr in &self.lead[self.lead_off[j]..self.lead_off[j + 1]] {
                    if pr.s <= s {
                        continue;
                    }
                    if (pr.d - e_now).abs() >= hw_e + pr.hw + rp.corridor_margin_m {
                        continue;
                    }
                    let gap = pr.s - s - hl_e - pr.hl;
                    if leader.is_none_or(|l| gap < l.0) {
                        leader = Some((gap, pr.v_along));
                    }
                }
                // Target speed: the fraction of the lower of the limits here
                // and at the braking distance ahead.
                let look = s + v * v / (2.0 * rp.idm_decel) + hl_e;
                seg = seg_from(cum, s, seg);
                seg_look = seg_from(cum, look, seg_look.max(seg));
                let lim = lims[seg].min(lims[seg_look]);
                let v_ref = if lim.is_finite() {
                    lim
                } else {
                    ego.speed.max(0.0)
                };
                // Curve speed: the lateral-acceleration limit at the
                // braking distance ahead.
                let kappa = path_curvature(pts, cum, look);
                let v_curve = if kappa > 1e-4 {
                    (p.safety.lat_accel_max * CURVE_SPEED_SHARE / kappa).sqrt()
                } else {
                    f32::INFINITY
                };
                let target = (kind.speed_fraction * v_ref).min(v_curve);
                let acc = idm(&rp, v, target, leader);
                let v1 = (v + acc * dt).max(0.0);
                s += 0.5 * (v + v1) * dt;
                let t1 = dt * (step + 1) as f32;
                let e = kind.offset_m + (e0 - kind.offset_m) * (1.0 - smoothstep(t1 / settle));
                let (c0, dir) = point_at_cursor(pts, cum, s, &mut seg);
                let q = c0 + Vec2::new(-dir.y, dir.x) * e;
                let d = q - prev;
                let (h_new, kappa) = crate::math::step_heading(h, d.x, d.y, p.model.kappa_max);
                h = h_new;
                prev = q;
                let i = step * k + a;
                let (sn, cs) = h.sin_cos();
                block[i] = q.x;
                block[m + i] = q.y;
                block[2 * m + i] = cs;
                block[3 * m + i] = sn;
                block[4 * m + i] = v1;
                block[5 * m + i] = h;
                block[6 * m + i] = (v1 - v) / dt;
                block[7 * m + i] = kappa;
                v = v1;
            }
        }
    }
}

/// IDM acceleration at speed `v` towards `v0` behind a leader at `gap`
/// moving at `v_lead` (None: free road); the free-road term brakes at most
/// at `decel`, the whole at most at the hard-stop deceleration.
fn idm(rp: &RuleParams, v: f32, v0: f32, leader: Option<(f32, f32)>) -> f32 {
    let v0 = v0.max(0.1);
    let r = v / v0;
    let pow = if rp.idm_exponent == 4.0 {
        (r * r) * (r * r)
    } else {
        r.powf(rp.idm_exponent)
    };
    let free = (rp.idm_accel * (1.0 - pow)).max(-rp.idm_decel);
    let inter = match leader {
        Some((gap, vl)) => {
            if gap <= 0.05 {
                return sampler::HARD_DECEL;
            }
            let dv = v - vl;
            let s_star = rp.idm_min_gap_m
                + (v * rp.idm_headway_s + v * dv / (2.0 * (rp.idm_accel * rp.idm_decel).sqrt()))
                    .max(0.0);
            -rp.idm_accel * (s_star / gap).powi(2)
        }
        None => 0.0,
    };
    (free + inter).clamp(sampler::HARD_DECEL, rp.idm_accel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn idm_matches_the_formula_and_its_limits() {
        let rp = RuleParams::default();
        // Free road at the target: no acceleration; standing: a_max.
        assert!(idm(&rp, 10.0, 10.0, None).abs() < 1e-6);
        assert!((idm(&rp, 0.0, 10.0, None) - rp.idm_accel).abs() < 1e-6);
        // Far above the target the free term brakes at b, not harder.
        assert!((idm(&rp, 20.0, 4.0, None) + rp.idm_decel).abs() < 1e-6);
        // Behind a leader: the textbook expression.
        let (v, v0, gap, vl) = (15.0f32, 20.0f32, 30.0f32, 10.0f32);
        let s_star = rp.idm_min_gap_m
            + v * rp.idm_headway_s
            + v * (v - vl) / (2.0 * (rp.idm_accel * rp.idm_decel).sqrt());
        let want = rp.idm_accel * (1.0 - (v / v0).powi(4) - (s_star / gap).powi(2));
        let got = idm(&rp, v, v0, Some((gap, vl)));
        assert!((got - want.clamp(-6.0, 1.5)).abs() < 1e-4, "{got} {want}");
        // Touching the leader: hard stop.
        assert_eq!(idm(&rp, 5.0, 10.0, Some((0.0, 0.0))), sampler::HARD_DECEL);
    }
}
