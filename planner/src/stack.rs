//! The stack's own predictions as samples of the joint model
//! (docs/design.md, "Predictions from the stack").
//!
//! A snapshot may carry, per actor, up to six predicted trajectories
//! (modes) with probabilities and optional per-point standard deviations.
//! [`StackModes::read`] resamples them onto the plan's time grid in the
//! planning frame; [`StackModes::fill`] writes them, and jittered copies
//! within their uncertainty, into slots of the actor's sample block just
//! before its lane-following samples. Those samples then take part in the
//! unaries, interactions, LBP and the objectives like any other; in their
//! unary the mode's probability stands in for the planner's motion model
//! ([`weigh`]). Modes with probability 0 take no slot, so they change
//! nothing.

use crate::geometry::Frame;
use crate::sampler::AgentInit;
use glam::Vec2;
use rp_proto::{PredictedMode, MAX_PREDICTED_MODES, MAX_WAYPOINTS};

/// Share of an actor's K samples the stack's modes may take (a quarter
/// displaced too many of the planner's own samples: docs/history/safety.md).
pub const STACK_SHARE: f32 = 0.125;

/// One mode on the plan's grid, planning frame.
#[derive(Debug, Clone, Copy)]
pub struct StackMode {
    /// Index of the mode among its actor's modes on the wire.
    pub index: u8,
    /// Its probability.
    pub probability: f32,
    /// Position at plan steps 1..=T.
    pub points: [Vec2; MAX_WAYPOINTS],
    /// Position standard deviation at those steps, m (0 without).
    pub std: [f32; MAX_WAYPOINTS],
    /// Whether the sender gave standard deviations.
    pub has_std: bool,
}

impl Default for StackMode {
    fn default() -> Self {
        StackMode {
            index: 0,
            probability: 0.0,
            points: [Vec2::ZERO; MAX_WAYPOINTS],
            std: [0.0; MAX_WAYPOINTS],
            has_std: false,
        }
    }
}

/// Where one sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Origin {
    /// 0: the planner's own sampler; m + 1: the stack's mode m (its index
    /// among the actor's modes on the wire).
    pub mode: u8,
    /// The mode's probability (0 for own samples).
    pub probability: f32,
}

/// The request's stack modes, grouped by node (preallocated).
#[derive(Debug, Clone)]
pub struct StackModes {
    modes: Vec<StackMode>,
    /// Per node: range of `modes`.
    ranges: Vec<(usize, usize)>,
}

impl Default for StackModes {
    fn default() -> Self {
        Self::new()
    }
}

impl StackModes {
    /// Storage for the wire capacities.
    pub fn new() -> StackModes {
        StackModes {
            modes: Vec::with_capacity(MAX_PREDICTED_MODES),
            ranges: Vec::with_capacity(rp_proto::MAX_ACTORS + 1),
        }
    }

    /// Reads the snapshot's modes of `nodes` agents: resampled at times
    /// (s + 1)·dt, s < T, linearly in time from the actor's present
    /// position, extrapolated past the last point at its last velocity.
    /// Modes of probability 0 are left out.
    pub fn read(
        &mut self,
        modes: &[PredictedMode],
        inits: &[AgentInit],
        frame: &Frame,
        dt: f32,
        horizon: usize,
    ) {
        self.modes.clear();
        self.ranges.clear();
        self.ranges.resize(inits.len(), (0, 0));
        let t = horizon.min(MAX_WAYPOINTS);
        // Modes arrive in any order: gather node by node.
        for (node, init) in inits.iter().enumerate().skip(1) {
            let start = self.modes.len();
            let mut index = 0u8;
            for m in modes.iter().filter(|m| m.actor as usize + 1 == node) {
                let this = index;
                index = index.saturating_add(1);
                if m.probability <= 0.0 {
                    continue;
                }
                let n = (m.num_points as usize).clamp(1, MAX_WAYPOINTS);
                let pts: [Vec2; MAX_WAYPOINTS] = std::array::from_fn(|j| {
                    let p = m.points[j.min(n - 1)];
                    frame.to_local(Vec2::new(p.x, p.y))
                });
                let mut sm = StackMode {
                    index: this,
                    probability: m.probability,
                    has_std: m.has_std == 1,
                    ..StackMode::default()
                };
                let here = Vec2::new(init.x, init.y);
                let md = m.dt.max(1e-3);
                for s in 0..t {
                    let tq = (s + 1) as f32 * dt;
                    // Mode point j is at time (j + 1)·md; "point −1" is now.
                    let u = tq / md - 1.0;
                    let (p, sd) = if u < 0.0 {
                        let w = tq / md;
                        let s0 = if sm.has_std { m.std[0] } else { 0.0 };
                        (here + (pts[0] - here) * w, s0 * w)
                    } else if (u as usize) + 1 < n {
                        let j = u as usize;
                        let w = u - j as f32;
                        let sd = if sm.has_std {
                            m.std[j] + (m.std[j + 1] - m.std[j]) * w
                        } else {
                            0.0
                        };
                        (pts[j] + (pts[j + 1] - pts[j]) * w, sd)
                    } else {
                        let last = pts[n - 1];
                        let before = if n >= 2 { pts[n - 2] } else { here };
                        let vel = (last - before) / md;
                        let extra = (u - (n - 1) as f32) * md;
                        let sd = if sm.has_std { m.std[n - 1] } else { 0.0 };
                        (last + vel * extra, sd)
                    };
                    sm.points[s] = p;
                    sm.std[s] = sd;
                }
                self.modes.push(sm);
            }
            // Most probable first (they get slots first).
            self.modes[start..].sort_unstable_by(|a, b| {
                b.probability
                    .total_cmp(&a.probability)
                    .then(a.index.cmp(&b.index))
            });
            self.ranges[node] = (start, self.modes.len());
        }
    }

    /// The modes of node `n`.
    pub fn of(&self, n: usize) -> &[StackMode] {
        let (a, b) = self.ranges.get(n).copied().unwrap_or((0, 0));
        &self.modes[a..b]
    }
}

/// Slots of an actor's K samples the stack's modes take: `(first slot,
/// copies per mode, modes placed)`. At most [`STACK_SHARE`] of K (and
/// never the fixed samples 0–2 or the `n_lane` lane-following samples at
/// the end): one slot per mode, most probable first, and when every mode
/// carries standard deviations the remaining share as jittered copies.
pub fn slots(k: usize, n_lane: usize, modes: &[StackMode]) -> (usize, usize, usize) {
    let free = k.saturating_sub(3 + n_lane);
    let budget = ((k as f32 * STACK_SHARE) as usize).min(free);
    let placed = modes.len().min(budget);
    if placed == 0 {
        return (0, 0, 0);
    }
    let copies = if modes.iter().all(|m| m.has_std) {
        budget / placed
    } else {
        1
    };
    (k - n_lane - copies * placed, copies, placed)
}

/// The j-th jitter offset (longitudinal, lateral) in standard deviations:
/// copy 0 is the mode itself; later copies walk a deterministic spread.
fn jitter(j: usize) -> (f32, f32) {
    const OFFSETS: [(f32, f32); 8] = [
        (0.0, 0.0),
        (1.0, 0.0),
        (-1.0, 0.0),
        (0.0, 1.0),
        (0.0, -1.0),
        (0.7, 0.7),
        (-0.7, -0.7),
        (0.7, -0.7),
    ];
    let (a, b) = OFFSETS[j % OFFSETS.len()];
    let scale = 1.0 + (j / OFFSETS.len()) as f32 * 0.5;
    (a * scale, b * scale)
}

/// A node's sample block (`k` samples, `t` steps of `dt` s, channels as
/// the sampler's) and the origin of each of its slots (len K): where
/// [`fill`] writes the modes.
pub struct NodeBlock<'a> {
    /// Samples per node, K.
    pub k: usize,
    /// Steps, T.
    pub t: usize,
    /// Step, s.
    pub dt: f32,
    /// The sample block.
    pub block: &'a mut [f32],
    /// Per slot, which mode it holds (if any).
    pub origin: &'a mut [Origin],
}

/// Writes the node's modes into its sample block and records each slot's
/// origin. `init` is the actor's start state.
pub fn fill(init: &AgentInit, modes: &[StackMode], n_lane: usize, out: NodeBlock<'_>) {
    let NodeBlock {
        k,
        t,
        dt,
        block,
        origin,
    } = out;
    for o in origin.iter_mut() {
        *o = Origin::default();
    }
    let (first, copies, placed) = slots(k, n_lane, modes);
    if placed == 0 {
        return;
    }
    let m = k * t;
    let [x, y, cc, ss, vv, hh, aa, kap] = crate::sampler::channels_mut(block, m);
    for (mi, mode) in modes.iter().take(placed).enumerate() {
        for c in 0..copies {
            let a = first + mi * copies + c;
            if a >= k {
                break;
            }
            origin[a] = Origin {
                mode: mode.index + 1,
                probability: mode.probability,
            };
            let (zl, zn) = jitter(c);
            let mut prev = Vec2::new(init.x, init.y);
            let (mut h, mut v_prev) = (init.heading, init.speed.max(0.0));
            for s in 0..t {
                let p = mode.points[s];
                let nxt = mode.points[(s + 1).min(t - 1)];
                let tangent = (nxt - p)
                    .try_normalize()
                    .unwrap_or(Vec2::new(h.cos(), h.sin()));
                let normal = Vec2::new(-tangent.y, tangent.x);
                let q = p + (tangent * zl + normal * zn) * mode.std[s];
                let d = q - prev;
                let len = d.length();
                let h_new = if len > 1e-3 {
                    h + crate::math::wrap_angle(d.y.atan2(d.x) - h)
                } else {
                    h
                };
                let v = len / dt;
                let i = s * k + a;
                x[i] = q.x;
                y[i] = q.y;
                cc[i] = h_new.cos();
                ss[i] = h_new.sin();
                vv[i] = v;
                hh[i] = h_new;
                aa[i] = (v - v_prev) / dt;
                kap[i] = if len > 1e-3 { (h_new - h) / len } else { 0.0 };
                prev = q;
                h = h_new;
                v_prev = v;
            }
        }
    }
}

/// The unaries of a node's stack samples, as a mixture of proposals: the
/// stack's mode m holds prior mass p(m)^w_pred (split evenly among its
/// copies), the planner's own samples together hold 1 − Σ p(m) (at least
/// `own_share_min`), shared among them by their motion energies. A
/// stack sample's motion energy (the planner's motion model, which a
/// predictor's mode is there to overrule) is replaced by that prior; its
/// map, obstacle and interaction terms stay, so both kinds are judged
/// alike there. Own samples are unchanged. `motion`: per sample, its
/// motion energy ([`crate::energy::UnaryFeatures::motion_energy`]).
pub fn weigh(
    unary: &mut [f32],
    motion: &[f32],
    origin: &[Origin],
    w_pred: f32,
    own_share_min: f32,
) {
    let own = motion.iter().zip(origin).filter(|(_, o)| o.mode == 0);
    let lo = own.clone().map(|(&m, _)| m).fold(f32::INFINITY, f32::min);
    // ln Σ_own exp(−motion), stably.
    let lse = if lo.is_finite() {
        -lo + own.map(|(&m, _)| (lo - m).exp()).sum::<f32>().ln()
    } else {
        0.0
    };
    let mut total = 0.0f32;
    let mut seen = [false; 256];
    for o in origin.iter().filter(|o| o.mode > 0) {
        if !seen[o.mode as usize] {
            seen[o.mode as usize] = true;
            total += o.probability;
        }
    }
    let own_share = (1.0 - total).max(own_share_min).max(1e-6);
    for a in 0..unary.len().min(origin.len()) {
        let o = origin[a];
        if o.mode == 0 {
            continue;
        }
        let copies = origin.iter().filter(|x| x.mode == o.mode).count().max(1);
        unary[a] +=
            -motion[a] - lse + own_share.ln() - w_pred * o.probability.ln() + (copies as f32).ln();
    }
}
