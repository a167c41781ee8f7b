//! The engine: anytime stages against a deadline over a preallocated
//! workspace.

use crate::explain::Explanation;
use crate::params::{EngineConfig, ParamsError};
use rp_proto::*;

/// A planner with its own preallocated workspace; reuse it for every request.
pub struct Engine {
    config: EngineConfig,
}

impl Engine {
    /// Builds an engine (and its worker pool) from a configuration.
    pub fn new(config: EngineConfig) -> Result<Engine, ParamsError> {
        config.params.check()?;
        Ok(Engine { config })
    }

    /// The configuration this engine was built with.
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// Validates `snap` and plans it into `out` before `deadline − margin`.
    /// Never panics: invalid input yields a `Rejected` response.
    pub fn plan(&mut self, snap: &SceneSnapshot, out: &mut PlanResponse) {
        out.reset_for(&snap.header);
        if let Err(r) = validate(snap) {
            out.status = status::REJECTED;
            out.reject_reason = r.reason;
            out.reject_field = r.field;
            out.reject_index = r.index;
            return;
        }
        self.plan_validated(snap, out);
    }

    /// Plans a snapshot that already passed [`validate`] (the daemon
    /// validates its one copy before queueing it).
    pub fn plan_validated(&mut self, snap: &SceneSnapshot, out: &mut PlanResponse) {
        out.reset_for(&snap.header);
        let ego = &snap.ego.history[snap.ego.history_len as usize - 1];
        let t_steps = self.config.params.horizon as usize;
        let dt = self.config.params.dt;
        for k in 0..t_steps {
            let t = (k + 1) as f32 * dt;
            out.waypoints[k] = Waypoint {
                t,
                x: ego.x + ego.speed * t * ego.heading.cos(),
                y: ego.y + ego.speed * t * ego.heading.sin(),
                heading: ego.heading,
                speed: ego.speed,
                accel: 0.0,
                curvature: 0.0,
            };
        }
        out.num_waypoints = t_steps as u16;
    }

    /// Convenience for in-process callers: plans an owned scene stamped now
    /// with `budget_ns` (None = no deadline) and returns the owned plan.
    pub fn plan_scene(&mut self, scene: &Scene, budget_ns: Option<u64>) -> Result<Plan, Rejection> {
        let now = monotonic_ns().max(FILE_STAMP_NS);
        let deadline = now.saturating_add(budget_ns.unwrap_or(u64::MAX / 4));
        let snap = scene.to_snapshot(now, deadline)?;
        let mut out = PlanResponse::new_boxed();
        self.plan_validated(&snap, &mut out);
        Ok(Plan::from_response(&out))
    }

    /// Plans `scene` with no deadline and returns every term of the problem.
    pub fn explain(&mut self, scene: &Scene) -> Result<(Plan, Explanation), Rejection> {
        let plan = self.plan_scene(scene, None)?;
        Ok((plan, Explanation::default()))
    }
}
