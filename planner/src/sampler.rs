//! Trajectory sampler (after NMP / DSDNet): straight lines, circular arcs
//! and Euler spirals with bounded curvature, drawn from a low-discrepancy
//! sequence keyed by the request seed.
//!
//! Every agent's samples 0, 1, 2 are keep-speed (constant turn rate),
//! comfortable stop (−3 m/s²) and hard stop (−6 m/s²), so "it yields" and
//! the stage-0 fallbacks are always representable.

use crate::math::{splitmix64, unit_from, wrap_angle};
pub use crate::motion::{
    AgentInit, COMFORT_DECEL, HARD_DECEL, LANE_CHANGE_S, MAX_SAMPLE_ACCEL, STANDING_SPEED,
};
use crate::params::ModelParams;

/// Number of per-step channels stored for every sample.
pub const CHANNELS: usize = 8;

/// Window over which [`estimate_state`] measures acceleration and yaw
/// rate, s.
pub const RATE_WINDOW_S: f32 = 0.3;

/// Estimates speed, heading, yaw rate and acceleration from a history
/// (oldest first) of `(t_s, x, y, heading, speed)`, extrapolating the last
/// pose to t = 0 at constant velocity when it is older.
pub fn estimate_state(
    history: &[(f32, f32, f32, f32, f32)],
    length: f32,
    width: f32,
    class: u8,
    id: u32,
) -> AgentInit {
    let Some(&(t1, x1, y1, h1, v1)) = history.last() else {
        return AgentInit {
            length,
            width,
            class,
            id,
            ..Default::default()
        };
    };
    let (mut accel, mut yaw_rate) = (0.0, 0.0);
    if history.len() >= 2 {
        // Rates over the last [`RATE_WINDOW_S`] (at least the last
        // interval): less noise than one interval, still current.
        let n = history.len();
        let from = (0..n - 1)
            .find(|&i| t1 - history[i].0 <= RATE_WINDOW_S + 1e-4)
            .unwrap_or(n - 2)
            .min(n - 2);
        let (t0, _, _, _, v0) = history[from];
        let dt = t1 - t0;
        if dt > 1e-3 {
            // Heading change summed interval by interval (each wrapped).
            let turn: f32 = history[from..]
                .windows(2)
                .map(|w| wrap_angle(w[1].3 - w[0].3))
                .sum();
            accel = ((v1 - v0) / dt).clamp(HARD_DECEL, MAX_SAMPLE_ACCEL);
            yaw_rate = (turn / dt).clamp(-1.5, 1.5);
        }
    }
    let gap = (-t1).clamp(0.0, 5.0);
    let (s, c) = h1.sin_cos();
    AgentInit {
        x: x1 + c * v1 * gap,
        y: y1 + s * v1 * gap,
        heading: h1,
        speed: v1,
        accel,
        yaw_rate,
        length,
        width,
        class,
        id,
        follows_observed: false,
    }
}

/// Read-only view of one node's samples; index with `t * k + sample`.
#[derive(Clone, Copy)]
pub struct NodeSamples<'a> {
    /// Samples K.
    pub k: usize,
    /// Steps T.
    pub t: usize,
    /// x, m.
    pub x: &'a [f32],
    /// y, m.
    pub y: &'a [f32],
    /// cos(heading).
    pub c: &'a [f32],
    /// sin(heading).
    pub s: &'a [f32],
    /// Speed, m/s.
    pub v: &'a [f32],
    /// Heading, rad (unwrapped).
    pub heading: &'a [f32],
    /// Acceleration over the step, m/s².
    pub accel: &'a [f32],
    /// Curvature, 1/m.
    pub curv: &'a [f32],
}

#[cfg(test)]
impl<'a> NodeSamples<'a> {
    /// Test scenes: the columns `cols` (x, y, c, s, v, heading, accel,
    /// curv; `k × t` each) as one node's samples.
    pub(crate) fn from_columns(cols: &'a [Vec<f32>], k: usize, t: usize) -> Self {
        NodeSamples {
            k,
            t,
            x: &cols[0],
            y: &cols[1],
            c: &cols[2],
            s: &cols[3],
            v: &cols[4],
            heading: &cols[5],
            accel: &cols[6],
            curv: &cols[7],
        }
    }
}

/// Every node's K samples over T steps, one contiguous block per node.
#[derive(Debug, Default)]
pub struct Samples {
    /// Nodes in use (ego + actors).
    pub nodes: usize,
    /// Samples per node in use.
    pub k: usize,
    /// Steps in use.
    pub t: usize,
    data: Vec<f32>,
}

impl Samples {
    /// Storage for up to `nodes × k × t` (allocated once).
    pub fn with_capacity(nodes: usize, k: usize, t: usize) -> Samples {
        Samples {
            nodes: 0,
            k: 0,
            t: 0,
            data: Vec::with_capacity(nodes * k * t * CHANNELS),
        }
    }

    /// Sets the shape in use; grows storage only past the capacity.
    pub fn reshape(&mut self, nodes: usize, k: usize, t: usize) {
        self.nodes = nodes;
        self.k = k;
        self.t = t;
        self.data.resize(nodes * k * t * CHANNELS, 0.0);
    }

    /// Floats per node block.
    pub fn block_len(&self) -> usize {
        self.k * self.t * CHANNELS
    }

    /// All node blocks in use, for filling in parallel (chunk by `block_len`).
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// View of a node block filled by [`sample_node`].
    pub fn view_of(block: &[f32], k: usize, t: usize) -> NodeSamples<'_> {
        view(block, k, t)
    }

    /// Mutable block of one node.
    pub fn block_mut(&mut self, n: usize) -> &mut [f32] {
        let b = self.block_len();
        &mut self.data[n * b..(n + 1) * b]
    }

    /// View of node `n`.
    pub fn node(&self, n: usize) -> NodeSamples<'_> {
        let b = self.block_len();
        view(&self.data[n * b..(n + 1) * b], self.k, self.t)
    }
}

fn view(block: &[f32], k: usize, t: usize) -> NodeSamples<'_> {
    let m = k * t;
    NodeSamples {
        k,
        t,
        x: &block[0..m],
        y: &block[m..2 * m],
        c: &block[2 * m..3 * m],
        s: &block[3 * m..4 * m],
        v: &block[4 * m..5 * m],
        heading: &block[5 * m..6 * m],
        accel: &block[6 * m..7 * m],
        curv: &block[7 * m..8 * m],
    }
}

/// Control profile of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Profile {
    accel: f32,
    kappa0: f32,
    kappa_rate: f32,
}

/// Margin over an agent's observed lateral acceleration that its samples
/// may turn at, m/s².
pub const OBSERVED_LAT_MARGIN: f32 = 1.0;

/// Lateral acceleration an agent's samples may turn at, m/s²: the model's
/// `a_lat_max`, or for an agent that [`AgentInit::follows_observed`] what
/// it is doing now (speed × yaw rate) plus [`OBSERVED_LAT_MARGIN`] when
/// that is more, so that an actor observed turning hard can be sampled
/// continuing its turn.
#[inline]
pub fn lateral_bound(p: &ModelParams, init: &AgentInit) -> f32 {
    if !init.follows_observed {
        return p.model.a_lat_max;
    }
    p.model
        .a_lat_max
        .max((init.speed.max(0.0) * init.yaw_rate).abs() + OBSERVED_LAT_MARGIN)
}

/// Curvature bound at speed `v` under lateral acceleration `a_lat`:
/// `min(κ_max, a_lat / v²)`.
#[inline]
pub fn kappa_bound(p: &ModelParams, v: f32, a_lat: f32) -> f32 {
    p.model.kappa_max.min(a_lat / (v * v).max(1e-6))
}

fn profile(init: &AgentInit, p: &ModelParams, k: usize, kk: usize, seed: u64) -> Profile {
    let v = init.speed;
    let kr = kappa_bound(p, v.max(2.0), lateral_bound(p, init));
    let kappa_now = (init.yaw_rate / v.max(1.0)).clamp(-kr, kr);
    let keep = Profile {
        accel: 0.0,
        kappa0: kappa_now,
        kappa_rate: 0.0,
    };
    match k {
        0 => return keep,
        1 => {
            return Profile {
                accel: COMFORT_DECEL,
                ..keep
            }
        }
        2 => {
            return Profile {
                accel: HARD_DECEL,
                ..keep
            }
        }
        _ => {}
    }
    let j = (k - 3) as u64;
    let m = (kk - 3).max(1) as f32;
    // R3 low-discrepancy sequence with seeded offsets.
    let o1 = unit_from(splitmix64(seed));
    let o2 = unit_from(splitmix64(seed ^ 0xa5a5));
    let o3 = unit_from(splitmix64(seed ^ 0x5a5a_5a5a));
    let frac = |o: f32, a: f64| ((o as f64 + j as f64 * a).fract()) as f32;
    let u1 = frac(o1, 0.819_172_513_396_164_4);
    let u2 = frac(o2, 0.671_043_606_703_789_2);
    let u3 = frac(o3, 0.549_700_477_901_970_4);
    let lo = if v < STANDING_SPEED { 0.0 } else { HARD_DECEL };
    let accel = lo + u1 * (MAX_SAMPLE_ACCEL - lo);
    // Stratified mode: straight 30 %, arc 20 %, Euler spiral 50 %.
    let u0 = (j as f32 + 0.5) / m;
    let reach = (v.max(2.0) * p.model.dt * p.model.horizon as f32).max(5.0);
    if u0 < 0.3 {
        Profile {
            accel,
            kappa0: 0.0,
            kappa_rate: 0.0,
        }
    } else if u0 < 0.5 {
        Profile {
            accel,
            kappa0: kappa_now + (2.0 * u2 - 1.0) * kr,
            kappa_rate: 0.0,
        }
    } else {
        Profile {
            accel,
            kappa0: kappa_now + (2.0 * u2 - 1.0) * kr,
            kappa_rate: (2.0 * u3 - 1.0) * 2.0 * kr / reach,
        }
    }
}

/// Rotates (c, s) by a small angle `a` (|a| ≲ 0.3) with a 5th-order series.
#[inline(always)]
fn rotate_small(c: f32, s: f32, a: f32) -> (f32, f32) {
    let a2 = a * a;
    let ca = 1.0 - a2 * (0.5 - a2 * (1.0 / 24.0));
    let sa = a * (1.0 - a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0)));
    (c * ca - s * sa, s * ca + c * sa)
}

/// A node's block split into its [`CHANNELS`] per-step channels (x, y,
/// cos, sin, speed, heading, acceleration, curvature), `m = K·T` each.
pub(crate) fn channels_mut(block: &mut [f32], m: usize) -> [&mut [f32]; CHANNELS] {
    let (x, rest) = block.split_at_mut(m);
    let (y, rest) = rest.split_at_mut(m);
    let (cc, rest) = rest.split_at_mut(m);
    let (ss, rest) = rest.split_at_mut(m);
    let (vv, rest) = rest.split_at_mut(m);
    let (hh, rest) = rest.split_at_mut(m);
    let (aa, rest) = rest.split_at_mut(m);
    [x, y, cc, ss, vv, hh, aa, &mut rest[..m]]
}

/// Fills one node's block with its K samples over T steps. `seed` should
/// already be mixed with the node index.
pub fn sample_node(
    init: &AgentInit,
    p: &ModelParams,
    k: usize,
    t: usize,
    seed: u64,
    block: &mut [f32],
) {
    let [x, y, cc, ss, vv, hh, aa, kap] = channels_mut(block, k * t);
    let dt = p.model.dt;
    let (s0, c0) = init.heading.sin_cos();
    let a_lat = lateral_bound(p, init);
    for n in 0..k {
        let pr = profile(init, p, n, k, seed);
        let (mut px, mut py, mut c, mut s) = (init.x, init.y, c0, s0);
        let (mut v, mut h, mut arc) = (init.speed.max(0.0), init.heading, 0.0f32);
        for step in 0..t {
            let v1 = (v + pr.accel * dt).max(0.0);
            let a_eff = (v1 - v) / dt;
            let vm = 0.5 * (v + v1);
            let ds = vm * dt;
            let bound = kappa_bound(p, vm, a_lat);
            let kappa = (pr.kappa0 + pr.kappa_rate * (arc + 0.5 * ds)).clamp(-bound, bound);
            let dth = kappa * ds;
            let (cm, sm) = rotate_small(c, s, 0.5 * dth);
            px += ds * cm;
            py += ds * sm;
            (c, s) = rotate_small(cm, sm, 0.5 * dth);
            h += dth;
            arc += ds;
            v = v1;
            let i = step * k + n;
            x[i] = px;
            y[i] = py;
            cc[i] = c;
            ss[i] = s;
            vv[i] = v;
            hh[i] = h;
            aa[i] = a_eff;
            kap[i] = kappa;
        }
    }
}

/// Number of an agent's K samples that follow its lane path (the last
/// ones; samples 0–2 always stay keep-speed and the two stops).
pub fn lane_follow_count(p: &ModelParams, k: usize) -> usize {
    ((p.model.lane_follow_fraction * k as f32).round() as usize).min(k.saturating_sub(3))
}

/// Accelerations of the lane-following samples span this range, m/s².
pub const LANE_ACCEL: [f32; 2] = [-4.0, 2.0];

/// Fractions of the path's speed limit that the target-speed profiles of
/// the lane-following samples approach and hold (as a driver, or
/// PDM-Closed's IDM proposals, would): evenly from the first to the last.
pub const LANE_TARGETS: [f32; 5] = [1.0, 0.8, 0.6, 0.4, 0.2];

/// One step of a target-speed profile: towards `target` at
/// [`LANE_ACCEL`]`[1]` up or 3 m/s² down, then holding it.
#[inline]
pub fn toward(v: f32, target: f32, dt: f32) -> f32 {
    if v < target {
        (v + LANE_ACCEL[1] * dt).min(target)
    } else {
        (v + COMFORT_DECEL * dt).max(target).max(0.0)
    }
}

/// Node `n`'s K samples exactly as the engine draws them: the paper's
/// sampler ([`sample_node`], seed [`node_seed`]`(p.seed, n)`), then, when
/// the map gives the node lane paths, the last `lane_follow_count`
/// samples along them ([`lane_follow_samples`]). The planner and the
/// trainer both sample through this.
pub fn engine_node_samples(
    init: &AgentInit,
    n: usize,
    p: &ModelParams,
    map: &crate::map::MapContext,
    (k, t): (usize, usize),
    block: &mut [f32],
) {
    sample_node(init, p, k, t, node_seed(p.model.seed, n), block);
    if let Some(ranges) = map.paths.get(n) {
        let br = [map.path(ranges[0]), map.path(ranges[1])];
        let (off, ms) = (&map.path_offset[n], &map.path_merge_s[n]);
        let lim = map.path_limit[n];
        let n_lane = lane_follow_count(p, k);
        let fade = if n == 0 {
            Fade::Continue
        } else {
            Fade::Restart
        };
        let paths = LanePaths {
            branches: &br,
            offsets: off,
            merge_s: ms,
            limit: lim,
            stop_at: map.stop_ahead.get(n).copied().flatten().map(|s| s.distance),
        };
        lane_follow_samples(init, p, &paths, (k, t), (n_lane, fade), block);
    }
}

/// How the lane-following samples' lateral offset fades out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fade {
    /// A smoothstep over the whole fade time, from zero lateral rate (the
    /// actors' samples).
    Restart,
    /// The same smoothstep entered at the phase that the agent's lateral
    /// offset and its lateral rate towards the path imply
    /// ([`fade_phase`]; the ego's samples): an executed step of a fade
    /// is continued at the next replanning instead of restarted, so the
    /// offset is gone within the fade time in closed loop.
    Continue,
}

/// Smoothstep 3u² − 2u³.
#[inline]
fn smoothstep(u: f32) -> f32 {
    u * u * (3.0 - 2.0 * u)
}

/// Latest phase [`fade_phase`] enters a fade at: at least a quarter of
/// the fade time is left.
pub const FADE_MAX_PHASE: f32 = 0.75;

/// The point (amplitude A, phase u₀) of the fade e(τ) = A·(1 − S(u₀ +
/// τ/T)), S the smoothstep, T = `merge` s, at which the offset is
/// `offset` m and its rate is `rate` m/s: u₀ solves
/// S'(u)/(1 − S(u)) = 6u/((1 − u)(1 + 2u)) = −rate·T/offset, clamped to
/// [0, [`FADE_MAX_PHASE`]]; rates away from the path give u₀ = 0. The
/// fade never overshoots: e goes monotonically from `offset` to 0.
pub fn fade_phase(offset: f32, rate: f32, merge: f32) -> (f32, f32) {
    let rho = if offset.abs() > 1e-4 && merge > 0.0 {
        -rate * merge / offset
    } else {
        0.0
    };
    let u0 = if rho.is_finite() && rho > 1e-6 {
        // 2ρu² + (6 − ρ)u − ρ = 0, the positive root.
        let b = 6.0 - rho;
        let disc = (b * b + 8.0 * rho * rho).sqrt();
        // Stable form of (−b + disc)/(4ρ).
        (2.0 * rho / (b + disc)).clamp(0.0, FADE_MAX_PHASE)
    } else {
        0.0
    };
    (offset / (1.0 - smoothstep(u0)), u0)
}

/// An agent's lane paths, as [`lane_follow_samples`] follows them.
#[derive(Clone, Copy)]
pub struct LanePaths<'a> {
    /// Per branch: points and cumulative arc lengths from the agent.
    pub branches: &'a [(&'a [glam::Vec2], &'a [f32])],
    /// Per branch: the agent's signed lateral offset at the start, m.
    pub offsets: &'a [f32],
    /// Per branch: over how long that offset fades out, s.
    pub merge_s: &'a [f32],
    /// The lowest speed limit on the first branch, m/s (∞: none).
    pub limit: f32,
    /// Distance along the paths to a line the agent must stop at, m.
    pub stop_at: Option<f32>,
}

/// Overwrites samples `k − n .. k` of a node's block (n from
/// `lane_follow_count`) with trajectories along its lane paths: each
/// branch in turn; per branch, half the profiles hold constant
/// accelerations stratified over `LANE_ACCEL` (≥ 0 when standing) and
/// half approach a fraction of the limit or of the agent's speed,
/// whichever is higher (`LANE_TARGETS`, that speed itself first) and
/// hold it; with a line to stop at, the lowest target is replaced by a
/// stop at the line. The start's lateral offset fades out over
/// `LANE_MERGE_S` (a lane change's over `LANE_CHANGE_S`) as `fade`
/// says. Heading and curvature follow the positions; curvature is clamped
/// to κ_max. `dims` is (K, T).
pub fn lane_follow_samples(
    init: &AgentInit,
    p: &ModelParams,
    paths: &LanePaths<'_>,
    dims: (usize, usize),
    (n, fade): (usize, Fade),
    block: &mut [f32],
) {
    let (k, t) = dims;
    let LanePaths {
        branches,
        offsets,
        merge_s,
        limit,
        stop_at,
    } = *paths;
    let nb = branches.iter().filter(|b| b.0.len() >= 2).count();
    if n == 0 || nb == 0 {
        return;
    }
    let [x, y, cc, ss, vv, hh, aa, kap] = channels_mut(block, k * t);
    let dt = p.model.dt;
    let per_branch = n.div_ceil(nb);
    let (lo, hi) = if init.speed < STANDING_SPEED {
        (0.0, LANE_ACCEL[1])
    } else {
        (LANE_ACCEL[0], LANE_ACCEL[1])
    };
    let mut bi = 0usize;
    for j in 0..n {
        // Next usable branch, round robin.
        let (pts, cum, offset0, merge) = loop {
            let at = bi % branches.len();
            let b = branches[at];
            bi += 1;
            if b.0.len() >= 2 {
                break (b.0, b.1, offsets[at], merge_s[at]);
            }
        };
        let (amp, u0) = match fade {
            Fade::Restart => (offset0, 0.0),
            Fade::Continue => {
                let (_, dir) = crate::map::point_at(pts, cum, 0.0);
                let (sn, cs) = init.heading.sin_cos();
                // Lateral rate along the path's left normal.
                let rate = init.speed.max(0.0) * (dir.x * sn - dir.y * cs);
                fade_phase(offset0, rate, merge)
            }
        };
        let q = j / nb;
        // Target-speed profiles first (q even), constant accelerations
        // between them.
        let n_target = if limit.is_finite() { per_branch / 2 } else { 0 };
        // Fractions of the limit, or of the agent's speed when it drives
        // faster (the first target then keeps its speed).
        let top = limit.max(init.speed);
        let target = (q % 2 == 0 && q / 2 < n_target).then(|| {
            let i = (q / 2) as f32 / (n_target.max(2) - 1) as f32;
            top * (LANE_TARGETS[0] - i * (LANE_TARGETS[0] - LANE_TARGETS[4]))
        });
        let n_const = (per_branch - n_target).max(1);
        let qc = if target.is_some() {
            0
        } else {
            q - (q / 2 + 1).min(n_target)
        };
        let accel = lo + (hi - lo) * (qc as f32 + 0.5) / n_const as f32;
        // The lowest target becomes a stop at the line: the constant
        // deceleration that stops a metre short of it (at most a hard stop).
        let last_target = n_target >= 2 && q % 2 == 0 && q / 2 == n_target - 1;
        let stop_decel = stop_at.filter(|_| last_target).map(|d| {
            let v0 = init.speed.max(0.0);
            (v0 * v0 / (2.0 * (d - 1.0).max(0.5))).min(HARD_DECEL.abs())
        });
        let sample = k - n + j;
        let (mut v, mut s) = (init.speed.max(0.0), 0.0f32);
        let (mut px, mut py) = (init.x, init.y);
        let mut h = init.heading;
        for step in 0..t {
            let v1 = match (stop_decel, target) {
                (Some(b), _) => (v - b * dt).max(0.0),
                (None, Some(vt)) => toward(v, vt, dt),
                (None, None) => (v + accel * dt).max(0.0),
            };
            let a_eff = (v1 - v) / dt;
            s += 0.5 * (v + v1) * dt;
            v = v1;
            let time = dt * (step + 1) as f32;
            let u = (u0 + time / merge).min(1.0);
            let e = amp * (1.0 - smoothstep(u));
            let (c, dir) = crate::map::point_at(pts, cum, s);
            let q = c + glam::Vec2::new(-dir.y, dir.x) * e;
            let (h_new, kappa) =
                crate::math::step_heading(h, q.x - px, q.y - py, p.model.kappa_max);
            h = h_new;
            (px, py) = (q.x, q.y);
            let i = step * k + sample;
            x[i] = px;
            y[i] = py;
            let (sn, cs) = h.sin_cos();
            cc[i] = cs;
            ss[i] = sn;
            vv[i] = v;
            hh[i] = h;
            aa[i] = a_eff;
            kap[i] = kappa;
        }
    }
}

/// Seed of node `n`'s stream.
pub fn node_seed(seed: u64, n: usize) -> u64 {
    splitmix64(seed ^ splitmix64(n as u64 + 1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::LANE_MERGE_S;

    fn run(init: AgentInit, k: usize) -> (Samples, ModelParams) {
        let p = ModelParams::default();
        let t = p.model.horizon as usize;
        let mut s = Samples::with_capacity(1, k, t);
        s.reshape(1, k, t);
        sample_node(&init, &p, k, t, node_seed(1, 0), s.block_mut(0));
        (s, p)
    }

    #[test]
    fn fixed_samples_and_bounds() {
        let init = AgentInit {
            speed: 20.0,
            length: 4.5,
            width: 2.0,
            ..Default::default()
        };
        let (s, p) = run(init, 100);
        let n = s.node(0);
        let last = (n.t - 1) * n.k;
        // Keep speed: 20 m/s for 3 s along +x.
        assert!((n.x[last] - 60.0).abs() < 1e-3 && n.y[last].abs() < 1e-4);
        assert!((n.v[last] - 20.0).abs() < 1e-5);
        // Comfortable stop reaches 20 - 9 = 11 m/s; hard stop 20 - 18 = 2 m/s.
        assert!((n.v[last + 1] - 11.0).abs() < 1e-4);
        assert!((n.v[last + 2] - 2.0).abs() < 1e-4);
        for i in 0..n.k * n.t {
            assert!(n.v[i] >= 0.0);
            let vm = n.v[i];
            let a = p.model.a_lat_max;
            assert!(
                n.curv[i].abs() <= kappa_bound(&p, vm * 0.5, a).max(kappa_bound(&p, vm, a)) + 1e-6
            );
            assert!(((n.c[i] * n.c[i] + n.s[i] * n.s[i]) - 1.0).abs() < 1e-4);
        }
        // Lateral spread is bounded by the lateral-acceleration cap (about
        // 0.5·4·3² = 18 m for small heading changes, a bit more on arcs).
        let max_y = (0..n.k).map(|j| n.y[last + j].abs()).fold(0.0, f32::max);
        assert!(max_y < 22.0, "{max_y}");
        assert!(max_y > 1.0, "samples should spread sideways: {max_y}");
    }

    /// An actor turning at 0.8 rad/s at 16.5 m/s (13.2 m/s² lateral, a
    /// car on a 20 m ring) keeps a sample 0 on its circle: the turn rate
    /// it shows is not cut to the model's 4 m/s²; the ego's is.
    #[test]
    fn observed_turn_is_continued() {
        let (v, w) = (16.5f32, 0.8f32);
        let init = AgentInit {
            speed: v,
            yaw_rate: w,
            length: 4.5,
            width: 2.0,
            follows_observed: true,
            ..Default::default()
        };
        let (s, p) = run(init, 32);
        let n = s.node(0);
        let r = v / w;
        for step in 0..n.t {
            let time = p.model.dt * (step + 1) as f32;
            // The circle through the origin with centre (0, r).
            let (ex, ey) = (r * (w * time).sin(), r * (1.0 - (w * time).cos()));
            let i = step * n.k;
            let d = ((n.x[i] - ex).powi(2) + (n.y[i] - ey).powi(2)).sqrt();
            assert!(d < 0.05, "step {step}: {d} m off the circle");
        }
        // Some samples turn harder than the observed turn (the margin).
        let max_k = (0..n.k * n.t).map(|i| n.curv[i]).fold(0.0, f32::max);
        assert!(max_k > 1.01 * w / v, "{max_k}");
        // The ego's samples keep to a_lat_max whatever it does now.
        let (s, p) = run(
            AgentInit {
                follows_observed: false,
                ..init
            },
            32,
        );
        let n = s.node(0);
        for i in 0..n.k * n.t {
            let lat = n.v[i] * n.v[i] * n.curv[i].abs();
            assert!(
                lat <= p.model.a_lat_max * 1.25 + 1e-3,
                "ego sample at {lat} m/s²"
            );
        }
    }

    #[test]
    fn standing_agent_draws_accelerations() {
        let init = AgentInit {
            speed: 0.0,
            length: 4.5,
            width: 2.0,
            ..Default::default()
        };
        let (s, _) = run(init, 50);
        let n = s.node(0);
        let last = (n.t - 1) * n.k;
        let moving = (3..n.k).filter(|&j| n.v[last + j] > 0.5).count();
        assert!(moving >= 40, "{moving}");
    }

    #[test]
    fn same_seed_same_samples() {
        let init = AgentInit {
            speed: 12.0,
            yaw_rate: 0.1,
            length: 4.5,
            width: 2.0,
            ..Default::default()
        };
        let (a, _) = run(init, 60);
        let (b, _) = run(init, 60);
        assert_eq!(a.node(0).x, b.node(0).x);
    }

    #[test]
    fn fade_phase_inverts_the_smoothstep() {
        // A point on the fade A(1 − S(u)) with its rate −A·S'(u)/T, S'(u)
        // by a central difference: the phase and amplitude come back.
        let (a, t) = (-3.0f32, 2.5f32);
        for i in 0..=14 {
            let u = i as f32 * 0.05;
            let h = 1e-3;
            let ds = (smoothstep(u + h) - smoothstep(u - h)) / (2.0 * h);
            let (e, rate) = (a * (1.0 - smoothstep(u)), -a * ds / t);
            let (amp, u0) = fade_phase(e, rate, t);
            assert!((u0 - u).abs() < 2e-3, "u {u}: {u0}");
            assert!((amp - a).abs() < 1e-2, "u {u}: {amp}");
        }
        // Rates away from the path, or none, start the fade afresh; fast
        // rates towards it enter no later than FADE_MAX_PHASE.
        assert_eq!(fade_phase(1.0, 0.5, 2.0), (1.0, 0.0));
        assert_eq!(fade_phase(1.0, 0.0, 2.0), (1.0, 0.0));
        assert_eq!(fade_phase(1.0, -100.0, 2.0).1, FADE_MAX_PHASE);
        assert_eq!(fade_phase(0.0, -1.0, 2.0), (0.0, 0.0));
    }

    /// Closed loop on a straight lane along +x: the agent starts 2 m left
    /// of it, samples, executes the first step of its last lane-following
    /// sample, samples again from there. Returns its offset after `steps`.
    fn offset_after(fade: Fade, steps: usize) -> f32 {
        let p = ModelParams::default();
        let (k, t) = (8usize, p.model.horizon as usize);
        let mut block = vec![0.0f32; CHANNELS * k * t];
        let mut init = AgentInit {
            y: 2.0,
            speed: 10.0,
            length: 4.5,
            width: 2.0,
            ..Default::default()
        };
        for _ in 0..steps {
            let pts = [
                glam::Vec2::new(init.x, 0.0),
                glam::Vec2::new(init.x + 200.0, 0.0),
            ];
            let cum = [0.0, 200.0];
            let br = [(&pts[..], &cum[..])];
            let paths = LanePaths {
                branches: &br,
                offsets: &[init.y],
                merge_s: &[LANE_MERGE_S],
                limit: 10.0,
                stop_at: None,
            };
            lane_follow_samples(&init, &p, &paths, (k, t), (1, fade), &mut block);
            let v = view(&block, k, t);
            let j = k - 1;
            (init.x, init.y, init.heading, init.speed) = (v.x[j], v.y[j], v.heading[j], v.v[j]);
        }
        init.y
    }

    #[test]
    fn continued_fade_completes_in_closed_loop() {
        let steps = (LANE_MERGE_S / ModelParams::default().model.dt) as usize + 5;
        // Each replanning restarts the smoothstep at zero slope: the offset
        // barely shrinks.
        let restart = offset_after(Fade::Restart, steps);
        assert!(restart > 1.5, "{restart}");
        // Continued from the executed phase, it is gone within the fade
        // time (plus the half-step lag of the heading-derived rate).
        let cont = offset_after(Fade::Continue, steps);
        assert!(cont.abs() < 0.1, "{cont}");
    }
}
