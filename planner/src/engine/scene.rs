//! Scene set-up: the ego frame, agent states, map context and safety
//! envelope of one request in the workspace.

use super::workspace::Workspace;
use crate::energy::MapContext;
use crate::geometry::{Frame, Obb};
use crate::params::ModelParams;
use crate::rule::RulePlanner;
use crate::sampler::{self, AgentInit};
use glam::Vec2;
use rp_proto::*;

/// Converts the validated snapshot into the planning frame.
#[inline(never)] // a frame of its own for instruction counts per stage
pub(super) fn setup_scene(ws: &mut Workspace, snap: &SceneSnapshot) {
    let stamp = snap.header.stamp_ns;
    let ego_now = &snap.ego.history[(snap.ego.history_len as usize).clamp(1, MAX_HISTORY) - 1];
    let frame = Frame::new(Vec2::new(ego_now.x, ego_now.y), ego_now.heading);
    ws.frame = frame;
    ws.inits.clear();
    let to_init = |a: &AgentState| {
        let n = (a.history_len as usize).clamp(1, MAX_HISTORY);
        let mut hist = [(0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32); MAX_HISTORY];
        for (h, p) in hist.iter_mut().zip(&a.history[..n]) {
            let q = frame.to_local(Vec2::new(p.x, p.y));
            let t = (p.stamp_ns as i128 - stamp as i128) as f64 * 1e-9;
            *h = (t as f32, q.x, q.y, p.heading - frame.heading, p.speed);
        }
        sampler::estimate_state(&hist[..n], a.length, a.width, a.class, a.id)
    };
    ws.inits.push(to_init(&snap.ego));
    for a in snap.actors() {
        ws.inits.push(AgentInit {
            follows_observed: true,
            ..to_init(a)
        });
    }
    ws.nodes = ws.inits.len();
    let map = &mut ws.map;
    map.clear();
    for l in snap.lanes() {
        let s = map.lane_points.len();
        for p in &l.points[..(l.num_points as usize).min(MAX_LANE_POINTS)] {
            map.lane_points.push(frame.to_local(Vec2::new(p.x, p.y)));
        }
        map.lanes.push(crate::map::LaneInfo {
            start: s,
            end: map.lane_points.len(),
            limit: l.speed_limit,
            half_width: 0.5 * l.width,
            succ: l.successors,
            n_succ: l.num_successors.min(MAX_LANE_LINKS as u8),
            yield_to: l.yield_to,
            n_yield: l.num_yield_to.min(MAX_YIELD_LINKS as u8),
            stop_kind: l.stop_kind,
            stop_s: l.stop_s,
            signal: l.signal,
        });
    }
    for b in snap.boundaries() {
        let pts = &b.points[..(b.num_points as usize).min(MAX_BOUNDARY_POINTS)];
        for w in pts.windows(2) {
            let (a, c) = (Vec2::new(w[0].x, w[0].y), Vec2::new(w[1].x, w[1].y));
            map.boundary_segs
                .push((frame.to_local(a), frame.to_local(c)));
        }
        if b.closed == 1 && pts.len() >= 3 {
            let (a, c) = (pts[pts.len() - 1], pts[0]);
            map.boundary_segs.push((
                frame.to_local(Vec2::new(a.x, a.y)),
                frame.to_local(Vec2::new(c.x, c.y)),
            ));
        }
    }
    for o in &snap.obstacles[..(snap.header.num_obstacles as usize).min(MAX_OBSTACLES)] {
        let c = frame.to_local(Vec2::new(o.x, o.y));
        map.obstacles.push(Obb::new(
            c.x,
            c.y,
            o.heading - frame.heading,
            o.length,
            o.width,
        ));
    }
    map.goal_kind = snap.goal.kind;
    for p in &snap.goal.points[..(snap.goal.num_points as usize).min(MAX_GOAL_POINTS)] {
        map.goal_points.push(frame.to_local(Vec2::new(p.x, p.y)));
    }
    if map.goal_points.is_empty() && map.goal_kind != goal_kind::ROUTE {
        map.goal_kind = goal_kind::NONE;
    }
    let p = ws.params;
    let horizon_s = p.model.dt * p.model.horizon as f32;
    // Lane paths: long enough for the fastest lane-following sample.
    let path_len =
        |v: f32| v * horizon_s + 0.5 * sampler::LANE_ACCEL[1] * horizon_s * horizon_s + 10.0;
    let route = snap.route_lanes();
    map.point_goal_route = p.map.point_goal_route;
    for (n, init) in ws.inits.iter().enumerate() {
        let r = if n == 0 { Some(route) } else { None };
        map.build_paths(
            Vec2::new(init.x, init.y),
            init.heading,
            path_len(init.speed),
            r,
        );
    }
    map.build_stops(&ws.inits);
    if !route.is_empty() {
        map.build_route(route, Vec2::ZERO, path_len(ws.inits[0].speed) + 20.0);
    }

    // The previous plan at this plan's steps (stamp + k·dt), in this frame.
    let pp = &snap.prev_plan;
    let npp = (pp.num_waypoints as usize).min(MAX_WAYPOINTS);
    if npp > 0 {
        let age = (stamp.saturating_sub(pp.stamp_ns)) as f64 * 1e-9;
        let wps = &pp.waypoints[..npp];
        for step in 1..=p.model.horizon as usize {
            let tq = (age + p.model.dt as f64 * step as f64) as f32;
            let at = wps
                .windows(2)
                .find(|w| w[0].t <= tq && tq <= w[1].t)
                .map(|w| {
                    let u = ((tq - w[0].t) / (w[1].t - w[0].t).max(1e-6)).clamp(0.0, 1.0);
                    let q = Vec2::new(
                        w[0].x + u * (w[1].x - w[0].x),
                        w[0].y + u * (w[1].y - w[0].y),
                    );
                    frame.to_local(q)
                });
            map.prev_at.push(at);
        }
    }
    let rollout_s = p.model.dt * RulePlanner::rollout_steps(&p) as f32;
    ws.safety.build(
        &ws.map,
        &ws.inits,
        &p.safety,
        p.model.dt,
        rollout_s.max(horizon_s),
    );
    ws.stack.read(
        snap.modes(),
        &ws.inits,
        &frame,
        p.model.dt,
        p.model.horizon as usize,
    );
}

/// The farthest the ego may legally get over the horizon, m: what its
/// lane-following sample that targets the limit covers (the lowest limit
/// on its lane path ahead, or its lane's), so that no faster sample gets
/// more goal credit than a legal one; ∞ without lanes.
pub(super) fn legal_reach(map: &MapContext, ego: &AgentInit, p: &ModelParams) -> f32 {
    let lim = match map.path_limit.first() {
        Some(&l) if l.is_finite() => Some(l),
        _ => map.speed_limit_near(Vec2::new(ego.x, ego.y)),
    };
    let Some(lim) = lim else {
        return f32::INFINITY;
    };
    let (mut v, mut d) = (ego.speed.max(0.0), 0.0f32);
    for _ in 0..p.model.horizon {
        let v1 = sampler::toward(v, lim, p.model.dt);
        d += 0.5 * (v + v1) * p.model.dt;
        v = v1;
    }
    d
}
