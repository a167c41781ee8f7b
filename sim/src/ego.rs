//! How the ego moves: following a planned trajectory (perfect tracking of
//! the first waypoint, or a kinematic bicycle with pure pursuit), or the
//! rule-based baseline (IDM along its route with gap acceptance).

use crate::geom::{wrap_angle, Polyline, V2};
use crate::scenario::{ActorParams, GapDef};
use crate::world::{idm_accel, integrate, Corridor, LaneGeo, Pose, World, AMBER_STOP_DECEL, DT};
use rp_proto::Waypoint;
use rp_proto::{SignalState, StopKind};

/// How a planned trajectory is tracked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Controller {
    /// The ego is placed exactly on the plan's first waypoint (t = dt).
    #[default]
    Perfect,
    /// Kinematic bicycle (wheelbase 2.8 m) steered by pure pursuit on the
    /// plan, speed tracked from the first waypoint.
    Bicycle,
}

impl std::str::FromStr for Controller {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "perfect" => Ok(Controller::Perfect),
            "bicycle" => Ok(Controller::Bicycle),
            _ => Err(format!("unknown controller {s} (perfect, bicycle)")),
        }
    }
}

/// Wheelbase of the bicycle model, m.
pub const WHEELBASE: f64 = 2.8;
/// Steering limit of the bicycle model, rad.
pub const MAX_STEER: f64 = 0.6;

/// The ego's next pose when it follows `plan` from `now`.
pub fn track(controller: Controller, now: Pose, plan: &[Waypoint]) -> Pose {
    let Some(w0) = plan.first() else {
        return stop_step(now, 3.0);
    };
    match controller {
        Controller::Perfect => Pose {
            x: w0.x as f64,
            y: w0.y as f64,
            heading: w0.heading as f64,
            speed: (w0.speed as f64).max(0.0),
        },
        Controller::Bicycle => bicycle_step(now, plan),
    }
}

/// One step of braking at `decel` m/s² along the current heading.
pub fn stop_step(now: Pose, decel: f64) -> Pose {
    let (ds, v1) = integrate(now.speed, -decel);
    let u = V2::from_heading(now.heading);
    Pose {
        x: now.x + u.x * ds,
        y: now.y + u.y * ds,
        heading: now.heading,
        speed: v1,
    }
}

fn bicycle_step(now: Pose, plan: &[Waypoint]) -> Pose {
    let here = V2::new(now.x, now.y);
    let lookahead = (now.speed * 0.8).max(3.0);
    // First waypoint at least `lookahead` away (else the last one).
    let target = plan
        .iter()
        .map(|w| V2::new(w.x as f64, w.y as f64))
        .find(|p| (*p - here).norm() >= lookahead)
        .or_else(|| plan.last().map(|w| V2::new(w.x as f64, w.y as f64)))
        .unwrap_or(here);
    let to = target - here;
    let ld = to.norm().max(1e-3);
    let alpha = wrap_angle(to.angle() - now.heading);
    let steer = (2.0 * WHEELBASE * alpha.sin() / ld)
        .atan()
        .clamp(-MAX_STEER, MAX_STEER);
    let v_ref = plan[0].speed as f64;
    let a = ((v_ref - now.speed) / DT).clamp(-6.0, 3.0);
    // Two sub-steps of the kinematic bicycle (rear-axle reference ≈ centre).
    let mut p = now;
    let h = DT / 2.0;
    for _ in 0..2 {
        let v1 = (p.speed + a * h).max(0.0);
        let v = (p.speed + v1) / 2.0;
        p.x += v * p.heading.cos() * h;
        p.y += v * p.heading.sin() * h;
        p.heading = wrap_angle(p.heading + v / WHEELBASE * steer.tan() * h);
        p.speed = v1;
    }
    p
}

/// The rule-based baseline ego: IDM along its route, hazard detection in
/// its route corridor, and a stop line it crosses only once the gap on
/// every conflict lane is acceptable.
#[derive(Debug, Clone)]
pub struct Baseline {
    route: Polyline,
    /// Route lanes (index) for speed limits.
    route_lanes: Vec<usize>,
    gap: GapDef,
    /// Route arc length, m.
    pub s: f64,
    /// True once the gap was accepted.
    pub committed: bool,
    params: ActorParams,
    /// Conflict lanes (index) with the conflict point's arc length on them.
    conflicts: Vec<(usize, f64)>,
    /// Signal lines on the route: (route arc length, lane, amber decision
    /// taken when it first saw amber: true = go).
    lights: Vec<(f64, usize, Option<bool>)>,
}

impl Baseline {
    /// A baseline ego on `route` (the joined route lanes) at arc length `s`.
    pub fn new(
        lanes: &[LaneGeo],
        route_names: &[String],
        route: Polyline,
        s: f64,
        gap: &GapDef,
    ) -> Baseline {
        let route_lanes = route_names
            .iter()
            .filter_map(|n| lanes.iter().position(|l| &l.name == n))
            .collect();
        let c = route.point_at(gap.conflict_s);
        let conflicts = gap
            .conflict_lanes
            .iter()
            .filter_map(|n| lanes.iter().position(|l| &l.name == n))
            .map(|i| (i, lanes[i].line.project(c).s))
            .collect();
        let lights = route_names
            .iter()
            .filter_map(|n| lanes.iter().position(|l| &l.name == n))
            .filter_map(|i| {
                let st = lanes[i].stop.filter(|st| st.kind == StopKind::Signal)?;
                Some((route.project(lanes[i].line.point_at(st.s)).s, i, None))
            })
            .collect();
        Baseline {
            lights,
            route,
            route_lanes,
            gap: gap.clone(),
            s,
            committed: s > gap.commit_s,
            params: ActorParams {
                desired_speed: 10.0,
                headway_s: 1.2,
                min_gap_m: 2.0,
                max_accel: 2.0,
                comfort_decel: 2.5,
                max_decel: 6.0,
                detection_range_m: 40.0,
                politeness: 0.0,
                reaction_delay_steps: 0,
                late_reactor: false,
            },
            conflicts,
        }
    }

    /// Speed limit of the route lane closest to the route point at `s`.
    fn limit_at(&self, lanes: &[LaneGeo], s: f64) -> f64 {
        let p = self.route.point_at(s);
        self.route_lanes
            .iter()
            .map(|&i| (lanes[i].line.project(p).d.abs(), lanes[i].speed_limit))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or(10.0, |l| l.1)
    }

    /// True when every conflict lane has an acceptable gap for the ego now.
    pub fn gap_ok(&self, world: &World) -> bool {
        let e = &world.ego;
        let (elen, ewid, v) = (e.length, e.width, e.pose.speed);
        let here = V2::new(e.pose.x, e.pose.y);
        // Crossing: time to clear the conflict point from here at 1.5 m/s².
        let d = (self.gap.conflict_s - self.s).max(0.0) + elen;
        let a = 1.5;
        let t_clear = (-v + (v * v + 2.0 * a * d).sqrt()) / a;
        for &(lane, s_c) in &self.conflicts {
            let line = &world.lanes[lane].line;
            // Rolling merge: the conflict point is beside the ego.
            let s_c = if self.gap.rolling {
                line.project(here).s
            } else {
                s_c
            };
            for act in world.actors.iter().filter(|x| x.active && x.lane == lane) {
                let ds = s_c - act.s;
                let half = act.veh.length / 2.0;
                let va = act.veh.pose.speed;
                if self.gap.rolling {
                    if ds >= 0.0 {
                        let lag = ds - half - elen / 2.0;
                        let need = 2.0 + va * self.gap.critical_gap_s + (va - v).max(0.0);
                        if lag < need {
                            return false;
                        }
                    } else {
                        let lead = -ds - half - elen / 2.0;
                        if lead < self.gap.min_lead_gap_m + (v - va).max(0.0) {
                            return false;
                        }
                    }
                } else if ds > half + ewid {
                    if ds > 250.0 {
                        continue;
                    }
                    let t_a = (ds - half - ewid) / va.max(0.1);
                    if t_a < self.gap.critical_gap_s.max(t_clear + 1.0) {
                        return false;
                    }
                } else if ds > -(half + elen) {
                    return false; // in the conflict zone now
                } else if -ds - half - elen / 2.0 < self.gap.min_lead_gap_m {
                    return false; // too close ahead
                }
            }
        }
        true
    }

    /// Rolling merge: pick the nearest gap in the target lane that is big
    /// enough and line up with it (follow its front actor, or ease off if
    /// the gap is behind). No suitable gap: no constraint.
    fn slot_accel(&self, world: &World, p: &ActorParams) -> f64 {
        let e = &world.ego;
        let (elen, v) = (e.length, e.pose.speed);
        let me = V2::new(e.pose.x, e.pose.y);
        let mut best: Option<(f64, f64)> = None; // (|mid − se|, accel)
        for &(lane, _) in &self.conflicts {
            let se = world.lanes[lane].line.project(me).s;
            let mut cars: Vec<(f64, f64, f64)> = world
                .actors
                .iter()
                .filter(|x| x.active && x.lane == lane && (x.s - se).abs() < 120.0)
                .map(|x| (x.s, x.veh.length, x.veh.pose.speed))
                .collect();
            cars.sort_by(|a, b| a.0.total_cmp(&b.0));
            for w in cars.windows(2) {
                let (r, f) = (w[0], w[1]);
                let g = f.0 - r.0 - (f.1 + r.1) / 2.0;
                let need = elen + 2.0 + r.2 * self.gap.critical_gap_s + self.gap.min_lead_gap_m;
                if g < need {
                    continue;
                }
                let mid = (f.0 - f.1 / 2.0 + r.0 + r.1 / 2.0) / 2.0;
                let front_gap = f.0 - f.1 / 2.0 - se - elen / 2.0;
                let a = if front_gap > 0.0 {
                    idm_accel(p, v, Some((front_gap, f.2)))
                } else {
                    -1.0
                };
                let key = (mid - se).abs();
                if best.is_none_or(|b| key < b.0) {
                    best = Some((key, a));
                }
            }
        }
        best.map_or(f64::INFINITY, |b| b.1)
    }

    /// The ego's next pose.
    pub fn step(&mut self, world: &World) -> Pose {
        let now = world.ego.pose;
        let len = world.ego.length;
        let mut p = self.params;
        p.desired_speed = self.limit_at(&world.lanes, self.s);
        let corridor = Corridor {
            line: &self.route,
            s: self.s,
            length: len,
            half_width: 1.75,
            range: p.detection_range_m,
            fully_inside: false,
        };
        let me = V2::new(now.x, now.y);
        let mut lead: Option<(f64, f64)> = world
            .actors
            .iter()
            .filter(|a| a.active)
            .filter_map(|a| corridor.probe(me, &a.veh))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let window = if self.gap.rolling { 40.0 } else { 1.5 };
        if !self.committed && self.s + len / 2.0 > self.gap.commit_s - window {
            self.committed = self.gap_ok(world);
        }
        let mut consider = |l: (f64, f64)| {
            if lead.is_none_or(|m| l.0 < m.0) {
                lead = Some(l);
            }
        };
        let mut a_slot = f64::INFINITY;
        if !self.committed {
            // The stop line (front bumper stops on it), once it is within
            // braking distance + 10 m.
            let stop = (self.gap.commit_s - self.s - len / 2.0).max(0.0) + p.min_gap_m;
            if stop <= now.speed * now.speed / (2.0 * p.comfort_decel) + 10.0 + p.min_gap_m {
                consider((stop, 0.0));
            }
            if self.gap.rolling && self.s + len / 2.0 > self.gap.commit_s - window {
                a_slot = self.slot_accel(world, &p);
            }
        }
        // Lights on the route: hold at red (unless it can no longer stop)
        // and at an amber it can stop for at 3 m/s² when it first sees it.
        let front = self.s + len / 2.0;
        for (ls, lane, amber_go) in &mut self.lights {
            let gap = *ls - front;
            if !(-0.5..=60.0).contains(&gap) {
                *amber_go = None;
                continue;
            }
            let need = now.speed * now.speed / (2.0 * gap.max(0.1));
            let state = world
                .lane_signal(*lane)
                .map_or(SignalState::Unknown, |s| s.0);
            let hold = match state {
                SignalState::Red | SignalState::Unknown => {
                    *amber_go = None;
                    need <= p.max_decel || now.speed < 0.5
                }
                SignalState::Amber => !*amber_go.get_or_insert(need > AMBER_STOP_DECEL),
                SignalState::Green => {
                    *amber_go = None;
                    false
                }
            };
            if hold {
                consider((gap.max(0.0) + p.min_gap_m - 1.0, 0.0));
            }
        }
        let a = idm_accel(&p, now.speed, lead).min(a_slot);
        let (ds, v1) = integrate(now.speed, a);
        self.s += ds;
        let q = self.route.point_at(self.s);
        Pose {
            x: q.x,
            y: q.y,
            heading: self.route.heading_at(self.s),
            speed: v1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(x: f32, y: f32, heading: f32, speed: f32) -> Waypoint {
        Waypoint {
            t: 0.1,
            x,
            y,
            heading,
            speed,
            accel: 0.0,
            curvature: 0.0,
        }
    }

    #[test]
    fn perfect_tracking_lands_on_the_first_waypoint() {
        let now = Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            speed: 10.0,
        };
        let p = track(Controller::Perfect, now, &[wp(1.0, 0.1, 0.05, 10.5)]);
        assert_eq!((p.x, p.y, p.speed), (1.0, 0.1f32 as f64, 10.5));
    }

    #[test]
    fn bicycle_turns_towards_a_plan_on_the_left_and_keeps_speed() {
        let now = Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            speed: 10.0,
        };
        let plan: Vec<_> = (1..=30)
            .map(|k| {
                let t = k as f32 * 0.1;
                wp(10.0 * t, 0.5 * t * t, 0.1 * t, 10.0)
            })
            .collect();
        let p = track(Controller::Bicycle, now, &plan);
        assert!(p.heading > 0.0 && p.y > 0.0, "{p:?}");
        assert!((p.x - 1.0).abs() < 0.05 && (p.speed - 10.0).abs() < 1e-9);
        // Empty plan: brake.
        let s = track(Controller::Bicycle, now, &[]);
        assert!(s.speed < 10.0);
    }
}
