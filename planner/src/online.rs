//! Online calibration: per track of one client's snapshot stream, how far
//! the actor responds to the ego and how far its motion surprises the
//! model, learned from what it did after each plan.
//!
//! After a reactive plan the engine stores, per actor with an ego edge,
//! the moments of two predictions of its position [`LOOKAHEAD_S`] ahead:
//! the conditional p(y_i | y_0 = chosen) (it responds to the plan) and the
//! cavity (it ignores the ego), and its belief. When a later snapshot
//! shows the actor at that time, and the ego where that plan put it (so
//! the plan was the one driven, within [`EGO_EXECUTED_M`]), the observed
//! position updates:
//!
//! * **responsiveness** ρ, the probability that the actor follows the
//!   conditional rather than the cavity: a posterior over ρ on a grid of
//!   [`GRID`] values under the mixture likelihood ρ·L_cond + (1 − ρ)·L_cav
//!   (Gaussian in 2-D around each prediction's mean). An observation the
//!   two predictions explain equally well leaves the posterior as it was,
//!   so only interaction teaches; each observation counts with the share
//!   of a second it covers (overlapping windows are not independent), and
//!   the evidence decays toward the prior with a half-life of
//!   [`HALF_LIFE_S`]. The reactive objective takes 1 − E\[ρ\] of the
//!   actor's expected interaction under its cavity.
//! * **surprise**, an exponential moving average of the squared
//!   normalised error of the belief's prediction (2 for a calibrated
//!   Gaussian); while it is above 2 the actor's unary is divided by a
//!   temperature, so its predictions spread.
//!
//! Fixed capacity ([`MAX_TRACKS`] tracks × [`PENDING`] predictions), no
//! allocation after construction, deterministic for a given snapshot
//! stream. Everything resets when the episode id changes, when time runs
//! backwards or jumps by more than [`GAP_S`]; a track resets when its id
//! was not seen for [`GAP_S`].

use glam::Vec2;
use rp_proto::{SceneSnapshot, MAX_ACTORS};
use serde::{Deserialize, Serialize};

/// Tracks kept per stream: every actor of a snapshot and as many lost ones.
pub const MAX_TRACKS: usize = 2 * MAX_ACTORS;
/// Predictions awaiting their observation per track (2 s at 20 Hz).
pub const PENDING: usize = 40;
/// How far ahead a stored prediction looks, s.
pub const LOOKAHEAD_S: f32 = 2.0;
/// An observation within this of a prediction's time evaluates it, s.
pub const MATCH_S: f32 = 0.06;
/// A time jump (or a track unseen for this long) resets, s.
pub const GAP_S: f32 = 1.0;
/// Half-life of the evidence about responsiveness, s.
pub const HALF_LIFE_S: f32 = 10.0;
/// A prediction is tested only if the ego ended within this of where the
/// plan it was made under put it, m.
pub const EGO_EXECUTED_M: f32 = 1.5;
/// Position noise added to each prediction's variance, m (per axis).
pub const POSITION_SIGMA_M: f32 = 0.5;
/// Grid of the responsiveness posterior: ρ = (g + 0.5) / GRID.
pub const GRID: usize = 10;
/// Prior strength of the responsiveness posterior (Beta a + b).
pub const PRIOR_STRENGTH: f32 = 2.0;
/// Time constant of the surprise average, s.
pub const SURPRISE_TAU_S: f32 = 1.0;
/// Log-likelihood ratio of conditional and cavity from which an
/// observation counts as a full telling one for `evidence_s`, nats.
pub const TELLING_NATS: f32 = 2.0;
/// Largest temperature on a surprising actor's unary.
pub const MAX_TEMPERATURE: f32 = 3.0;

/// Model parameters of the online calibration (`ModelParams::online`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnlineParams {
    /// Whether the engine learns and uses per-track estimates when the
    /// caller keeps a stream state (the daemon per client, the simulator
    /// per episode); default false (docs/history/online.md: on the validation
    /// sets it has not yet paid).
    pub enabled: bool,
    /// Prior mean of an actor's responsiveness ρ before it has shown
    /// any, in (0, 1); default 0.5.
    pub prior_responds: f32,
    /// Whether a surprising actor's unary gets a temperature; default true.
    pub temperature: bool,
}

impl Default for OnlineParams {
    fn default() -> Self {
        OnlineParams {
            enabled: false,
            prior_responds: 0.5,
            temperature: true,
        }
    }
}

impl OnlineParams {
    /// The first invalid field, as (name, problem).
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        if !(self.prior_responds > 0.0 && self.prior_responds < 1.0) {
            return Err(("online.prior_responds", "must be in (0, 1)"));
        }
        Ok(())
    }
}

/// Mean and isotropic variance (per axis) of a predicted position.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Moments {
    /// Mean, world frame, m.
    pub mean: Vec2,
    /// Variance per axis, m².
    pub var: f32,
}

impl Moments {
    const ZERO: Moments = Moments {
        mean: Vec2::ZERO,
        var: 0.0,
    };

    /// The moments of the points `(xs[b], ys[b])` under weights `p`.
    pub fn of(p: &[f32], xs: impl Fn(usize) -> Vec2) -> Moments {
        let mut w = 0.0f64;
        let (mut mx, mut my) = (0.0f64, 0.0f64);
        for (b, &q) in p.iter().enumerate() {
            let x = xs(b);
            w += q as f64;
            mx += q as f64 * x.x as f64;
            my += q as f64 * x.y as f64;
        }
        if w <= 0.0 {
            return Moments::default();
        }
        let (mx, my) = (mx / w, my / w);
        let mut v = 0.0f64;
        for (b, &q) in p.iter().enumerate() {
            let x = xs(b);
            let (dx, dy) = (x.x as f64 - mx, x.y as f64 - my);
            v += q as f64 * (dx * dx + dy * dy);
        }
        Moments {
            mean: Vec2::new(mx as f32, my as f32),
            var: (0.5 * v / w) as f32,
        }
    }

    /// ln N(o; mean, (var + σ²)·I) in 2-D, and the squared normalised
    /// error |o − mean|² / (var + σ²).
    fn log_density(&self, o: Vec2) -> (f32, f32) {
        let v = self.var + POSITION_SIGMA_M * POSITION_SIGMA_M;
        let z2 = (o - self.mean).length_squared() / v;
        (-0.5 * z2 - (std::f32::consts::TAU * v).ln(), z2)
    }
}

/// What the engine predicted for one actor after a plan.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Prediction {
    /// Where the chosen plan puts the ego at that time, world frame, m:
    /// the conditional is tested only if the ego got there.
    pub ego_at: Vec2,
    /// Its position under p(y_i | y_0 = chosen).
    pub conditional: Moments,
    /// Its position under its cavity distribution (ignoring the ego).
    pub cavity: Moments,
    /// Its position under its belief b_i.
    pub belief: Moments,
}

#[derive(Debug, Clone, Copy, Default)]
struct Pending {
    /// Scene time the prediction is for, ns (0: slot empty).
    at_ns: u64,
    prediction: Prediction,
}

impl Pending {
    const NONE: Pending = Pending {
        at_ns: 0,
        prediction: Prediction {
            ego_at: Vec2::ZERO,
            conditional: Moments::ZERO,
            cavity: Moments::ZERO,
            belief: Moments::ZERO,
        },
    };
}

/// The estimates of one track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackEstimate {
    /// E\[ρ\]: probability that the actor follows the ego-conditioned
    /// prediction rather than ignoring the ego.
    pub responds: f32,
    /// Seconds of telling observations behind the posterior (ones the
    /// conditional and the cavity explain differently), after decay.
    pub evidence_s: f32,
    /// Average squared normalised error of its belief's prediction.
    pub surprise: f32,
    /// Temperature its unary is divided by (1: none).
    pub temperature: f32,
}

/// Telling evidence at which the objective follows the posterior halfway
/// (seconds of `evidence_s`).
pub const TRUST_HALF_EVIDENCE_S: f32 = 1.0;

impl TrackEstimate {
    /// The share of this actor's expected interaction the reactive
    /// objective takes under its cavity: 1 − E\[ρ\], weighted by how much
    /// telling evidence stands behind it (0 without any, so an actor the
    /// stream has not yet seen interact is planned as the model alone
    /// says).
    pub fn cavity_share(&self) -> f32 {
        let w = self.evidence_s / (self.evidence_s + TRUST_HALF_EVIDENCE_S);
        (1.0 - self.responds) * w
    }
}

#[derive(Debug, Clone, Copy)]
struct Track {
    id: u32,
    live: bool,
    last_seen_ns: u64,
    /// Log posterior over the grid, relative to the prior.
    log_w: [f32; GRID],
    evidence_s: f32,
    surprise: f32,
    /// Scene time of the last prediction evaluated, ns (0: none).
    last_eval_ns: u64,
    pending: [Pending; PENDING],
    /// Next write position in `pending`.
    head: usize,
}

impl Track {
    const EMPTY: Track = Track {
        id: 0,
        live: false,
        last_seen_ns: 0,
        log_w: [0.0; GRID],
        evidence_s: 0.0,
        surprise: SURPRISE_CALIBRATED,
        last_eval_ns: 0,
        pending: [Pending::NONE; PENDING],
        head: 0,
    };
}

/// Squared normalised error of a calibrated 2-D Gaussian, on average.
const SURPRISE_CALIBRATED: f32 = 2.0;

/// Counters of one stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct OnlineSummary {
    /// Live tracks.
    pub tracks: u32,
    /// Mean E\[ρ\] over live tracks with at least 0.5 s of evidence (NaN: none).
    pub mean_responds: f32,
    /// Live tracks with at least 0.5 s of evidence.
    pub calibrated: u32,
    /// Predictions evaluated against an observation.
    pub updates: u64,
    /// Resets of the whole stream (episode change, time jump).
    pub resets: u64,
}

/// The calibration state of one snapshot stream (one client, one episode
/// at a time). Create once, keep it with the stream, pass it to
/// [`crate::Engine::plan_request`] with every snapshot of it.
#[derive(Debug, Clone)]
pub struct OnlineCalibration {
    tracks: [Track; MAX_TRACKS],
    episode: u64,
    last_ns: u64,
    started: bool,
    updates: u64,
    resets: u64,
    prior: [f32; GRID],
    prior_responds: f32,
}

impl Default for OnlineCalibration {
    fn default() -> Self {
        Self::new()
    }
}

/// The scene time of a snapshot, ns: its own clock if given, else the stamp.
pub fn scene_time_ns(snap: &SceneSnapshot) -> u64 {
    if snap.header.scene_time_ns != 0 {
        snap.header.scene_time_ns
    } else {
        snap.header.stamp_ns
    }
}

fn secs(ns: i128) -> f32 {
    (ns as f64 * 1e-9) as f32
}

impl OnlineCalibration {
    /// An empty state (every track at the prior).
    pub fn new() -> OnlineCalibration {
        let mut c = OnlineCalibration {
            tracks: [Track::EMPTY; MAX_TRACKS],
            episode: 0,
            last_ns: 0,
            started: false,
            updates: 0,
            resets: 0,
            prior: [0.0; GRID],
            prior_responds: f32::NAN,
        };
        c.set_prior(OnlineParams::default().prior_responds);
        c
    }

    /// Grid value g of ρ.
    pub fn rho(g: usize) -> f32 {
        (g as f32 + 0.5) / GRID as f32
    }

    fn set_prior(&mut self, m: f32) {
        if m == self.prior_responds {
            return;
        }
        self.prior_responds = m;
        let (a, b) = (PRIOR_STRENGTH * m, PRIOR_STRENGTH * (1.0 - m));
        for g in 0..GRID {
            let r = Self::rho(g);
            self.prior[g] = (a - 1.0) * r.ln() + (b - 1.0) * (1.0 - r).ln();
        }
    }

    /// Forgets everything (a new stream).
    pub fn reset(&mut self) {
        for t in &mut self.tracks {
            *t = Track::EMPTY;
        }
        self.started = false;
    }

    /// Reads a snapshot before it is planned: resets on a new episode or a
    /// time jump, evaluates the stored predictions that fall due at the
    /// actors' latest poses, and marks the tracks seen.
    pub fn observe(&mut self, snap: &SceneSnapshot, p: &OnlineParams) {
        self.set_prior(p.prior_responds);
        let now = scene_time_ns(snap);
        let jumped = self.started
            && (now < self.last_ns || secs(now as i128 - self.last_ns as i128) > GAP_S);
        if self.started && (snap.header.episode != self.episode || jumped) {
            self.reset();
            self.resets += 1;
        }
        self.started = true;
        self.episode = snap.header.episode;
        self.last_ns = now;
        // Tracks unseen for the gap are lost.
        for t in &mut self.tracks {
            if t.live && secs(now as i128 - t.last_seen_ns as i128) > GAP_S {
                *t = Track::EMPTY;
            }
        }
        let stamp = snap.header.stamp_ns as i128;
        let ego = {
            let n = (snap.ego.history_len as usize).clamp(1, snap.ego.history.len());
            let p = &snap.ego.history[n - 1];
            Vec2::new(p.x, p.y)
        };
        for a in snap.actors() {
            let n = (a.history_len as usize).clamp(1, a.history.len());
            let pose = &a.history[n - 1];
            // The pose's scene time: the snapshot's less the pose's age.
            let age = (stamp - pose.stamp_ns as i128).max(0);
            let at = (now as i128 - age).max(0) as u64;
            let Some(slot) = self.slot_for(a.id) else {
                continue;
            };
            let t = &mut self.tracks[slot];
            t.last_seen_ns = now;
            let obs = Vec2::new(pose.x, pose.y);
            self.updates += t.evaluate(at, obs, ego);
        }
    }

    /// The slot of track `id`, claiming a free one (or the longest unseen)
    /// for a new id.
    fn slot_for(&mut self, id: u32) -> Option<usize> {
        if let Some(i) = self.tracks.iter().position(|t| t.live && t.id == id) {
            return Some(i);
        }
        let i = match self.tracks.iter().position(|t| !t.live) {
            Some(i) => i,
            None => (0..MAX_TRACKS).min_by_key(|&i| self.tracks[i].last_seen_ns)?,
        };
        self.tracks[i] = Track {
            id,
            live: true,
            ..Track::EMPTY
        };
        Some(i)
    }

    /// Stores what the engine predicted for track `id` at scene time
    /// `at_ns` (a plan's scene time + [`LOOKAHEAD_S`]).
    pub fn record(&mut self, id: u32, at_ns: u64, prediction: Prediction) {
        let Some(i) = self.tracks.iter().position(|t| t.live && t.id == id) else {
            return;
        };
        let t = &mut self.tracks[i];
        t.pending[t.head] = Pending { at_ns, prediction };
        t.head = (t.head + 1) % PENDING;
    }

    /// The estimates of track `id` (the prior's when it is unknown).
    pub fn estimate(&self, id: u32, p: &OnlineParams) -> TrackEstimate {
        match self.tracks.iter().find(|t| t.live && t.id == id) {
            Some(t) => t.estimate(&self.prior, p),
            None => TrackEstimate {
                responds: posterior_mean(&self.prior, &[0.0; GRID]),
                evidence_s: 0.0,
                surprise: SURPRISE_CALIBRATED,
                temperature: 1.0,
            },
        }
    }

    /// Counters over the stream's live tracks.
    pub fn summary(&self, p: &OnlineParams) -> OnlineSummary {
        let mut s = OnlineSummary {
            updates: self.updates,
            resets: self.resets,
            ..OnlineSummary::default()
        };
        let mut sum = 0.0;
        for t in self.tracks.iter().filter(|t| t.live) {
            s.tracks += 1;
            let e = t.estimate(&self.prior, p);
            if e.evidence_s >= 0.5 {
                s.calibrated += 1;
                sum += e.responds;
            }
        }
        s.mean_responds = if s.calibrated > 0 {
            sum / s.calibrated as f32
        } else {
            f32::NAN
        };
        s
    }
}

fn posterior_mean(prior: &[f32; GRID], log_w: &[f32; GRID]) -> f32 {
    let mut m = f32::NEG_INFINITY;
    for g in 0..GRID {
        m = m.max(prior[g] + log_w[g]);
    }
    let (mut z, mut r) = (0.0, 0.0);
    for g in 0..GRID {
        let w = (prior[g] + log_w[g] - m).exp();
        z += w;
        r += w * OnlineCalibration::rho(g);
    }
    r / z
}

impl Track {
    /// Evaluates the pending predictions due at `at` against `obs`;
    /// returns how many were.
    fn evaluate(&mut self, at: u64, obs: Vec2, ego: Vec2) -> u64 {
        let mut n = 0;
        // Oldest first: the ring from `head`.
        for s in 0..PENDING {
            let i = (self.head + s) % PENDING;
            let pend = self.pending[i];
            if pend.at_ns == 0 {
                continue;
            }
            let dt = secs(at as i128 - pend.at_ns as i128);
            if dt < -MATCH_S {
                continue; // not due yet
            }
            self.pending[i].at_ns = 0;
            if dt > MATCH_S {
                continue; // missed
            }
            if (ego - pend.prediction.ego_at).length() > EGO_EXECUTED_M {
                continue; // the ego did not drive that plan: nothing to test
            }
            self.update(pend, obs);
            n += 1;
        }
        n
    }

    fn update(&mut self, pend: Pending, obs: Vec2) {
        // The share of a second this observation covers beyond the last.
        let weight = if self.last_eval_ns == 0 {
            1.0
        } else {
            (secs(pend.at_ns as i128 - self.last_eval_ns as i128) / LOOKAHEAD_S).clamp(0.0, 1.0)
        };
        let elapsed = if self.last_eval_ns == 0 {
            0.0
        } else {
            secs(pend.at_ns as i128 - self.last_eval_ns as i128).max(0.0)
        };
        self.last_eval_ns = pend.at_ns;
        let decay = 0.5f32.powf(elapsed / HALF_LIFE_S);
        let (lc, _) = pend.prediction.conditional.log_density(obs);
        let (ln, _) = pend.prediction.cavity.log_density(obs);
        let m = lc.max(ln);
        let (ec, en) = ((lc - m).exp(), (ln - m).exp());
        let mut top = f32::NEG_INFINITY;
        for g in 0..GRID {
            let r = OnlineCalibration::rho(g);
            let l = (r * ec + (1.0 - r) * en).max(1e-30).ln();
            self.log_w[g] = decay * self.log_w[g] + weight * l;
            top = top.max(self.log_w[g]);
        }
        for w in &mut self.log_w {
            *w -= top;
        }
        // Seconds of telling observations: where the two predictions
        // differ by at least TELLING_NATS.
        let telling = ((lc - ln).abs() / TELLING_NATS).min(1.0);
        self.evidence_s = decay * self.evidence_s + weight * LOOKAHEAD_S * telling;
        let (_, z2) = pend.prediction.belief.log_density(obs);
        let alpha = 1.0 - (-(weight * LOOKAHEAD_S) / SURPRISE_TAU_S).exp();
        self.surprise += alpha * (z2.min(100.0) - self.surprise);
    }

    fn estimate(&self, prior: &[f32; GRID], p: &OnlineParams) -> TrackEstimate {
        let temperature = if p.temperature {
            (self.surprise / SURPRISE_CALIBRATED)
                .sqrt()
                .clamp(1.0, MAX_TEMPERATURE)
        } else {
            1.0
        };
        TrackEstimate {
            responds: posterior_mean(prior, &self.log_w),
            evidence_s: self.evidence_s,
            surprise: self.surprise,
            temperature,
        }
    }
}
