//! Scoring (multiplicative, then weighted, as PDM-Closed): every proposal's
//! rollout is checked step by step against the map and the forecasts near
//! it; the multiplicative terms (at-fault collision, boundary contact,
//! leaving every lane, driving against the traffic, uncorrected speeding,
//! the safety envelope) gate the weighted ones (progress, time to
//! collision, speed-limit compliance, comfort). When every proposal has a
//! zero multiplier, the one whose first violation comes latest (then
//! slowest) wins.

use super::nearby::{aabb_overlap, grow_by_step, EgoBox, EMPTY_BOX};
use super::paths::{project_signed, seg_from, PathRefs};
use super::{ChunkLists, Forecast, ProposalScore, RulePlanner, CHUNK, MAX_CHUNKS};
use crate::geometry::{obb_overlap, Obb};
use crate::map::{box_touches_segment, LaneSeg, MapContext};
use crate::params::{ModelParams, RuleParams};
use crate::safety::{ForecastSet, SafetyContext};
use crate::sampler::{AgentInit, NodeSamples};
use glam::Vec2;

/// Keeps the entries of `from` whose box meets `eb`.
#[inline]
fn keep_meeting(
    out: &mut Vec<usize>,
    from: &[usize],
    eb: &[f32; 4],
    box_of: impl Fn(usize) -> [f32; 4],
) {
    out.clear();
    for &e in from {
        if aabb_overlap(eb, &box_of(e)) {
            out.push(e);
        }
    }
}

/// What the checks of one plan read: the rollouts, the forecasts near the
/// ego, the map near the rollouts and the per-chunk unions of it.
struct Checks<'a> {
    rp: &'a RuleParams,
    p: &'a ModelParams,
    ego: &'a AgentInit,
    map: &'a MapContext,
    safety: &'a SafetyContext,
    refs: &'a PathRefs,
    tr: usize,
    k: usize,
    props: NodeSamples<'a>,
    fcv: NodeSamples<'a>,
    fc_meta: &'a [Forecast],
    fc_dims: &'a [(f32, f32)],
    fc_actors: usize,
    near: &'a [usize],
    fc_box: &'a [[f32; 4]],
    segs: &'a [(Vec2, Vec2)],
    seg_box: &'a [[f32; 4]],
    lane_segs: &'a [LaneSeg],
    lane_box: &'a [[f32; 4]],
    union_fc: &'a [usize],
    union_fc_off: &'a [usize; MAX_CHUNKS + 1],
    union_segs: &'a [usize],
    union_seg_off: &'a [usize; MAX_CHUNKS + 1],
    union_lanes: &'a [usize],
    union_lane_off: &'a [usize; MAX_CHUNKS + 1],
    ego_box: EgoBox,
    /// Half length and half width of the ego's box as it is (the
    /// drivable-area check takes no margin).
    body: (f32, f32),
    ttc_steps: usize,
    ttc_probe: [f32; 2],
}

/// What one proposal's checks have found so far along its rollout.
struct Tally {
    sc: ProposalScore,
    ttc_ok: bool,
    over_sum: f32,
    lim_probe: f32,
    wrong: f32,
    last_pos: Vec2,
    s_along: f32,
    seg_along: usize,
    comfort_ok: bool,
    a_prev_mean: f32,
}

impl Tally {
    fn new(tr: usize) -> Tally {
        Tally {
            sc: ProposalScore {
                first_violation: tr,
                ..ProposalScore::default()
            },
            ttc_ok: true,
            over_sum: 0.0,
            lim_probe: f32::INFINITY,
            wrong: 0.0,
            last_pos: Vec2::ZERO,
            s_along: 0.0,
            seg_along: 0,
            comfort_ok: true,
            a_prev_mean: f32::NAN,
        }
    }

    /// Records a multiplicative violation at `step`.
    fn violate(&mut self, step: usize) {
        self.sc.first_violation = self.sc.first_violation.min(step);
    }
}

impl Checks<'_> {
    /// Scores proposal `a`: every step's checks, then the safety envelope
    /// and the terms of the whole rollout (progress stays absolute until
    /// [`RulePlanner::choose`]).
    fn proposal(&self, a: usize, kind_path: Option<u8>, lists: &mut ChunkLists) -> ProposalScore {
        let (k, tr, rp) = (self.k, self.tr, self.rp);
        let nch = tr.div_ceil(CHUNK);
        let mut t = Tally::new(tr);
        let path_lims = kind_path.map(|b| self.refs.get(self.map, b as usize));
        for c in 0..nch {
            let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(tr));
            // The chunk's box of ego centres and TTC continuations.
            let mut eb = EMPTY_BOX;
            for st in lo..hi {
                grow_by_step(&mut eb, &self.props, st * k + a, self.ego_box.r, rp.ttc_s);
            }
            self.cull(c, &eb, lists);
            for st in lo..hi {
                let i = st * k + a;
                self.drivable_area(&mut t, st, i, &lists.segs);
                self.forecasts(&mut t, st, i, &lists.fc);
                self.speed_limit(&mut t, st, i, path_lims, &lists.lanes);
                self.direction(&mut t, st, i, &lists.lanes);
                self.comfort(&mut t, st, a);
            }
        }
        self.finish(a, t)
    }

    /// Boundaries, lane segments and forecasts near chunk `c`'s box `eb`.
    fn cull(&self, c: usize, eb: &[f32; 4], lists: &mut ChunkLists) {
        let nch = self.tr.div_ceil(CHUNK);
        keep_meeting(
            &mut lists.segs,
            &self.union_segs[self.union_seg_off[c]..self.union_seg_off[c + 1]],
            eb,
            |si| self.seg_box[si],
        );
        keep_meeting(
            &mut lists.lanes,
            &self.union_lanes[self.union_lane_off[c]..self.union_lane_off[c + 1]],
            eb,
            |li| self.lane_box[li],
        );
        keep_meeting(
            &mut lists.fc,
            &self.union_fc[self.union_fc_off[c]..self.union_fc_off[c + 1]],
            eb,
            |ni| self.fc_box[ni * nch + c],
        );
    }

    /// Drivable area: the box as it is (no margin) touches no boundary.
    fn drivable_area(&self, t: &mut Tally, st: usize, i: usize, segs: &[usize]) {
        if t.sc.offroad {
            return;
        }
        let props = &self.props;
        let q = Vec2::new(props.x[i], props.y[i]);
        let (bl, bw) = self.body;
        for &si in segs {
            let (s1, s2) = self.segs[si];
            if box_touches_segment(
                &Obb {
                    centre: q,
                    c: props.c[i],
                    s: props.s[i],
                    hl: bl,
                    hw: bw,
                },
                s1,
                s2,
            ) {
                t.sc.offroad = true;
                t.violate(st);
                break;
            }
        }
    }

    /// Collisions and time to collision against the near forecasts `fcs`.
    fn forecasts(&self, t: &mut Tally, st: usize, i: usize, fcs: &[usize]) {
        let (props, fcv, rp) = (&self.props, &self.fcv, self.rp);
        let (dt, tr, nf) = (self.p.model.dt, self.tr, fcv.k);
        let r_e = self.ego_box.r;
        let q = Vec2::new(props.x[i], props.y[i]);
        let (cs, sn, v) = (props.c[i], props.s[i], props.v[i]);
        let eo = Obb {
            centre: q,
            c: cs,
            s: sn,
            hl: self.ego_box.hl,
            hw: self.ego_box.hw,
        };
        for &ni in fcs {
            let f = self.near[ni];
            let fm = self.fc_meta[f];
            let r_f = (fm.hl * fm.hl + fm.hw * fm.hw).sqrt();
            let j = st * nf + f;
            let qf = Vec2::new(fcv.x[j], fcv.y[j]);
            if !t.sc.at_fault_collision && (q - qf).length_squared() <= (r_e + r_f).powi(2) {
                let fo = Obb {
                    centre: qf,
                    c: fcv.c[j],
                    s: fcv.s[j],
                    hl: fm.hl,
                    hw: fm.hw,
                };
                if obb_overlap(&eo, &fo) {
                    // From behind by a follower: not the ego's fault; nor
                    // from behind by a car running its way that had time
                    // to brake for it.
                    let u = Vec2::new(cs, sn);
                    let uf = Vec2::new(fcv.c[j], fcv.s[j]);
                    let behind = (qf - q).dot(u) < 0.0;
                    let closing = (fcv.v[j] * uf.dot(u) - v).max(0.0);
                    let t_c = dt * (st + 1) as f32;
                    let braked = uf.dot(u) > 0.87
                        && closing <= rp.follower_brake * (t_c - rp.follower_reaction_s).max(0.0);
                    if !(behind && (fm.follower || braked)) {
                        t.sc.at_fault_collision = true;
                        t.violate(st);
                    }
                }
            }
            let rear = fm.follower
                || (rp.follower_brake > 0.0
                    && (qf - q).dot(Vec2::new(cs, sn)) < 0.0
                    && fcv.c[j] * cs + fcv.s[j] * sn > 0.87);
            if t.ttc_ok && !rear && st + 1 < tr {
                for &tau in &self.ttc_probe {
                    let ahead = ((tau / dt).round() as usize).clamp(1, self.ttc_steps);
                    let sf = (st + ahead).min(tr - 1);
                    let jf = sf * nf + f;
                    let qe = q + Vec2::new(cs, sn) * (v * tau);
                    let qf2 = Vec2::new(fcv.x[jf], fcv.y[jf]);
                    if (qe - qf2).length_squared() > (r_e + r_f).powi(2) {
                        continue;
                    }
                    let eo2 = Obb { centre: qe, ..eo };
                    let fo2 = Obb {
                        centre: qf2,
                        c: fcv.c[jf],
                        s: fcv.s[jf],
                        hl: fm.hl,
                        hw: fm.hw,
                    };
                    if obb_overlap(&eo2, &fo2) {
                        t.ttc_ok = false;
                        break;
                    }
                }
            }
        }
    }

    /// Speed limit: along the proposal's path, or the nearest lane's
    /// (probed every 5 steps); overspeed adds up, and speeding without
    /// slowing down is a violation.
    fn speed_limit(
        &self,
        t: &mut Tally,
        st: usize,
        i: usize,
        path_lims: Option<(&[Vec2], &[f32], &[f32])>,
        lanes: &[usize],
    ) {
        let (props, k, dt) = (&self.props, self.k, self.p.model.dt);
        let ego_speed = self.ego.speed;
        let v = props.v[i];
        let lim = match path_lims {
            Some((_, cum, lims)) => {
                t.s_along += 0.5 * (v + if st > 0 { props.v[i - k] } else { ego_speed }) * dt;
                t.seg_along = seg_from(cum, t.s_along, t.seg_along);
                lims[t.seg_along]
            }
            None => {
                if st.is_multiple_of(5) {
                    let q = Vec2::new(props.x[i], props.y[i]);
                    t.lim_probe = limit_near(self.lane_segs, lanes, q);
                }
                t.lim_probe
            }
        };
        if lim.is_finite() {
            let over = (v - lim).max(0.0);
            t.over_sum += over;
            let v_before = if st > 0 { props.v[i - k] } else { ego_speed };
            if v > lim + self.p.map.speed_tolerance && v >= v_before - 1e-4 && !t.sc.speeding {
                t.sc.speeding = true;
                t.violate(st);
            }
        }
    }

    /// Driving direction and staying on some lane, probed every 5 steps.
    fn direction(&self, t: &mut Tally, st: usize, i: usize, lanes: &[usize]) {
        if !(st % 5 == 4 || st + 1 == self.tr) {
            return;
        }
        let (props, rp) = (&self.props, self.rp);
        let q = Vec2::new(props.x[i], props.y[i]);
        let dir = Vec2::new(props.c[i], props.s[i]);
        let travelled = (q - t.last_pos).length();
        t.last_pos = q;
        let (on, against) = lane_status(self.lane_segs, lanes, q, dir);
        if against {
            t.wrong += travelled;
            if t.wrong > rp.wrong_way_m[0] {
                t.violate(st);
            }
        }
        if !on && !t.sc.off_lanes && !self.lane_segs.is_empty() && q.length() <= rp.lane_check_m {
            t.sc.off_lanes = true;
            t.violate(st);
        }
    }

    /// Comfort: acceleration and lateral acceleration within bounds, and
    /// the jerk of 0.5 s means of the acceleration.
    fn comfort(&self, t: &mut Tally, st: usize, a: usize) {
        let (props, rp, k) = (&self.props, self.rp, self.k);
        let i = st * k + a;
        let v = props.v[i];
        let acc = props.accel[i];
        let lat = v * v * props.curv[i].abs();
        if acc < rp.comfort_accel[0] - 1e-4
            || acc > rp.comfort_accel[1] + 1e-4
            || lat > rp.comfort_lat_accel
        {
            t.comfort_ok = false;
        }
        if st % 5 == 4 {
            let mean = (st - 4..=st).map(|u| props.accel[u * k + a]).sum::<f32>() / 5.0;
            if t.a_prev_mean.is_finite()
                && ((mean - t.a_prev_mean) / (5.0 * self.p.model.dt)).abs() > rp.comfort_jerk
            {
                t.comfort_ok = false;
            }
            t.a_prev_mean = mean;
        }
    }

    /// The whole rollout's terms: the driving-direction multiplier, the
    /// safety envelope's verdict, TTC, comfort, speed and progress.
    fn finish(&self, a: usize, t: Tally) -> ProposalScore {
        let (rp, tr, k) = (self.rp, self.tr, self.k);
        let mut t = t;
        let wrong = t.wrong;
        t.sc.wrong_way_m = wrong;
        let dir_mult = if wrong <= rp.wrong_way_m[0] {
            1.0
        } else if wrong <= rp.wrong_way_m[1] {
            0.5
        } else {
            0.0
        };
        let fset = ForecastSet {
            view: self.fcv,
            dims: self.fc_dims,
            actors: self.fc_actors,
        };
        let verdict = self
            .safety
            .check(self.map, &self.props, a, &fset, t.sc.offroad);
        t.sc.safety = verdict.mask;
        if !verdict.passed() {
            t.violate(verdict.first_step);
        }
        let mut sc = t.sc;
        sc.multiplier = if sc.at_fault_collision
            || sc.offroad
            || sc.off_lanes
            || sc.speeding
            || !verdict.passed()
        {
            0.0
        } else {
            dir_mult
        };
        sc.ttc = t.ttc_ok as u8 as f32;
        sc.comfort = t.comfort_ok as u8 as f32;
        sc.speed = 1.0 - (t.over_sum / tr as f32 / rp.overspeed_full_m_s).min(1.0);
        let last = (tr - 1) * k + a;
        sc.progress_m = progress(
            self.refs,
            self.map,
            rp.route_corridor_m,
            Vec2::new(self.props.x[last], self.props.y[last]),
        );
        sc
    }
}

impl RulePlanner {
    /// Scores every proposal of the rollouts and chooses one.
    pub(super) fn score(
        &mut self,
        ego: &AgentInit,
        map: &MapContext,
        p: &ModelParams,
        tr: usize,
        safety: &SafetyContext,
    ) {
        let rp = &p.rule;
        let ego_box = EgoBox::of(ego, rp);
        self.gather_chunk_unions(rp, ego_box.r, tr);
        let k = self.kinds.len();
        let checks = Checks {
            rp,
            p,
            ego,
            map,
            safety,
            refs: &self.refs,
            tr,
            k,
            props: self.props.node(0),
            fcv: self.fc.node(0),
            fc_meta: &self.fc_meta,
            fc_dims: &self.fc_dims,
            fc_actors: self.fc_actors,
            near: &self.near,
            fc_box: &self.fc_box,
            segs: &self.segs,
            seg_box: &self.seg_box,
            lane_segs: &self.lane_segs,
            lane_box: &self.lane_box,
            union_fc: &self.union_fc,
            union_fc_off: &self.union_fc_off,
            union_segs: &self.union_segs,
            union_seg_off: &self.union_seg_off,
            union_lanes: &self.union_lanes,
            union_lane_off: &self.union_lane_off,
            ego_box,
            body: (0.5 * ego.length, 0.5 * ego.width),
            ttc_steps: (rp.ttc_s / p.model.dt).ceil() as usize,
            ttc_probe: [0.5 * rp.ttc_s, rp.ttc_s],
        };
        self.scores.clear();
        for a in 0..k {
            let sc = checks.proposal(a, self.kinds[a].path, &mut self.chunk);
            self.scores.push(sc);
        }
        self.choose(rp, tr);
    }

    /// Turns progress into a share of the best allowed proposal's, weighs
    /// the terms (or orders the fallback when no proposal is allowed) and
    /// chooses the best score.
    fn choose(&mut self, rp: &RuleParams, tr: usize) {
        let k = self.kinds.len();
        let props = self.props.node(0);
        // Progress relative to the best proposal that is allowed at all.
        let best = self
            .scores
            .iter()
            .filter(|s| s.multiplier > 0.0)
            .map(|s| s.progress_m)
            .fold(f32::NEG_INFINITY, f32::max);
        let wsum = rp.w_progress + rp.w_ttc + rp.w_speed + rp.w_comfort;
        let mut chosen = (f32::NEG_INFINITY, 2usize);
        for (a, sc) in self.scores.iter_mut().enumerate() {
            sc.progress = if best > rp.min_progress_m {
                (sc.progress_m / best).clamp(0.0, 1.0)
            } else {
                1.0
            };
            sc.score = if sc.multiplier > 0.0 {
                sc.multiplier
                    * (rp.w_progress * sc.progress
                        + rp.w_ttc * sc.ttc
                        + rp.w_speed * sc.speed
                        + rp.w_comfort * sc.comfort)
                    / wsum
            } else {
                // The fallback order: the latest first violation, then the
                // slowest speed there.
                let st = sc.first_violation.min(tr - 1);
                let v = props.v[st * k + a];
                -1.0 + 0.5 * sc.first_violation as f32 / tr as f32 - 0.001 * v.min(100.0)
            };
            if sc.score > chosen.0 {
                chosen = (sc.score, a);
            }
        }
        self.chosen = chosen.1.min(k.saturating_sub(1));
    }
}

/// Speed limit of the nearest of the lane segments `near` to `q` (∞
/// without one within its half width + 0.5 m).
fn limit_near(segs: &[LaneSeg], near: &[usize], q: Vec2) -> f32 {
    let mut best = (f32::INFINITY, f32::INFINITY);
    for l in near.iter().map(|&i| &segs[i]) {
        let d = crate::geometry::point_segment_distance_sq(q, l.a, l.b);
        if d < best.0 {
            best = (d, l.limit);
        }
    }
    best.1
}

/// Whether `q` is on some lane (within its half width + 0.5 m), and
/// whether it is on a lane running against `dir` and on none running
/// its way.
fn lane_status(segs: &[LaneSeg], near: &[usize], q: Vec2, dir: Vec2) -> (bool, bool) {
    let (mut with, mut against) = (false, false);
    for l in near.iter().map(|&i| &segs[i]) {
        let r = l.half_width + 0.5;
        if crate::geometry::point_segment_distance_sq(q, l.a, l.b) > r * r {
            continue;
        }
        let seg = l.b - l.a;
        let len = seg.length();
        if len < 1e-6 {
            continue;
        }
        if seg.dot(dir) >= 0.0 {
            with = true;
            break;
        }
        against = true;
    }
    (with || against, against && !with)
}

/// Progress of a final position: along the route (fading out beyond
/// `corridor` from it), else towards a point goal, else along the ego's
/// lane path, else along its heading.
fn progress(refs: &PathRefs, map: &MapContext, corridor: f32, q: Vec2) -> f32 {
    if map.has_route() {
        let reach = q.length() + 20.0;
        let (pts, cum) = (&map.route_pts[..], &map.route_cum[..]);
        if let Some((s, d, _)) =
            project_signed(pts, cum, q, map.route_s0 - 2.0, map.route_s0 + reach)
        {
            let along = (2.0 - d.abs() / corridor.max(1e-3)).clamp(0.0, 1.0);
            return (s - map.route_s0) * along;
        }
    }
    if map.goal_kind == rp_proto::goal_kind::POINT {
        if let Some(g) = map.goal_points.first() {
            return g.length() - (q - *g).length();
        }
    }
    let (pts, cum, _) = refs.get(map, 0);
    match project_signed(pts, cum, q, f32::NEG_INFINITY, f32::INFINITY) {
        Some((s, _, _)) => s,
        None => q.x,
    }
}
