//! Limits of the ego's safety envelope (`crate::safety`).

use super::ParamsError;
use serde::{Deserialize, Serialize};

/// The safety envelope's limits (every field with its unit and default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyParams {
    /// Enforce the envelope (veto, rule-planner scoring, validator);
    /// default true. False turns every check off (for measurements).
    pub enabled: bool,
    /// Veto the model's candidates that break a rule in the objectives;
    /// default true. False leaves them to the validator alone (which then
    /// replaces such a choice by a rule-planner proposal).
    pub veto: bool,
    /// Lateral-acceleration limit v·ω, m/s²; default 4.0, equal to the
    /// sampler's own bound (`model.a_lat_max`) (measurements:
    /// docs/history/safety.md).
    pub lat_accel_max: f32,
    /// Reaction time of the following-distance rule, s; default 0.2: the
    /// planning cycle and actuation lag (the ego replans every 0.1 s), not
    /// a human's reaction (measurements: docs/history/safety.md).
    pub reaction_s: f32,
    /// Braking the ego is assumed to apply in the following-distance
    /// rule, m/s²; default 6.0 (its hard braking).
    pub ego_brake: f32,
    /// Hardest braking assumed of the vehicle ahead, m/s²; default 6.0
    /// (as hard as the ego brakes: the distance is then the reaction
    /// distance plus the standstill gap and what the ego's surplus speed
    /// needs).
    pub lead_brake: f32,
    /// Gap kept to the vehicle ahead at standstill, m; default 2.0.
    pub standstill_gap_m: f32,
    /// How long before a vehicle with right of way arrives the ego must
    /// have cleared a conflict zone, s; default 2.0.
    pub priority_gap_s: f32,
    /// Hardest braking the ego may ask of a vehicle with right of way it
    /// merges in front of, m/s²; default 2.0 (below the 3 m/s² at which a
    /// brake is forced).
    pub yield_brake: f32,
    /// Hardest braking (to the ego's speed) the ego may ask of a vehicle
    /// behind whose path it moves into, m/s²; default 4.0 (MOBIL's safe
    /// braking b_safe, below a hard stop's 6).
    pub cut_in_brake: f32,
    /// How long after a vehicle with right of way has left a conflict zone
    /// the ego may enter it, s (the post-encroachment time); default 1.0.
    pub behind_gap_s: f32,
    /// Deceleration at which the ego stops for amber, m/s²; default 3.0
    /// (harder than that it drives on).
    pub amber_decel: f32,
    /// Hardest deceleration the ego can apply, m/s²; default 6.0 (a red
    /// line it cannot stop for at this is not a violation).
    pub max_decel: f32,
    /// Highest speed at which the ego may cross a stop sign's line, m/s;
    /// default 1.5 (a stop, then crawling on).
    pub stop_line_speed: f32,
    /// Distance from the route's centreline beyond which the ego has left
    /// its route, m; default 4.5 (a neighbouring lane's centre is ~3.5 m).
    pub route_leave_m: f32,
    /// How far ahead the collision check against forecasts looks, s;
    /// default 2.0.
    pub collision_s: f32,
}

impl Default for SafetyParams {
    fn default() -> Self {
        SafetyParams {
            enabled: true,
            veto: true,
            lat_accel_max: 4.0,
            reaction_s: 0.2,
            ego_brake: 6.0,
            lead_brake: 6.0,
            standstill_gap_m: 2.0,
            priority_gap_s: 2.0,
            behind_gap_s: 1.0,
            yield_brake: 2.0,
            cut_in_brake: 4.0,
            amber_decel: 3.0,
            max_decel: 6.0,
            stop_line_speed: 1.5,
            route_leave_m: 4.5,
            collision_s: 2.0,
        }
    }
}

impl SafetyParams {
    /// Every limit finite and positive (reaction time may be 0).
    pub fn check(&self) -> Result<(), ParamsError> {
        let positive = [
            ("safety.lat_accel_max", self.lat_accel_max),
            ("safety.ego_brake", self.ego_brake),
            ("safety.lead_brake", self.lead_brake),
            ("safety.standstill_gap_m", self.standstill_gap_m),
            ("safety.amber_decel", self.amber_decel),
            ("safety.max_decel", self.max_decel),
            ("safety.stop_line_speed", self.stop_line_speed),
            ("safety.route_leave_m", self.route_leave_m),
            ("safety.collision_s", self.collision_s),
            ("safety.yield_brake", self.yield_brake),
            ("safety.cut_in_brake", self.cut_in_brake),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamsError {
                    field,
                    problem: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        for (field, v) in [
            ("safety.reaction_s", self.reaction_s),
            ("safety.priority_gap_s", self.priority_gap_s),
            ("safety.behind_gap_s", self.behind_gap_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ParamsError {
                    field,
                    problem: format!("must be finite and >= 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}
