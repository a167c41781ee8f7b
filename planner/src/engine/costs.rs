//! What each stage costs: per-term models of the work a request asks
//! for, learned online from the stages' measured times.

use crate::params::ModelParams;
use crate::rule::RulePlanner;
use rp_proto::*;

/// Factor applied to every stage-cost estimate before comparing it with
/// the deadline (estimates are running means; the tail is what matters).
pub(super) const ESTIMATE_SAFETY: f64 = 1.5;

/// One stage-cost estimate: a running mean of measurements that relaxes
/// back toward a slow baseline while the stage is not measured.
///
/// A single slow measurement (the process descheduled mid-stage) can raise
/// the mean at most [`Estimate::MAX_GROWTH`]-fold; while the stage is then
/// skipped, the excess over the baseline halves every
/// [`Estimate::HALF_LIFE_NS`], so the stage is re-probed as soon as its
/// relaxed estimate fits a deadline. The baseline follows the mean down at
/// once and up by only [`Estimate::BASE_RISE`] of the gap per measurement:
/// a host that really became slower raises it within tens of runs (and then
/// stops re-probing a stage that cannot fit); a stall barely moves it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Estimate {
    pub(super) mean: f64,
    pub(super) base: f64,
    /// When `mean` was last measured, ns (monotonic).
    pub(super) at_ns: u64,
}

impl Estimate {
    /// Weight of a new measurement in the mean.
    pub(super) const ALPHA: f64 = 0.3;
    /// Largest factor one measurement may multiply the mean by.
    pub(super) const MAX_GROWTH: f64 = 4.0;
    /// Half-life of the mean's excess over the baseline, ns.
    pub(super) const HALF_LIFE_NS: f64 = 50e6;
    /// Fraction of the gap the baseline rises per measurement.
    pub(super) const BASE_RISE: f64 = 0.02;

    pub(super) const fn new(v: f64) -> Estimate {
        Estimate {
            mean: v,
            base: v,
            at_ns: 0,
        }
    }

    /// The estimate at time `now`.
    pub(super) fn at(&self, now: u64) -> f64 {
        let excess = self.mean - self.base;
        if excess <= 0.0 {
            return self.mean;
        }
        let age = now.saturating_sub(self.at_ns) as f64;
        self.base + excess * (-age / Self::HALF_LIFE_NS).exp2()
    }

    /// Folds in one measurement `x` taken at `now` (ignored unless finite
    /// and > 0).
    pub(super) fn observe(&mut self, x: f64, now: u64) {
        if !(x.is_finite() && x > 0.0) {
            return;
        }
        let cur = self.at(now);
        let x = x.min(cur * Self::MAX_GROWTH);
        self.mean = (1.0 - Self::ALPHA) * cur + Self::ALPHA * x;
        self.base = if self.mean < self.base {
            self.mean
        } else {
            self.base + Self::BASE_RISE * (self.mean - self.base)
        };
        self.at_ns = now;
    }
}

/// An additive cost model: `Σ unit[i] · count[i]` ns, each unit an
/// [`Estimate`] corrected online. Term 0 is the base (its count is never
/// 0); the others are the inputs whose size the base does not see
/// (boundary segments, obstacles, lanes, ...).
#[derive(Debug, Clone, Copy)]
pub(super) struct TermModel<const N: usize> {
    pub(super) unit: [Estimate; N],
}

impl<const N: usize> TermModel<N> {
    pub(super) fn new(units: [f64; N]) -> Self {
        TermModel {
            unit: units.map(Estimate::new),
        }
    }

    /// Predicted cost, ns, of work with `counts` at time `now`.
    pub(super) fn predict(&self, counts: &[f64; N], now: u64) -> f64 {
        self.unit
            .iter()
            .zip(counts)
            .map(|(u, &c)| u.at(now) * c)
            .sum()
    }

    /// Folds in a measurement `m` ns of work with `counts`. Without any
    /// other term the base unit alone learns it. Otherwise what the base
    /// does not explain (at least a tenth of `m`, so that overestimated
    /// terms can fall) is shared by the other terms in proportion to their
    /// predictions: a scene heavy in one input corrects that input's unit.
    pub(super) fn observe(&mut self, m: f64, counts: &[f64; N], now: u64) {
        if !(m.is_finite() && m > 0.0) || counts[0] <= 0.0 {
            return;
        }
        let mut pred = [0.0f64; N];
        for (i, p) in pred.iter_mut().enumerate() {
            *p = self.unit[i].at(now) * counts[i];
        }
        let extra: f64 = pred[1..].iter().sum();
        if extra <= 0.0 {
            self.unit[0].observe(m / counts[0], now);
            return;
        }
        let rest = (m - pred[0]).max(0.1 * m);
        for i in 1..N {
            if counts[i] > 0.0 {
                self.unit[i].observe(rest * pred[i] / extra / counts[i], now);
            }
        }
    }
}

/// What a request's work scales with, read from the validated snapshot
/// and its effective parameters (before the scene is set up).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WorkCounts {
    /// Ego + actors.
    pub nodes: usize,
    /// Samples per node.
    pub k: usize,
    /// Horizon steps.
    pub t: usize,
    /// Rule-planner rollout steps.
    pub t_rule: usize,
    /// Boundary segments (closing segments included).
    pub boundary_segments: usize,
    /// Obstacles.
    pub obstacles: usize,
    /// Lanes.
    pub lanes: usize,
    /// Lane points.
    pub lane_points: usize,
}

impl WorkCounts {
    /// The counts of `snap` planned with `p`.
    pub fn of(snap: &SceneSnapshot, p: &ModelParams) -> WorkCounts {
        let boundary_segments = snap
            .boundaries()
            .iter()
            .map(|b| {
                let n = (b.num_points as usize).min(MAX_BOUNDARY_POINTS);
                n.saturating_sub(1) + usize::from(b.closed == 1 && n >= 3)
            })
            .sum();
        WorkCounts {
            nodes: 1 + snap.actors().len(),
            k: p.model.num_samples as usize,
            t: p.model.horizon as usize,
            t_rule: RulePlanner::rollout_steps(p),
            boundary_segments,
            obstacles: (snap.header.num_obstacles as usize).min(MAX_OBSTACLES),
            lanes: snap.lanes().len(),
            lane_points: snap
                .lanes()
                .iter()
                .map(|l| (l.num_points as usize).min(MAX_LANE_POINTS))
                .sum(),
        }
    }

    /// Node · sample · step units of the sampling and unary passes.
    pub(super) fn units(&self) -> f64 {
        (self.nodes * self.k * self.t) as f64
    }

    /// Counts of [`CostModel::stage0`]: constant, nodes · rollout steps,
    /// boundary segments · rollout steps, lane points · nodes (lane paths
    /// of every agent), obstacles · rollout steps.
    pub(super) fn stage0(&self) -> [f64; 5] {
        let tr = self.t_rule as f64;
        [
            1.0,
            self.nodes as f64 * tr,
            self.boundary_segments as f64 * tr,
            (self.lane_points * self.nodes) as f64,
            self.obstacles as f64 * tr,
        ]
    }

    /// Counts of [`CostModel::unary`] for `nodes` nodes: node·K·T times
    /// 1, boundary segments, obstacles, lanes.
    pub(super) fn unary(&self, nodes: usize) -> [f64; 4] {
        let u = (nodes * self.k * self.t) as f64;
        [
            u,
            u * self.boundary_segments as f64,
            u * self.obstacles as f64,
            u * self.lanes as f64,
        ]
    }

    /// Ego–actor candidate pairs at most, times K².
    pub(super) fn ego_pair_units(&self) -> f64 {
        (self.nodes.saturating_sub(1) * self.k * self.k) as f64
    }

    /// Actor–actor candidate pairs at most, times K².
    pub(super) fn actor_pair_units(&self) -> f64 {
        let a = self.nodes.saturating_sub(1);
        (a * a.saturating_sub(1) / 2 * self.k * self.k) as f64
    }
}

/// Running estimates of stage costs, used to decide what fits the deadline:
/// one model per term of the work (see [`WorkCounts`]), each corrected
/// online from the stage's own measurement.
#[derive(Debug, Clone, Copy)]
pub(super) struct CostModel {
    /// Scene set-up and stage 0 (rule planner), ns, by [`WorkCounts::stage0`].
    pub(super) stage0: TermModel<5>,
    /// Sampling ns per (node · K · T).
    pub(super) sample_per_unit: Estimate,
    /// Unary pass (unaries, safety checks, goal) by [`WorkCounts::unary`].
    pub(super) unary: TermModel<4>,
    /// Pair energies (ego–actor and actor–actor) ns per candidate pair per K².
    pub(super) pair_per_unit: Estimate,
    /// Graph compaction and LBP factors, ns per kept edge per K².
    pub(super) graph_per_unit: Estimate,
    /// Objective + output, ns.
    pub(super) finish_ns: Estimate,
    /// Requests whose stage 1 was skipped because its estimate did not fit.
    pub(super) stage1_skips: u64,
    /// Requests past stage 1 whose stage 2 was skipped for its estimate.
    pub(super) stage2_skips: u64,
}

impl Default for CostModel {
    fn default() -> Self {
        CostModel {
            // Start at what a plan costs on a 2-core machine shared with
            // builds (docs/history/engine.md, "Deadlines": `plannerd plan` on the
            // example scenes and on boundary-, obstacle- and lane-heavy
            // scenes): estimates fall at once to a faster measurement but
            // rise slowly, so a low start would let the first short-deadline
            // requests start stages that overrun them.
            stage0: TermModel::new([STAGE0_BASE_NS, 400.0, 40.0, 25.0, 100.0]),
            sample_per_unit: Estimate::new(60.0),
            unary: TermModel::new([UNARY_BASE_NS, 2.5, 8.0, 3.0]),
            pair_per_unit: Estimate::new(16.0),
            graph_per_unit: Estimate::new(10.0),
            finish_ns: Estimate::new(300_000.0),
            stage1_skips: 0,
            stage2_skips: 0,
        }
    }
}

/// Stage 0's constant part, ns (default before any measurement).
pub(super) const STAGE0_BASE_NS: f64 = 200_000.0;

/// Unary base cost, ns per node·K·T (default before any measurement).
pub(super) const UNARY_BASE_NS: f64 = 200.0;

/// The engine's stage-cost estimates at one moment (`plannerd status`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CostEstimates {
    /// Stage 1 base cost (sampling and the unary pass without map terms),
    /// ns per (node · K · T), as used for the next decision.
    pub stage1_unit_ns: f64,
    /// Unary cost per boundary segment, ns per (node · K · T · segment).
    pub boundary_unit_ns: f64,
    /// Stage 0 constant part (set-up and rule planner), ns.
    pub stage0_base_ns: f64,
    /// Actor–actor energy cost, ns per candidate pair per K².
    pub pair_unit_ns: f64,
    /// Objective + output cost, ns.
    pub finish_ns: f64,
    /// Requests whose stage 1 was skipped because its estimate did not fit.
    pub stage1_skips: u64,
    /// Requests whose stage 2 was skipped because its estimate did not fit.
    pub stage2_skips: u64,
}

impl CostModel {
    pub(super) fn snapshot(&self, now: u64) -> CostEstimates {
        CostEstimates {
            stage1_unit_ns: self.sample_per_unit.at(now) + self.unary.unit[0].at(now),
            boundary_unit_ns: self.unary.unit[1].at(now),
            stage0_base_ns: self.stage0.unit[0].at(now),
            pair_unit_ns: self.pair_per_unit.at(now),
            finish_ns: self.finish_ns.at(now),
            stage1_skips: self.stage1_skips,
            stage2_skips: self.stage2_skips,
        }
    }

    /// Set-up and stage 0, ns (before the safety factor).
    pub(super) fn stage0_ns(&self, c: &WorkCounts, now: u64) -> f64 {
        self.stage0.predict(&c.stage0(), now)
    }

    /// Unary pass of `nodes` nodes, ns.
    pub(super) fn unary_ns(&self, c: &WorkCounts, nodes: usize, now: u64) -> f64 {
        self.unary.predict(&c.unary(nodes), now)
    }

    /// Stage 1 (sampling, unaries, ego–actor pairs, objective), ns.
    pub(super) fn stage1_ns(&self, c: &WorkCounts, now: u64) -> f64 {
        self.sample_per_unit.at(now) * c.units()
            + self.unary_ns(c, c.nodes, now)
            + self.pair_per_unit.at(now) * c.ego_pair_units()
            + self.finish_ns.at(now)
    }

    /// Stage 2's actor–actor pairs and objective, ns (LBP adapts to the
    /// deadline by itself).
    pub(super) fn stage2_ns(&self, pair_units: f64, now: u64) -> f64 {
        self.pair_per_unit.at(now) * pair_units + self.finish_ns.at(now)
    }
}

/// The engine's cost model as it stands, for estimating other requests
/// while one is planned (the daemon's preemption points).
#[derive(Debug, Clone, Copy)]
pub struct Estimator {
    pub(super) costs: CostModel,
    pub(super) params: ModelParams,
}

impl Estimator {
    /// What planning `snap` through stage 2's pair energies would cost,
    /// ns, with the safety factor (its LBP adapts to what is left).
    pub fn full_plan_ns(&self, snap: &SceneSnapshot, now: u64) -> u64 {
        let p = self.params.with_overrides(&snap.params);
        let c = WorkCounts::of(snap, &p);
        let mut est = self.costs.stage0_ns(&c, now);
        if p.mode != mode::RULE {
            est += self.costs.stage1_ns(&c, now) + self.costs.stage2_ns(c.actor_pair_units(), now);
        }
        (ESTIMATE_SAFETY * est).min(u64::MAX as f64 / 2.0) as u64
    }

    /// Stage 1 of `snap` (sampling, unaries, ego–actor pairs, objective),
    /// ns, with the safety factor.
    pub fn stage1_ns(&self, snap: &SceneSnapshot, now: u64) -> u64 {
        let p = self.params.with_overrides(&snap.params);
        let c = WorkCounts::of(snap, &p);
        (ESTIMATE_SAFETY * self.costs.stage1_ns(&c, now)).min(u64::MAX as f64 / 2.0) as u64
    }

    /// What a plan cut now still costs before its answer is sent
    /// (validation, objective, output), ns, with the safety factor.
    pub fn wind_down_ns(&self, now: u64) -> u64 {
        (ESTIMATE_SAFETY * self.costs.finish_ns.at(now)).min(u64::MAX as f64 / 2.0) as u64
    }

    /// Set-up and stage 0 of `snap`, ns, with the safety factor.
    pub fn stage0_ns(&self, snap: &SceneSnapshot, now: u64) -> u64 {
        let p = self.params.with_overrides(&snap.params);
        let c = WorkCounts::of(snap, &p);
        (ESTIMATE_SAFETY * self.costs.stage0_ns(&c, now)).min(u64::MAX as f64 / 2.0) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn one_stall_is_bounded_and_relaxes() {
        let mut e = Estimate::new(10.0);
        for i in 0..20 {
            e.observe(10.0, i * MS);
        }
        // A 60 ms stall in a stage that takes ~10 ns/unit.
        e.observe(1e7, 20 * MS);
        let right_after = e.at(20 * MS);
        assert!(right_after <= 10.0 * (0.7 + 0.3 * Estimate::MAX_GROWTH) + 1e-9);
        assert!(right_after > 15.0, "the stall still counts for a while");
        // Unmeasured (the stage skipped), it relaxes to the baseline, which
        // the stall moved by only BASE_RISE of the gap.
        let later = e.at(20 * MS + 1000 * MS);
        let base = 10.0 + Estimate::BASE_RISE * (right_after - 10.0);
        assert!((later - base).abs() < 1e-3, "{later} vs {base}");
    }

    #[test]
    fn a_real_slowdown_is_tracked_and_stops_probing() {
        let mut e = Estimate::new(10.0);
        let mut t = 0;
        for _ in 0..200 {
            t += MS;
            e.observe(100.0, t);
        }
        assert!(e.at(t) > 90.0, "{}", e.at(t));
        // Long unmeasured, it settles on a baseline that has followed.
        assert!(e.at(t + 100_000 * MS) > 90.0, "{}", e.at(t + 100_000 * MS));
        // And a faster host is believed at once.
        e.observe(5.0, t + MS);
        e.observe(5.0, t + 2 * MS);
        assert!(e.at(t + 3 * MS) < 60.0);
    }

    #[test]
    fn garbage_measurements_are_ignored() {
        let mut e = Estimate::new(10.0);
        for x in [f64::NAN, f64::INFINITY, -1.0, 0.0] {
            e.observe(x, MS);
        }
        assert_eq!(e.at(MS), 10.0);
    }
}
