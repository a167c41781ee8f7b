//! Forecasts: every actor keeps its speed along its lane path (each branch
//! at a fork), straight to the lane it is about to enter, or along its
//! heading; obstacles stand still. Then the forecasts near the ego are
//! projected onto its paths as the IDM leader candidates.

use super::nearby::{grow, EMPTY_BOX};
use super::paths::{point_at_cursor, project_signed, seg_at, smoothstep};
use super::{Forecast, Proj, RulePlanner, CHUNK};
use crate::map::MapContext;
use crate::params::ModelParams;
use crate::sampler::{self, AgentInit};
use glam::Vec2;
use rp_proto::class;

impl RulePlanner {
    pub(super) fn forecast(
        &mut self,
        inits: &[AgentInit],
        map: &MapContext,
        p: &ModelParams,
        tr: usize,
    ) {
        let rp = &p.rule;
        let dt = p.model.dt;
        // Count first: one per actor, one per branch at a fork, one per obstacle.
        self.fc_of.clear();
        self.fc_of.push((0, 0));
        let mut nf = 0usize;
        for (n, init) in inits.iter().enumerate().skip(1) {
            let c = if rp.lane_forecasts && Self::lane_forecast_ok(init) {
                map.paths
                    .get(n)
                    .map_or(0, |r| r.iter().filter(|r| !r.is_empty()).count())
                    .max(1)
            } else {
                1
            };
            self.fc_of.push((nf, c));
            nf += c;
        }
        let n_obs = map.obstacles.len();
        let nf_total = (nf + n_obs).max(1);
        self.fc.reshape(1, nf_total, tr);
        self.fc_meta.clear();
        self.fc_meta.resize(nf_total, Forecast::default());
        let k = nf_total;
        let block = self.fc.block_mut(0);
        let m = k * tr;
        let [x, y, cc, ss, vv, hh, aa, kap] = crate::sampler::channels_mut(block, m);
        // (cos, sin) of the heading `h` are passed in (`u`).
        let mut put = |f: usize, step: usize, q: Vec2, h: f32, u: Vec2, v: f32, kappa: f32| {
            let i = step * k + f;
            x[i] = q.x;
            y[i] = q.y;
            cc[i] = u.x;
            ss[i] = u.y;
            vv[i] = v;
            hh[i] = h;
            aa[i] = 0.0;
            kap[i] = kappa;
        };
        for (n, init) in inits.iter().enumerate().skip(1) {
            let (f0, c) = self.fc_of[n];
            // A follower: behind the ego, within both half widths + 0.5 m
            // laterally, heading within 30°.
            let follower = init.x < 0.0
                && init.y.abs() < 0.5 * (inits[0].width + init.width) + 0.5
                && crate::math::wrap_angle(init.heading).abs() < 0.52;
            let v = init.speed.max(0.0);
            let ranges = map.paths.get(n).copied();
            for j in 0..c {
                let f = f0 + j;
                self.fc_meta[f] = Forecast {
                    hl: 0.5 * init.length,
                    hw: 0.5 * init.width,
                    follower,
                };
                let lane = ranges
                    .filter(|_| rp.lane_forecasts && Self::lane_forecast_ok(init))
                    .map(|r| r.iter().filter(|r| !r.is_empty()).nth(j).copied())
                    .and_then(|r| r);
                match lane {
                    Some(r) => {
                        let (pts, cum) = map.path(r);
                        let bi = map.paths[n].iter().position(|&x| x == r).unwrap_or(0);
                        let off0 = map.path_offset[n][bi];
                        let merge = map.path_merge_s[n][bi].max(0.1);
                        let mut h = init.heading;
                        let mut u = Vec2::new(h.cos(), h.sin());
                        let mut prev = Vec2::new(init.x, init.y);
                        let mut seg = seg_at(cum, 0.0);
                        for step in 0..tr {
                            let t = dt * (step + 1) as f32;
                            let s = v * t;
                            let (c0, dir) = point_at_cursor(pts, cum, s, &mut seg);
                            let e = off0 * (1.0 - smoothstep(t / merge));
                            let q = c0 + Vec2::new(-dir.y, dir.x) * e;
                            let d = q - prev;
                            let ds = d.length();
                            // Heading from the motion; its change by the
                            // small-angle form of the turn (a step turns by
                            // far less than 0.3 rad).
                            let kappa = if ds > 1e-3 {
                                let un = d / ds;
                                let turn = u.x * un.y - u.y * un.x;
                                let dth = if u.dot(un) > 0.0 {
                                    turn.clamp(-1.0, 1.0).asin()
                                } else {
                                    crate::math::wrap_angle(un.y.atan2(un.x) - h)
                                };
                                h += dth;
                                u = un;
                                dth / ds
                            } else {
                                0.0
                            };
                            prev = q;
                            put(f, step, q, h, u, v, kappa);
                        }
                    }
                    None => {
                        let pos = Vec2::new(init.x, init.y);
                        let u0 = Vec2::new(init.heading.cos(), init.heading.sin());
                        let entry = (rp.lane_forecasts && Self::lane_forecast_ok(init))
                            .then(|| lane_entry(map, pos, u0, v * dt * tr as f32))
                            .flatten();
                        if let Some(li) = entry {
                            // Straight to the lane's first point, then along
                            // the lane (a sensor-windowed map starts the
                            // lanes of oncoming traffic ahead of the ego).
                            let lane = map.lane(li);
                            let (mut seg, mut at, mut cur) = (0usize, 0.0f32, pos);
                            let mut target = lane[0];
                            let mut h = init.heading;
                            for step in 0..tr {
                                let mut ds = v * dt;
                                let start = cur;
                                while ds > 0.0 {
                                    let d = target - cur;
                                    let l = d.length();
                                    if l > ds {
                                        cur += d * (ds / l);
                                        at += ds;
                                        ds = 0.0;
                                    } else {
                                        cur = target;
                                        at += l;
                                        ds -= l;
                                        if seg + 1 < lane.len() {
                                            seg += 1;
                                            target = lane[seg];
                                        } else {
                                            // Past the lane's end: straight on.
                                            let dir = if lane.len() >= 2 {
                                                (lane[lane.len() - 1] - lane[lane.len() - 2])
                                                    .normalize_or_zero()
                                            } else {
                                                u0
                                            };
                                            cur += dir * ds;
                                            target = cur + dir * 1e3;
                                            ds = 0.0;
                                        }
                                    }
                                }
                                let _ = at;
                                let d = cur - start;
                                let un = d.normalize_or(Vec2::new(h.cos(), h.sin()));
                                let h_new = un.y.atan2(un.x);
                                let kappa =
                                    crate::math::wrap_angle(h_new - h) / d.length().max(1e-3);
                                h = h + crate::math::wrap_angle(h_new - h);
                                put(f, step, cur, h, un, v, kappa);
                            }
                        } else {
                            // Constant speed, and turn rate if asked.
                            let kappa = if v > 0.5 && rp.forecast_turn_rate {
                                (init.yaw_rate / v).clamp(-p.model.kappa_max, p.model.kappa_max)
                            } else {
                                0.0
                            };
                            let (mut q, mut h) = (pos, init.heading);
                            for step in 0..tr {
                                let ds = v * dt;
                                let hm = h + 0.5 * kappa * ds;
                                q += Vec2::new(hm.cos(), hm.sin()) * ds;
                                h += kappa * ds;
                                put(f, step, q, h, Vec2::new(h.cos(), h.sin()), v, kappa);
                            }
                        }
                    }
                }
            }
        }
        for (o, ob) in map.obstacles.iter().enumerate() {
            let f = nf + o;
            self.fc_meta[f] = Forecast {
                hl: ob.hl,
                hw: ob.hw,
                follower: false,
            };
            let h = ob.s.atan2(ob.c);
            for step in 0..tr {
                put(f, step, ob.centre, h, Vec2::new(ob.c, ob.s), 0.0, 0.0);
            }
        }
        if nf + n_obs == 0 {
            // No forecast at all: one far-away placeholder nobody is near.
            self.fc_meta[0] = Forecast {
                hl: 0.0,
                hw: 0.0,
                follower: true,
            };
            for step in 0..tr {
                put(0, step, Vec2::splat(1e6), 0.0, Vec2::X, 0.0, 0.0);
            }
        }
        self.fc_of.truncate(inits.len());
        self.fc_dims.clear();
        self.fc_dims
            .extend(self.fc_meta.iter().map(|m| (m.hl, m.hw)));
        self.fc_actors = nf;
    }

    pub(super) fn lane_forecast_ok(init: &AgentInit) -> bool {
        init.class != class::PEDESTRIAN && init.speed > sampler::STANDING_SPEED
    }

    pub(super) fn project_forecasts(
        &mut self,
        ego: &AgentInit,
        map: &MapContext,
        p: &ModelParams,
        tr: usize,
    ) {
        let rp = &p.rule;
        let nf = self.fc.k;
        let fcv = self.fc.node(0);
        // Near: the forecast comes within reach of the ego at some step.
        let horizon = p.model.dt * tr as f32;
        let v0 = ego.speed.max(0.0);
        let reach = v0 * horizon + 0.5 * sampler::MAX_SAMPLE_ACCEL * horizon * horizon + 15.0;
        self.near.clear();
        for f in 0..nf {
            let r = reach + self.fc_meta[f].hl + self.fc_meta[f].hw;
            let near = (0..tr).step_by(4).chain(std::iter::once(tr - 1)).any(|st| {
                let i = st * nf + f;
                fcv.x[i] * fcv.x[i] + fcv.y[i] * fcv.y[i] <= r * r
            });
            if near {
                self.near.push(f);
            }
        }
        // Chunk boxes of every near forecast over its chunk + the TTC
        // lookahead.
        let ttc_steps = (rp.ttc_s / p.model.dt).ceil() as usize;
        let nch = tr.div_ceil(CHUNK);
        self.fc_box.clear();
        for &f in &self.near {
            let m = &self.fc_meta[f];
            let r = (m.hl * m.hl + m.hw * m.hw).sqrt();
            for c in 0..nch {
                let mut b = EMPTY_BOX;
                let hi = ((c + 1) * CHUNK + ttc_steps).min(tr);
                for st in c * CHUNK..hi {
                    let i = st * nf + f;
                    grow(&mut b, Vec2::new(fcv.x[i], fcv.y[i]), r);
                }
                self.fc_box.push(b);
            }
        }
        // Per path, per time index (0 = now, i = forecast step i − 1), per
        // near forecast: arc length, offset and speed along the path.
        let nn = self.near.len();
        self.proj.clear();
        self.proj
            .resize(self.n_paths * (tr + 1) * nn, Proj::default());
        for b in 0..self.n_paths {
            let (pts, cum, _) = self.refs.get(map, b);
            for (ni, &f) in self.near.iter().enumerate() {
                let m = self.fc_meta[f];
                let mut s_prev = f32::NAN;
                for ti in 0..=tr {
                    let st = ti.saturating_sub(1);
                    let i = st * nf + f;
                    let q = Vec2::new(fcv.x[i], fcv.y[i]);
                    let (c, s_, v) = (fcv.c[i], fcv.s[i], fcv.v[i]);
                    let (lo, hi) = if s_prev.is_finite() {
                        (s_prev - 3.0, s_prev + v * p.model.dt + 3.0)
                    } else {
                        (f32::NEG_INFINITY, f32::INFINITY)
                    };
                    let got = project_signed(pts, cum, q, lo, hi)
                        .or_else(|| project_signed(pts, cum, q, f32::NEG_INFINITY, f32::INFINITY));
                    let out = &mut self.proj[(b * (tr + 1) + ti) * nn + ni];
                    if let Some((s, d, dir)) = got {
                        s_prev = s;
                        let cos = c * dir.x + s_ * dir.y;
                        let sin = (s_ * dir.x - c * dir.y).abs();
                        *out = Proj {
                            s,
                            d,
                            v_along: v * cos,
                            hl: cos.abs() * m.hl + sin * m.hw,
                            hw: sin * m.hl + cos.abs() * m.hw,
                            valid: true,
                        };
                    }
                }
            }
        }
    }

    /// Compacts the projections into the per-(path, time) leader lists.
    pub(super) fn compact_leaders(&mut self, ego: &AgentInit, p: &ModelParams, tr: usize) {
        let rp = &p.rule;
        let nn = self.near.len();
        let hw_e = 0.5 * ego.width;
        self.lead.clear();
        self.lead_off.clear();
        for b in 0..self.n_paths {
            // The lateral offsets a proposal on this path passes through.
            let e0 = self.refs.e0[b];
            let (mut e_lo, mut e_hi) = (e0.min(0.0), e0.max(0.0));
            if b == 0 {
                for &o in &rp.lateral_offsets_m {
                    e_lo = e_lo.min(o);
                    e_hi = e_hi.max(o);
                }
            }
            for ti in 0..=tr {
                self.lead_off.push(self.lead.len());
                let base = (b * (tr + 1) + ti) * nn;
                for pr in &self.proj[base..base + nn] {
                    let reach = hw_e + pr.hw + rp.corridor_margin_m;
                    if pr.valid && pr.s > 0.0 && pr.d > e_lo - reach && pr.d < e_hi + reach {
                        self.lead.push(*pr);
                    }
                }
            }
        }
        self.lead_off.push(self.lead.len());
    }
}

/// The lane an actor off every lane is about to enter: its first point lies
/// ahead of the actor (within 20° of its heading and 2 m + a fifth of the
/// distance of its heading line, within
/// `reach` m), its first segment runs the actor's way (within 45°); the
/// nearest such lane.
fn lane_entry(map: &MapContext, pos: Vec2, u: Vec2, reach: f32) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for li in 0..map.lanes.len() {
        let pts = map.lane(li);
        if pts.len() < 2 {
            continue;
        }
        let d = pts[0] - pos;
        let l = d.length();
        if !(0.5..=reach).contains(&l) {
            continue;
        }
        let along = d.dot(u);
        let across = (d.x * u.y - d.y * u.x).abs();
        let seg = (pts[1] - pts[0]).normalize_or_zero();
        if along < l * 0.94 || across > 2.0 + 0.2 * l || seg.dot(u) < 0.7 {
            continue;
        }
        if best.is_none_or(|b| l < b.1) {
            best = Some((li, l));
        }
    }
    best.map(|b| b.0)
}
