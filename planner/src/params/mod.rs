//! Model parameters (with defaults), unary weights (versioned file) and the
//! engine configuration.

use rp_proto::{mode, overrides, PlanParams, MAX_SAMPLES, MAX_WAYPOINTS};
use serde::{Deserialize, Serialize};

mod rule;
mod safety;

pub use rule::{RuleParams, N_FRACTIONS, N_OFFSETS};
pub use safety::SafetyParams;

/// Every parameter of the model and of inference, grouped by concern.
/// Units in field docs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelParams {
    /// Objective mode code ([`rp_proto::mode`]); default reactive.
    pub mode: u8,
    /// The joint model: samples, motion limits, interaction energy.
    pub model: JointModelParams,
    /// The planning objective's weights and doubts.
    pub objective: ObjectiveParams,
    /// The map's terms in the objective.
    pub map: MapParams,
    /// Loopy belief propagation and its approximate modes.
    pub lbp: LbpParams,
    /// The rule-based planner (stage 0 and mode `rule`); defaults and
    /// reasons in [`RuleParams`].
    pub rule: RuleParams,
    /// The ego's safety envelope (veto, rule planner, validator); limits
    /// and reasons in [`SafetyParams`].
    pub safety: SafetyParams,
    /// Online calibration per track of a client's snapshot stream
    /// ([`crate::online`]): how far each actor responds to the ego and how
    /// far its motion surprises the model, used by the reactive objective
    /// and the predictions.
    pub online: crate::online::OnlineParams,
}

/// The joint model: samples per agent, horizon, motion limits and the interaction energy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JointModelParams {
    /// Samples per agent K; default 100.
    pub num_samples: u16,
    /// Horizon T, steps; default 30.
    pub horizon: u16,
    /// Step dt, s; default 0.1.
    pub dt: f32,
    /// Sampler seed used when the request leaves it unset; default 0x5EED.
    pub seed: u64,
    /// Curvature cap κ_max, 1/m; default 0.2.
    pub kappa_max: f32,
    /// Lateral acceleration cap of samples, m/s²; default 4.
    pub a_lat_max: f32,
    /// Ego acceleration limits [min, max], m/s²; default [-6, 3].
    pub ego_accel: [f32; 2],
    /// Fraction of every agent's K samples that follow its lane path
    /// (lane and successors, several speed profiles) when it is on a
    /// lane; default 0.25. 0 gives the paper's sampler alone.
    pub lane_follow_fraction: f32,
    /// Least prior share, in (0, 1], that an actor's own samples keep
    /// beside the stack's predicted modes (however much probability the
    /// modes claim); default 0.5 (docs/design.md, "Predictions from the
    /// stack", and the measurements in docs/history/safety.md).
    pub stack_own_share: f32,
    /// Collision energy γ, nats; default 100. What a contact of two boxes
    /// costs: it must outweigh seconds of progress so no plan buys speed
    /// with a collision (how 100 was chosen: docs/history/engine.md, model defaults).
    pub gamma: f32,
    /// Safety-distance weight w_s, nats/(m²·m); default 0.1.
    pub w_s: f32,
    /// Safety distance d_safe, m; default 4 (paper).
    pub d_safe: f32,
}

impl Default for JointModelParams {
    fn default() -> Self {
        JointModelParams {
            num_samples: 100,
            horizon: 30,
            dt: 0.1,
            seed: 0x5EED,
            kappa_max: 0.2,
            a_lat_max: 4.0,
            ego_accel: [-6.0, 3.0],
            lane_follow_fraction: 0.25,
            stack_own_share: 0.5,
            gamma: 100.0,
            w_s: 0.1,
            d_safe: 4.0,
        }
    }
}

/// The planning objective: the weights of its terms and the reactive objective's doubts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectiveParams {
    /// Conditioning-set size k of the interpolated objective; default 20.
    pub k_cond: u16,
    /// Weight λ_b of the expected ego–actor interaction; default 1.
    pub lambda_b: f32,
    /// Weight λ_c of the expected actor energies; default 1, the value
    /// for weights that do not carry their own: an engine built with a
    /// weights file that sets [`Weights::lambda_c`] (the built-in learned
    /// weights do) plans with that instead, and a request's
    /// `params.lambda_c` overrides both.
    pub lambda_c: f32,
    /// Weight of the goal energy, nats/m; default 3.
    pub w_goal: f32,
    /// Yield doubt ε of the reactive objective, in [0, 1]; default 0.1 (0
    /// is the paper's objective). The expected ego–actor interaction is
    /// taken under `(1 − ε)·p(y_i | y_0) + ε·b_i(y_i)`: with probability ε
    /// the actor does not react to the plan. Under a strong collision
    /// energy the conditional gives a colliding response almost no mass,
    /// so the pure reactive objective trusts every yield, and every leader
    /// that the ego closes in on to make way; ε prices the doubt
    /// (measurements: docs/history/driving.md).
    pub yield_doubt: f32,
    /// Speed-up doubt of the reactive objective: slack s, m/s; default 8
    /// (0 = off, the paper's objective; measurements:
    /// docs/history/driving.md). Drivers respond to another car by
    /// slowing down, not by speeding up, but the pairwise energy is
    /// symmetric, so the conditional p(y_i | y_0) lets an ego that closes
    /// in on an actor push it forward. With s > 0 the share δ(b) =
    /// clamp((v̄_b − v̄_cav) / s, 0, 1) of the conditional mass on each
    /// response b (v̄_b its mean speed, v̄_cav the mean speed under the
    /// actor's cavity distribution, as if it ignored the ego) is expected
    /// under the cavity instead (see
    /// `crate::objective::ObjectiveTerms::add_reactive`).
    pub yield_speedup_mps: f32,
    /// Cavity doubt of crossing actors, in [0, 1]; default 1 (0 = the
    /// paper's objective). For an actor heading more than 60° from the
    /// ego (oncoming or crossing traffic) this share of the expected
    /// ego–actor interaction is taken under its cavity distribution, as
    /// if it ignored the plan (the actor term λ_c stays under the
    /// conditional: forcing it to yield still costs). A crossing actor
    /// that does not yield meets the ego in its path, and the learned
    /// conditional over-predicts the yields the ego's plan induces
    /// (calibration: docs/history/learning.md; the closed-loop choice:
    /// docs/history/driving.md).
    pub yield_doubt_cross: f32,
    /// Whether an actor with right of way over the ego (arriving at a
    /// crossing or merge where the ego's route gives way, as the safety
    /// envelope finds it) is expected under its cavity distribution in
    /// the reactive objective: the map says it will not yield, so the
    /// objective does not count on it yielding. Default true.
    pub priority_cavity: bool,
    /// Cap of one step's deviation from the previous plan in the
    /// consistency term, m; default 8. Beyond it a plan is simply another
    /// plan, so a changed world is not priced without bound (measured:
    /// docs/history/driving.md, "Consistency cap 8 m").
    pub consistency_cap_m: f32,
}

impl Default for ObjectiveParams {
    fn default() -> Self {
        ObjectiveParams {
            k_cond: 20,
            lambda_b: 1.0,
            lambda_c: 1.0,
            w_goal: 3.0,
            yield_doubt: 0.1,
            yield_speedup_mps: 8.0,
            yield_doubt_cross: 1.0,
            priority_cavity: true,
            consistency_cap_m: 8.0,
        }
    }
}

/// How the map enters the objective: the road veto, the speed limit's tolerance and a point goal's route.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapParams {
    /// Road veto of the objectives; default true (false: a boundary
    /// contact is only the ego's `offroad` term, γ × its weight). When set
    /// and the ego's `offroad` weight is positive, an ego candidate whose
    /// box touches a drivable-area boundary at some step is never chosen
    /// while a candidate that touches none exists (lexicographic: no
    /// actor or goal term can buy a way off the road); among candidates
    /// that all touch, the objective decides as before (see
    /// `crate::objective::ObjectiveTerms::finish`).
    pub road_veto: bool,
    /// Speed above a lane's limit the hard speed term tolerates, m/s;
    /// default 0.5 (the simulator counts overspeed from +1 m/s).
    pub speed_tolerance: f32,
    /// Weight of the route in a point goal's energy, m per m; default 2
    /// (0 = the point distance alone). With a point goal and a route the
    /// goal energy adds this times the mean distance of the waypoints from
    /// the route (`crate::energy::route_distance`), because a distant
    /// goal point hardly tells neighbouring lanes apart and would not draw
    /// the ego back to its route lane (measured: docs/history/driving.md, "Point
    /// goals with a route").
    pub point_goal_route: f32,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            road_veto: true,
            speed_tolerance: 0.5,
            point_goal_route: 2.0,
        }
    }
}

/// Loopy belief propagation: damping, schedule, stop rule and the approximate mode's pruning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LbpParams {
    /// LBP damping in the log domain (0 = none, <1); default 0.5. With
    /// the sweep schedule, the damping of a message once it oscillates
    /// (see `damping_steady`).
    pub damping: f32,
    /// Sweep schedule: damping of a message from its second computation
    /// until its residual fails to shrink to `lbp::OSC_SHRINK` of the
    /// previous one, after which it uses `damping` for the rest of the
    /// run; default 0.1: a message that converges steadily moves further
    /// per sweep, so LBP needs fewer sweeps (docs/history/engine.md).
    /// Equal to `damping`, it is plain damping.
    pub damping_steady: f32,
    /// LBP tolerance on the residual (probability units); default 1e-3.
    pub tolerance: f32,
    /// LBP iteration cap; default 50.
    pub max_iters: u32,
    /// LBP message schedule on loopy graphs; default sweep.
    pub schedule: LbpSchedule,
    /// LBP stop rule; default `converged` (the exact fixed point).
    /// `settled` is approximate: see [`LbpStop::Settled`].
    pub stop: LbpStop,
    /// Settled stop: the first objective check after this many sweeps;
    /// default 12. A check (beliefs, ego-conditioned marginals, objective)
    /// costs about three sweeps on the N = 32 / K = 100 bench scene, so
    /// early checks do not pay; graphs that converge within 12 sweeps are
    /// never checked (docs/history/engine.md, "Settled LBP stop").
    pub settle_first: u32,
    /// Settled stop: sweeps between two objective checks; default 4.
    pub settle_every: u32,
    /// Settled stop: a candidate's cost gap to the chosen plan counts as
    /// settled when it moved by less than this between two checks, nats;
    /// default 0.05 (movements below it cannot reorder candidates that
    /// the closed loop tells apart).
    pub settle_nats: f32,
    /// Settled stop: ... or by less than its gap divided by this; default
    /// 4 (at the last change's size, four more changes in the same
    /// direction before that candidate could overtake the chosen one).
    pub settle_ratio: f32,
    /// Approximate mode: per actor, keep only the samples that hold
    /// 1 − `prune_mass` of its unary distribution softmax(−U) (and always
    /// samples 0–2: keep speed, soft and hard stop); the others leave the
    /// model (no mass, no interaction energies computed). Default 0: off,
    /// the exact model. 1e-6 is the documented speed setting.
    pub prune_mass: f32,
}

impl Default for LbpParams {
    fn default() -> Self {
        LbpParams {
            damping: 0.5,
            damping_steady: 0.1,
            tolerance: 1e-3,
            max_iters: 50,
            schedule: LbpSchedule::Sweep,
            stop: LbpStop::Converged,
            settle_first: 12,
            settle_every: 4,
            settle_nats: 0.05,
            settle_ratio: 4.0,
            prune_mass: 0.0,
        }
    }
}
impl Default for ModelParams {
    fn default() -> Self {
        ModelParams {
            mode: mode::REACTIVE,
            model: JointModelParams::default(),
            objective: ObjectiveParams::default(),
            map: MapParams::default(),
            lbp: LbpParams::default(),
            rule: RuleParams::default(),
            safety: SafetyParams::default(),
            online: crate::online::OnlineParams::default(),
        }
    }
}

/// Order in which loopy LBP updates its messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LbpSchedule {
    /// Block Gauss–Seidel (`lbp::sweep_iteration`): messages updated in
    /// place, each from the newest ones. The default: on the N = 32 /
    /// K = 100 bench scene at γ = 10 it converges (54 sweeps to 1e-3 at
    /// damping 0.5) where flooding still oscillates after 200 iterations.
    Sweep,
    /// Flooding (`lbp::flood_iteration`): every message from the previous
    /// iteration's — the textbook parallel schedule.
    Flood,
}

impl LbpSchedule {
    /// The name used in configuration files and dumps.
    pub fn name(self) -> &'static str {
        match self {
            LbpSchedule::Sweep => "sweep",
            LbpSchedule::Flood => "flood",
        }
    }
}

/// When loopy LBP stops sweeping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LbpStop {
    /// When the residual is below the tolerance (or at the cap): the
    /// fixed point the objective is defined on.
    Converged,
    /// Approximate: also after a check of the objective (beliefs,
    /// ego-conditioned marginals, the requested objective) at sweep
    /// `settle_first` and every `settle_every` sweeps after it, when the
    /// chosen plan is the previous check's and every other candidate's
    /// cost gap to it moved by less than `settle_nats` or than its gap /
    /// `settle_ratio` since: the decision has stopped moving before the
    /// messages have.
    Settled,
}

impl LbpStop {
    /// The wire code ([`rp_proto::lbp_stop`]).
    pub fn code(self) -> u8 {
        match self {
            LbpStop::Converged => rp_proto::lbp_stop::CONVERGED,
            LbpStop::Settled => rp_proto::lbp_stop::SETTLED,
        }
    }

    /// The stop rule of a validated wire code.
    pub fn from_code(code: u8) -> LbpStop {
        if code == rp_proto::lbp_stop::SETTLED {
            LbpStop::Settled
        } else {
            LbpStop::Converged
        }
    }
}

/// A configuration that cannot be used, with the offending field.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsError {
    /// Field name.
    pub field: &'static str,
    /// What is wrong.
    pub problem: String,
}

impl std::fmt::Display for ParamsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.problem)
    }
}

impl std::error::Error for ParamsError {}

impl ModelParams {
    /// Checks ranges; a configuration error names the field.
    pub fn check(&self) -> Result<(), ParamsError> {
        let err = |field, problem: &str| {
            Err(ParamsError {
                field,
                problem: problem.to_string(),
            })
        };
        if !matches!(
            self.mode,
            mode::REACTIVE | mode::NONREACTIVE | mode::INTERPOLATED | mode::RULE
        ) {
            return err(
                "mode",
                "must be reactive, nonreactive, interpolated or rule",
            );
        }
        if !(3..=MAX_SAMPLES).contains(&(self.model.num_samples as usize)) {
            return err("model.num_samples", "must be in [3, 128]");
        }
        if !(1..=MAX_WAYPOINTS).contains(&(self.model.horizon as usize)) {
            return err("model.horizon", "must be in [1, 50]");
        }
        if self.objective.k_cond == 0 || self.objective.k_cond > self.model.num_samples {
            return err("objective.k_cond", "must be in [1, model.num_samples]");
        }
        let finite_nonneg = [
            ("objective.lambda_b", self.objective.lambda_b),
            ("objective.lambda_c", self.objective.lambda_c),
            ("objective.w_goal", self.objective.w_goal),
            ("model.gamma", self.model.gamma),
            ("model.w_s", self.model.w_s),
            ("model.d_safe", self.model.d_safe),
            ("lbp.tolerance", self.lbp.tolerance),
            ("model.kappa_max", self.model.kappa_max),
            ("model.a_lat_max", self.model.a_lat_max),
            ("map.speed_tolerance", self.map.speed_tolerance),
            (
                "objective.consistency_cap_m",
                self.objective.consistency_cap_m,
            ),
            (
                "objective.yield_speedup_mps",
                self.objective.yield_speedup_mps,
            ),
            ("lbp.settle_nats", self.lbp.settle_nats),
            ("lbp.settle_ratio", self.lbp.settle_ratio),
            ("map.point_goal_route", self.map.point_goal_route),
        ];
        for (name, v) in finite_nonneg {
            if !v.is_finite() || v < 0.0 {
                return err(name, "must be finite and >= 0");
            }
        }
        if !(self.model.dt.is_finite() && self.model.dt > 0.0 && self.model.dt <= 1.0) {
            return err("model.dt", "must be in (0, 1] s");
        }
        if !(0.0..=1.0).contains(&self.objective.yield_doubt) {
            return err("objective.yield_doubt", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.objective.yield_doubt_cross) {
            return err("objective.yield_doubt_cross", "must be in [0, 1]");
        }
        if !(0.0..1.0).contains(&self.lbp.damping) {
            return err("lbp.damping", "must be in [0, 1)");
        }
        if !(0.0..1.0).contains(&self.lbp.damping_steady) {
            return err("lbp.damping_steady", "must be in [0, 1)");
        }
        if !(self.lbp.prune_mass.is_finite() && (0.0..0.5).contains(&self.lbp.prune_mass)) {
            return err("lbp.prune_mass", "must be in [0, 0.5)");
        }
        if !(0.0..=0.9).contains(&self.model.lane_follow_fraction) {
            return err("model.lane_follow_fraction", "must be in [0, 0.9]");
        }
        if self.lbp.settle_first == 0 || self.lbp.settle_every == 0 {
            return err(
                "lbp.settle_first",
                "lbp.settle_first and lbp.settle_every must be >= 1",
            );
        }
        if self.lbp.max_iters == 0 {
            return err("lbp.max_iters", "must be >= 1");
        }
        if !(self.model.ego_accel[0] < 0.0 && self.model.ego_accel[1] > 0.0) {
            return err("model.ego_accel", "must be [negative, positive] m/s²");
        }
        if !(self.model.stack_own_share > 0.0 && self.model.stack_own_share <= 1.0) {
            return err("model.stack_own_share", "must be in (0, 1]");
        }
        if let Err((field, problem)) = self.online.check() {
            return err(field, problem);
        }
        self.rule.check()?;
        self.safety.check()
    }

    /// These parameters with a request's overrides applied: a field whose
    /// override bit is set, or that is non-zero, replaces the default.
    /// Assumes the overrides passed validation.
    pub fn with_overrides(&self, p: &PlanParams) -> ModelParams {
        let m = p.override_mask;
        let mut out = *self;
        if m & overrides::MODE != 0 || p.mode != 0 {
            out.mode = p.mode;
        }
        if m & overrides::NUM_SAMPLES != 0 || p.num_samples != 0 {
            out.model.num_samples = p.num_samples;
        }
        if m & overrides::HORIZON != 0 || p.horizon != 0 {
            out.model.horizon = p.horizon;
        }
        if m & overrides::K_COND != 0 || p.k_cond != 0 {
            out.objective.k_cond = p.k_cond;
        }
        out.objective.k_cond = out.objective.k_cond.clamp(1, out.model.num_samples.max(1));
        if m & overrides::LAMBDA_B != 0 || p.lambda_b != 0.0 {
            out.objective.lambda_b = p.lambda_b;
        }
        if m & overrides::LAMBDA_C != 0 || p.lambda_c != 0.0 {
            out.objective.lambda_c = p.lambda_c;
        }
        if m & overrides::W_GOAL != 0 || p.w_goal != 0.0 {
            out.objective.w_goal = p.w_goal;
        }
        if m & overrides::SEED != 0 || p.seed != 0 {
            out.model.seed = p.seed;
        }
        if m & overrides::PRUNE_MASS != 0 || p.prune_mass != 0.0 {
            out.lbp.prune_mass = p.prune_mass;
        }
        if m & overrides::LBP_STOP != 0 || p.lbp_stop != 0 {
            out.lbp.stop = LbpStop::from_code(p.lbp_stop);
        }
        out
    }
}

/// Weights of one class's actor-specific energy (each multiplies a feature
/// averaged over the horizon).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnaryWeights {
    /// Squared deviation from the history's CV/CTRV continuation, 1/m².
    pub deviation: f32,
    /// Squared longitudinal acceleration, s⁴/m².
    pub accel: f32,
    /// Squared jerk, s⁶/m².
    pub jerk: f32,
    /// Squared lateral acceleration, s⁴/m².
    pub lat_accel: f32,
    /// Squared speed above the nearest lane's limit, s²/m².
    pub overspeed: f32,
    /// Squared speed below the nearest lane's limit (progress), s²/m².
    pub underspeed: f32,
    /// Squared distance to the nearest lane centreline running the
    /// sample's way (within 60°; otherwise the nearest centreline + 3.5 m),
    /// capped at 7 m, mean of 3 probes, 1/m².
    pub lane_offset: f32,
    /// Squared violation of `obstacle_clearance` to static obstacles, 1/m².
    pub obstacle: f32,
    /// Clearance wanted from static obstacles, m.
    pub obstacle_clearance: f32,
    /// Touching a drivable-area boundary, × γ (a crossing costs like a
    /// collision). Absent in version-1 files: 0.
    #[serde(default)]
    pub offroad: f32,
    /// Squared violation of `boundary_clearance` to boundaries, 1/m².
    #[serde(default)]
    pub boundary: f32,
    /// Clearance wanted from boundaries (centre distance minus half
    /// width), m.
    #[serde(default)]
    pub boundary_clearance: f32,
    /// Exceeding the lane's limit + tolerance while not braking, × γ.
    #[serde(default)]
    pub speed_hard: f32,
    /// Squared distance beyond the edge of one's lane, 1/m².
    #[serde(default)]
    pub out_of_lane: f32,
    /// Squared deviation from the previous plan (the ego), 1/m².
    #[serde(default)]
    pub consistency: f32,
}

/// Versioned file of unary weights: the ego and one set per agent class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// File format version (1).
    pub version: u32,
    /// The ego's weights.
    pub ego: UnaryWeights,
    /// Vehicles.
    pub vehicle: UnaryWeights,
    /// Cyclists.
    pub cyclist: UnaryWeights,
    /// Pedestrians.
    pub pedestrian: UnaryWeights,
    /// Interaction energy weights (absent in a file: the defaults, which are
    /// today's symmetric collision / safety energy).
    #[serde(default)]
    pub interaction: InteractionWeights,
    /// The planning λ_c that goes with these weights (None: the
    /// configuration's [`ObjectiveParams::lambda_c`]). λ_c weighs the actors'
    /// expected unary energies in the reactive objective, so its scale
    /// follows the unary weights: fitted weights come with the λ_c chosen
    /// for them in closed loop. When set it replaces the configuration's
    /// λ_c in the engine built with these weights; a request's
    /// `params.lambda_c` still overrides it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda_c: Option<f32>,
    /// w_pred: weight of −ln p(mode) in the unary of an actor's sample that
    /// is one of the stack's predicted modes (or a jittered copy of one),
    /// nats per nat; 0 for the planner's own samples. Absent in a file: 1.
    #[serde(default = "default_w_pred", skip_serializing_if = "is_default_w_pred")]
    pub w_pred: f32,
}

fn default_w_pred() -> f32 {
    1.0
}

fn is_default_w_pred(w: &f32) -> bool {
    *w == default_w_pred()
}

/// Current weights-file version (2: adds `interaction` and the map terms
/// offroad, boundary, speed_hard, out_of_lane, consistency). Version-1
/// files still load: their map terms and interaction features are 0,
/// which is the version-1 model exactly. Optional fields added since
/// (`interaction.plan_gamma`, the top-level `lambda_c`) keep the version:
/// a file without them loads as before, and a build that predates them
/// rejects a file that has them by naming the unknown field.
pub const WEIGHTS_VERSION: u32 = 2;

/// Weights of the interaction energy E_ij: the collision and safety terms
/// and the "who reacts to whom" features of `crate::interaction`. Every
/// feature weight defaults to 0, and `gamma` / `w_s` to the configuration's
/// values, which reproduces the symmetric energy bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InteractionWeights {
    /// Collision energy γ, nats (None: [`JointModelParams::gamma`]). When set it
    /// replaces the configuration's γ in the engine built with these weights.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f32>,
    /// Safety-distance weight w_s, nats/(m²·m) (None: [`JointModelParams::w_s`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub w_s: Option<f32>,
    /// The planner's own collision cost, nats (None: the model's γ). The
    /// model's γ shapes the predictions (the LBP marginals and
    /// `p(y_i | y_0)`); the objective charges the ego's candidate this γ
    /// instead for every contact with an actor's response, and the ego's
    /// own hard unary terms (obstacle hit, boundary contact, hard speed
    /// limit) cost this γ times their weights. So γ can be fitted for
    /// calibrated reactions without the planner accepting collisions.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan_gamma: Option<f32>,
    /// Extra collision energy when, at the first contact, the first agent
    /// of the pair (the ego on ego edges) is behind the other in the
    /// other's frame (it runs into a leader), nats.
    pub collision_behind: f32,
    /// Extra collision energy when the second agent (the actor on ego
    /// edges) is behind the first at the first contact, nats.
    pub collision_ahead: f32,
    /// Extra safety weight on steps where the first agent is behind the
    /// second, nats/(m²·m).
    pub safety_behind: f32,
    /// Extra safety weight on steps where the second agent is behind the
    /// first, nats/(m²·m).
    pub safety_ahead: f32,
    /// Extra collision energy scaled by how early the first contact is
    /// (1 at the first step, 0 past the horizon), nats.
    pub conflict_time: f32,
    /// Extra collision energy per m/s of closing speed at the first
    /// contact, nats·s/m.
    pub closing_speed: f32,
}

impl InteractionWeights {
    /// True when every feature weight is 0 (the symmetric energy alone).
    pub fn features_off(&self) -> bool {
        self.collision_behind == 0.0
            && self.collision_ahead == 0.0
            && self.safety_behind == 0.0
            && self.safety_ahead == 0.0
            && self.conflict_time == 0.0
            && self.closing_speed == 0.0
    }
}

/// The built-in weights: `weights/learned.json`, fitted to recorded
/// traffic by `planner-train fit` (train/README.md; measured against the
/// hand-set weights in docs/history/learning.md).
const LEARNED_JSON: &str = include_str!("../../../weights/learned.json");

impl Default for Weights {
    /// The learned weights (`weights/learned.json`, built in); the
    /// hand-set model is [`Weights::handset`].
    fn default() -> Self {
        static LEARNED: std::sync::OnceLock<Weights> = std::sync::OnceLock::new();
        // Built in at compile time, not input (tests/weights_v2.rs loads it).
        *LEARNED.get_or_init(|| {
            Weights::from_json(LEARNED_JSON).expect("weights/learned.json is a valid weights file")
        })
    }
}

impl Weights {
    /// The hand-set model (`weights/handset.json`): the defaults before
    /// the fitted weights, each value with its reason below.
    pub fn handset() -> Self {
        let vehicle = UnaryWeights {
            deviation: 0.08,
            accel: 0.12,
            jerk: 0.01,
            lat_accel: 0.3,
            overspeed: 0.2,
            underspeed: 0.0,
            lane_offset: 0.3,
            obstacle: 5.0,
            obstacle_clearance: 1.0,
            // A road edge costs like a collision; predictions keep clear.
            offroad: 1.0,
            boundary: 1.0,
            boundary_clearance: 0.3,
            // Other drivers' speeding is predicted from their history.
            speed_hard: 0.0,
            // Leaving one's lane (e.g. swerving 1.5 m into the oncoming
            // lane to make room: 0.75 m past the edge, ≈ 22 nats) costs
            // several hard stops (0.12·36 ≈ 4.3 each).
            out_of_lane: 40.0,
            consistency: 0.0,
        };
        Weights {
            version: WEIGHTS_VERSION,
            ego: UnaryWeights {
                deviation: 0.0,
                accel: 0.05,
                jerk: 0.01,
                lat_accel: 0.2,
                overspeed: 0.5,
                underspeed: 0.02,
                lane_offset: 0.1,
                obstacle: 10.0,
                obstacle_clearance: 1.0,
                // Crossing a boundary costs like a collision.
                offroad: 1.0,
                // Keeps 0.4 m of the box from an edge when it can.
                boundary: 2.0,
                boundary_clearance: 0.4,
                // The limit is not for sale: hard above limit + tolerance.
                speed_hard: 1.0,
                // Lane changes are the ego's to make (route, goal).
                out_of_lane: 0.0,
                // 1 m off the previous plan ≈ 0.2 nats; a 4 m jump ≈ 3.2.
                consistency: 0.2,
            },
            vehicle,
            cyclist: UnaryWeights {
                lat_accel: 0.2,
                ..vehicle
            },
            pedestrian: UnaryWeights {
                deviation: 0.2,
                accel: 0.3,
                lat_accel: 0.05,
                lane_offset: 0.0,
                overspeed: 0.0,
                offroad: 0.0,
                boundary: 0.0,
                out_of_lane: 0.0,
                ..vehicle
            },
            interaction: InteractionWeights::default(),
            // Chosen on `val` for these weights (docs/history/closed-loop.md):
            // at 1 the reactive planner bought a few metres with another
            // car's hard brake.
            lambda_c: Some(16.0),
            // The stack's mode probabilities as they are.
            w_pred: 1.0,
        }
    }

    /// Loads and checks a weights file (JSON).
    pub fn from_json(text: &str) -> Result<Weights, ParamsError> {
        let bad = |e: serde_json::Error| ParamsError {
            field: "weights",
            problem: e.to_string(),
        };
        // The version first, so an old or newer file gets a version error
        // rather than one about the fields it has.
        let v: serde_json::Value = serde_json::from_str(text).map_err(bad)?;
        let version = v.get("version").and_then(|x| x.as_u64());
        if version != Some(WEIGHTS_VERSION as u64) && version != Some(1) {
            return Err(ParamsError {
                field: "version",
                problem: match version {
                    Some(n) => format!(
                        "weights file version {n} is not 1 or {WEIGHTS_VERSION} (version 2 added the map terms and the `interaction` section)"
                    ),
                    None => format!("missing or not an integer (this build reads versions 1 and {WEIGHTS_VERSION})"),
                },
            });
        }
        let w: Weights = serde_json::from_value(v).map_err(bad)?;
        for (name, u) in [
            ("ego", w.ego),
            ("vehicle", w.vehicle),
            ("cyclist", w.cyclist),
            ("pedestrian", w.pedestrian),
        ] {
            let vals = [
                u.deviation,
                u.accel,
                u.jerk,
                u.lat_accel,
                u.overspeed,
                u.underspeed,
                u.lane_offset,
                u.obstacle,
                u.obstacle_clearance,
                u.offroad,
                u.boundary,
                u.boundary_clearance,
                u.speed_hard,
                u.out_of_lane,
                u.consistency,
            ];
            if vals.iter().any(|v| !v.is_finite() || *v < 0.0) {
                return Err(ParamsError {
                    field: name,
                    problem: "every weight must be finite and >= 0".into(),
                });
            }
        }
        let i = &w.interaction;
        let vals = [
            i.gamma.unwrap_or(0.0),
            i.w_s.unwrap_or(0.0),
            i.plan_gamma.unwrap_or(0.0),
            i.collision_behind,
            i.collision_ahead,
            i.safety_behind,
            i.safety_ahead,
            i.conflict_time,
            i.closing_speed,
        ];
        if vals.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(ParamsError {
                field: "interaction",
                problem: "every weight must be finite and >= 0".into(),
            });
        }
        if let Some(l) = w.lambda_c {
            if !l.is_finite() || l < 0.0 {
                return Err(ParamsError {
                    field: "lambda_c",
                    problem: "must be finite and >= 0".into(),
                });
            }
        }
        Ok(w)
    }

    /// The configuration `params` with what these weights carry as part of
    /// the model (γ, w_s, λ_c) put in where the configuration did not set
    /// them itself (`explicit`): the defaults an engine built with them
    /// plans with (requests may still override λ_c). One rule for every
    /// front end: a value the user wrote wins over the weights', which win
    /// over the built-in defaults.
    pub fn apply_to(&self, params: &ModelParams, explicit: ExplicitParams) -> ModelParams {
        let mut p = *params;
        if !explicit.gamma {
            p.model.gamma = self.interaction.gamma.unwrap_or(p.model.gamma);
        }
        if !explicit.w_s {
            p.model.w_s = self.interaction.w_s.unwrap_or(p.model.w_s);
        }
        if !explicit.lambda_c {
            p.objective.lambda_c = self.lambda_c.unwrap_or(p.objective.lambda_c);
        }
        p
    }

    /// The weights of an agent class (`None` = the ego).
    pub fn for_class(&self, class: Option<u8>) -> &UnaryWeights {
        match class {
            None => &self.ego,
            Some(rp_proto::class::CYCLIST) => &self.cyclist,
            Some(rp_proto::class::PEDESTRIAN) => &self.pedestrian,
            Some(_) => &self.vehicle,
        }
    }
}

/// Which of the parameters a weights file can carry (γ, w_s, λ_c) the
/// configuration set itself, so that they keep the configuration's value
/// instead of the weights' ([`Weights::apply_to`]). Front ends fill it
/// from the keys their params file spells out
/// ([`ExplicitParams::of_params`]) and from their own flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExplicitParams {
    /// `gamma` was set: the weights' `interaction.gamma` does not replace it.
    pub gamma: bool,
    /// `w_s` was set: the weights' `interaction.w_s` does not replace it.
    pub w_s: bool,
    /// `lambda_c` was set: the weights' `lambda_c` does not replace it.
    pub lambda_c: bool,
}

impl ExplicitParams {
    /// What a params object (as [`ModelParams`] nests it, parsed from
    /// JSON or TOML) sets of the parameters a weights file could replace:
    /// `model.gamma`, `model.w_s`, `objective.lambda_c`.
    pub fn of_params(params: &serde_json::Value) -> ExplicitParams {
        let set = |group: &str, key: &str| params.get(group).and_then(|g| g.get(key)).is_some();
        ExplicitParams {
            gamma: set("model", "gamma"),
            w_s: set("model", "w_s"),
            lambda_c: set("objective", "lambda_c"),
        }
    }
}

/// Everything an [`crate::Engine`] is built from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineConfig {
    /// Default model parameters (requests may override some).
    pub params: ModelParams,
    /// Which of `params` the configuration set itself: those keep their
    /// value over the weights' (default: none, every value the weights
    /// carry is used).
    pub explicit: ExplicitParams,
    /// Unary weights.
    pub weights: Weights,
    /// Worker threads for one plan (1 = run on the caller's thread).
    pub threads: usize,
    /// Safety margin subtracted from every deadline, ns.
    pub margin_ns: u64,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            params: ModelParams::default(),
            explicit: ExplicitParams::default(),
            weights: Weights::default(),
            threads: 1,
            margin_ns: 200_000,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A parameters file is an object of known keys: the removed `lambda_d`
    /// (the objective has no actor–actor term) is refused by name.
    #[test]
    fn removed_lambda_d_is_refused_by_name() {
        let e = serde_json::from_str::<ModelParams>(r#"{"lambda_d": 0.0}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `lambda_d`"), "{e}");
        let p: ModelParams = serde_json::from_str(r#"{"objective": {"lambda_c": 2.0}}"#).unwrap();
        assert_eq!(p.objective.lambda_c, 2.0);
        assert_eq!(p.model, JointModelParams::default());
    }

    /// Every group keeps its keys: a key of one group is unknown in
    /// another, and at the top level.
    #[test]
    fn keys_belong_to_their_group() {
        for text in [r#"{"lambda_c": 2.0}"#, r#"{"model": {"lambda_c": 2.0}}"#] {
            let e = serde_json::from_str::<ModelParams>(text).unwrap_err();
            assert!(e.to_string().contains("unknown field `lambda_c`"), "{e}");
        }
        let p: ModelParams =
            serde_json::from_str(r#"{"mode": 1, "lbp": {"stop": "settled", "damping": 0.3}}"#)
                .unwrap();
        assert_eq!(
            (p.mode, p.lbp.stop, p.lbp.damping),
            (1, LbpStop::Settled, 0.3)
        );
        assert_eq!(p.objective, ObjectiveParams::default());
    }
}
