//! Parameters of the rule-based planner (`crate::rule`).

use super::ParamsError;
use serde::{Deserialize, Serialize};

/// Number of IDM target speeds.
pub const N_FRACTIONS: usize = 5;
/// Number of lateral offsets of the first path.
pub const N_OFFSETS: usize = 3;

/// Parameters of the rule-based planner (every field documented with its
/// unit, default and why).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RuleParams {
    /// IDM target speeds as fractions of the speed limit, in (0, 1];
    /// default 0.2, 0.4, 0.6, 0.8, 1.0 (PDM-Closed's: from creeping up to
    /// the limit, never above it).
    pub speed_fractions: [f32; N_FRACTIONS],
    /// Lateral offsets of the first lane path, m (left positive), earlier
    /// entries winning ties; default 0, −1, +1 (PDM-Closed's ±1 m: room to
    /// pass something that pokes into the lane, or to keep off an edge).
    pub lateral_offsets_m: [f32; N_OFFSETS],
    /// Also propose the speeds along the ego's second lane path (the lane
    /// change towards the route or goal, or without a route a fork's other
    /// branch); default true (without it a lane change is never proposed).
    pub second_path: bool,
    /// Rollout and scoring horizon, s (the plan's waypoints are its first
    /// T steps); default 4 (PDM-Closed's: a crossing car 3 s away matters).
    pub horizon_s: f32,
    /// IDM maximum acceleration, m/s²; default 1.5 (PDM-Closed's).
    pub idm_accel: f32,
    /// IDM comfortable deceleration b, m/s²; default 3 (PDM-Closed's);
    /// the free-road term never brakes harder than this.
    pub idm_decel: f32,
    /// IDM time headway, s; default 1.5 (PDM-Closed's).
    pub idm_headway_s: f32,
    /// IDM standstill gap, m; default 1 (PDM-Closed's).
    pub idm_min_gap_m: f32,
    /// IDM acceleration exponent δ; default 4 (the textbook value).
    pub idm_exponent: f32,
    /// Lateral slack of the IDM leader corridor beyond both half widths,
    /// m; default 0.3 (a car whose side pokes into the lane is a leader).
    pub corridor_margin_m: f32,
    /// Time over which the start's lateral offset from the own lane path
    /// blends into the proposal's, s; default 2 (as the lane-following
    /// samples; the lane change uses the sampler's 3 s).
    pub settle_s: f32,
    /// Inflation of the ego's box in the collision and TTC checks, m per
    /// side; default 0.2 (tracking error and forecast noise).
    pub collision_margin_m: f32,
    /// Time-to-collision threshold, s: a proposal whose constant-velocity
    /// continuation from any step hits a forecast within it scores 0 on
    /// TTC; default 1 (PDM-Closed's 0.95 s).
    pub ttc_s: f32,
    /// Weight of progress; default 5 (PDM-Closed's).
    pub w_progress: f32,
    /// Weight of time-to-collision; default 5 (PDM-Closed's).
    pub w_ttc: f32,
    /// Weight of speed-limit compliance; default 4 (PDM-Closed's).
    pub w_speed: f32,
    /// Weight of comfort; default 2 (PDM-Closed's).
    pub w_comfort: f32,
    /// Overspeed (m/s, mean over the rollout) at which the speed score
    /// reaches 0; default 2.23 (nuPlan's 5 mph).
    pub overspeed_full_m_s: f32,
    /// Below this best progress, m, every proposal's progress scores 1
    /// (standing in a queue, nothing to compare); default 2.
    pub min_progress_m: f32,
    /// Comfort bounds on the longitudinal acceleration [min, max], m/s²;
    /// default [−4.05, 2.4] (nuPlan's).
    pub comfort_accel: [f32; 2],
    /// Comfort bound on |jerk| (of 0.5 s means of the acceleration),
    /// m/s³; default 4.13 (nuPlan's).
    pub comfort_jerk: f32,
    /// Comfort bound on the lateral acceleration, m/s²; default 4 (the
    /// sampler's cap).
    pub comfort_lat_accel: f32,
    /// Wrong-way travel, m, up to which the driving-direction multiplier
    /// is 1 and (second entry) 0.5; default [2, 6] (nuPlan's).
    pub wrong_way_m: [f32; 2],
    /// Within this distance of the ego, m, the drivable area is also the
    /// lanes: a proposal whose centre is farther than half a lane width +
    /// 0.5 m from every lane there scores 0 (scenes without boundaries
    /// still have a road); default 40 (inside the 60 m a sensor-windowed
    /// map covers, so lane ends beyond it are not taken for road ends).
    pub lane_check_m: f32,
    /// Progress counts fully while the final position is within this
    /// distance of the route, m, and fades to 0 at twice it (a candidate
    /// driving straight off a turning route makes no progress along it);
    /// default 2 (a lane's half width and a bit).
    pub route_corridor_m: f32,
    /// Deceleration a car closing in from behind (running the ego's way,
    /// within 30°) is taken to manage after [`Self::follower_reaction_s`],
    /// m/s²: its contact from behind is not the ego's fault when its
    /// closing speed then is no more than this braking would have shed (and
    /// it does not count against TTC); default 2 (drivers let a car in
    /// ahead of them; the simulator's actors brake for a car ahead). 0:
    /// every contact but a same-lane follower's is the ego's fault.
    pub follower_brake: f32,
    /// Reaction time of such a car, s; default 1.
    pub follower_reaction_s: f32,
    /// Forecast actors on a lane along their lane path; default true.
    pub lane_forecasts: bool,
    /// Off a lane, keep the actor's estimated turn rate (CTRV) rather than
    /// its heading (CV); default false: the rate comes from the last two
    /// history poses, too noisy to extrapolate over the horizon (oncoming
    /// cars on a bend are forecast into the ego's lane; docs/rule-planner.md).
    pub forecast_turn_rate: bool,
}

impl Default for RuleParams {
    fn default() -> Self {
        RuleParams {
            speed_fractions: [0.2, 0.4, 0.6, 0.8, 1.0],
            lateral_offsets_m: [0.0, -1.0, 1.0],
            second_path: true,
            horizon_s: 4.0,
            idm_accel: 1.5,
            idm_decel: 3.0,
            idm_headway_s: 1.5,
            idm_min_gap_m: 1.0,
            idm_exponent: 4.0,
            corridor_margin_m: 0.3,
            settle_s: 2.0,
            collision_margin_m: 0.2,
            ttc_s: 1.0,
            w_progress: 5.0,
            w_ttc: 5.0,
            w_speed: 4.0,
            w_comfort: 2.0,
            overspeed_full_m_s: 2.23,
            min_progress_m: 2.0,
            comfort_accel: [-4.05, 2.4],
            comfort_jerk: 4.13,
            comfort_lat_accel: 4.0,
            wrong_way_m: [2.0, 6.0],
            follower_brake: 2.0,
            follower_reaction_s: 1.0,
            lane_check_m: 40.0,
            route_corridor_m: 2.0,
            lane_forecasts: true,
            forecast_turn_rate: false,
        }
    }
}

impl RuleParams {
    /// Checks ranges; an error names the field (`rule.<field>`).
    pub fn check(&self) -> Result<(), ParamsError> {
        let err = |field, problem: &str| {
            Err(ParamsError {
                field,
                problem: problem.to_string(),
            })
        };
        if !self
            .speed_fractions
            .iter()
            .all(|f| f.is_finite() && *f > 0.0 && *f <= 1.0)
        {
            return err("rule.speed_fractions", "every fraction must be in (0, 1]");
        }
        if !self
            .lateral_offsets_m
            .iter()
            .all(|o| o.is_finite() && o.abs() <= 3.0)
        {
            return err(
                "rule.lateral_offsets_m",
                "every offset must be in [-3, 3] m",
            );
        }
        if !(self.horizon_s.is_finite() && self.horizon_s > 0.0 && self.horizon_s <= 5.0) {
            return err("rule.horizon_s", "must be in (0, 5] s");
        }
        let positive = [
            ("rule.idm_accel", self.idm_accel),
            ("rule.idm_decel", self.idm_decel),
            ("rule.idm_exponent", self.idm_exponent),
            ("rule.settle_s", self.settle_s),
            ("rule.overspeed_full_m_s", self.overspeed_full_m_s),
            ("rule.comfort_jerk", self.comfort_jerk),
            ("rule.comfort_lat_accel", self.comfort_lat_accel),
            ("rule.route_corridor_m", self.route_corridor_m),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return err(name, "must be finite and > 0");
            }
        }
        let nonneg = [
            ("rule.idm_headway_s", self.idm_headway_s),
            ("rule.idm_min_gap_m", self.idm_min_gap_m),
            ("rule.corridor_margin_m", self.corridor_margin_m),
            ("rule.collision_margin_m", self.collision_margin_m),
            ("rule.ttc_s", self.ttc_s),
            ("rule.w_progress", self.w_progress),
            ("rule.w_ttc", self.w_ttc),
            ("rule.w_speed", self.w_speed),
            ("rule.w_comfort", self.w_comfort),
            ("rule.min_progress_m", self.min_progress_m),
            ("rule.lane_check_m", self.lane_check_m),
            ("rule.follower_brake", self.follower_brake),
            ("rule.follower_reaction_s", self.follower_reaction_s),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return err(name, "must be finite and >= 0");
            }
        }
        if self.ttc_s > 3.0 {
            return err("rule.ttc_s", "must be in [0, 3] s");
        }
        if self.w_progress + self.w_ttc + self.w_speed + self.w_comfort <= 0.0 {
            return err("rule.w_progress", "the four weights must not all be 0");
        }
        let [lo, hi] = self.comfort_accel;
        if !(lo.is_finite() && hi.is_finite() && lo < 0.0 && hi > 0.0) {
            return err("rule.comfort_accel", "must be [negative, positive] m/s²");
        }
        let [w1, w2] = self.wrong_way_m;
        if !(w1.is_finite() && w2.is_finite() && w1 >= 0.0 && w2 >= w1) {
            return err("rule.wrong_way_m", "must be [a, b] with 0 <= a <= b m");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_params_check_and_bad_ones_name_the_field() {
        assert!(RuleParams::default().check().is_ok());
        let bad = RuleParams {
            speed_fractions: [0.2, 0.4, 1.5, 0.8, 1.0],
            ..RuleParams::default()
        };
        assert_eq!(bad.check().unwrap_err().field, "rule.speed_fractions");
        let bad = RuleParams {
            horizon_s: f32::NAN,
            ..RuleParams::default()
        };
        assert_eq!(bad.check().unwrap_err().field, "rule.horizon_s");
    }
}
