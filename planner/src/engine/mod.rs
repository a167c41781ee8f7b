//! The engine: anytime stages against a deadline over a preallocated
//! workspace (DESIGN §5).
//!
//! * Stage 0 (always): the rule-based planner ([`crate::rule`]): IDM
//!   proposals along the lane path and the keep-speed / comfortable stop /
//!   hard stop samples, scored against constant-velocity forecasts. Mode
//!   `rule` answers with it alone.
//! * Stage 1: samples, unaries, ego–actor energies, non-reactive objective
//!   with marginals `softmax(−U_i)`; started only if its estimate fits.
//! * Stage 2: actor–actor energies, LBP (deadline checked before every
//!   iteration), the requested objective.
//!
//! Every stage starts only when its estimate (one model per term of the
//! work, [`WorkCounts`]) fits, checks the clock per node, pair and LBP
//! iteration, and is abandoned when the deadline (or the caller's
//! preemption hook) says stop: the answer is the last complete stage. When
//! not even set-up and stage 0 fit, the answer is the ego's hard stop.
//!
//! Everything is computed in the ego frame (ego at the origin heading +x),
//! so the plan is invariant to moving the whole scene; outputs are mapped
//! back to the world frame.
//!
//! The module by job: `costs` (what each stage costs, learned online),
//! `deadline` (where planning must stop), `workspace` (the preallocated
//! state of one request), `scene` (set-up in the ego frame), `stage0` (the
//! rule planner's stage), `graph` (candidate pairs, energies, pruning),
//! `stages` (stages 1 and 2: unaries, ego–actor energies, LBP,
//! objectives), `calibration` (the online calibration's hooks),
//! `validator` (the last check of the chosen plan) and `output` (writing
//! the response). This file holds the engine and its public entry points.

mod calibration;
mod costs;
mod deadline;
mod graph;
mod output;
mod scene;
mod stage0;
mod stages;
mod validator;
mod workspace;

use crate::energy::MapContext;
use crate::explain::{self, Explanation};
use crate::geometry::Frame;
use crate::online::OnlineCalibration;
use crate::params::{EngineConfig, ModelParams, ParamsError};
use crate::pool::WorkPool;
use crate::safety::SafetyContext;
use crate::sampler::AgentInit;
use calibration::{apply_temperature, record_predictions};
use costs::{CostModel, ESTIMATE_SAFETY};
use deadline::{now_ns, Clock, Guard};
use graph::plan_params;
use output::{write_answer, write_fallback};
use rp_proto::*;
use scene::setup_scene;
use stage0::stage0;
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64};
use validator::validate_answer;
use workspace::Workspace;

pub use costs::{CostEstimates, Estimator, WorkCounts};
pub use deadline::PreemptHook;
pub use output::write_rejection;

/// A validated snapshot as a server hands it to [`Engine::plan_request`].
pub struct Request<'a> {
    /// The snapshot, already through `validate`.
    pub snap: &'a SceneSnapshot,
    /// When it was taken in (CLOCK_MONOTONIC ns): the request is expired
    /// only if its deadline had passed by then.
    pub received_ns: u64,
    /// The calibration state of the stream it belongs to (one per client
    /// and episode, [`OnlineCalibration`]): the snapshot first updates it,
    /// and the plan uses and extends its per-track estimates
    /// (`ModelParams::online`).
    pub stream: Option<&'a mut OnlineCalibration>,
}

/// A planner with its own preallocated workspace; reuse it for every request.
pub struct Engine {
    config: EngineConfig,
    pool: WorkPool,
    ws: Workspace,
    costs: CostModel,
}

impl Engine {
    /// Builds an engine (and its worker pool) from a configuration.
    pub fn new(config: EngineConfig) -> Result<Engine, ParamsError> {
        let mut config = config;
        // A weights file that sets γ / w_s / λ_c carries them as part of
        // the model, unless the configuration set them itself.
        config.params = config.weights.apply_to(&config.params, config.explicit);
        config.params.check()?;
        let threads = config.threads.max(1);
        let pool = WorkPool::new(threads, "rp-engine").map_err(|e| ParamsError {
            field: "threads",
            problem: e.to_string(),
        })?;
        Ok(Engine {
            config,
            pool,
            ws: Workspace::new(threads),
            costs: CostModel::default(),
        })
    }

    /// The stage-cost estimates the next request's stage decisions use.
    pub fn cost_estimates(&self) -> CostEstimates {
        self.costs.snapshot(now_ns())
    }

    /// The cost model as it stands, to price requests before planning them.
    pub fn estimator(&self) -> Estimator {
        Estimator {
            costs: self.costs,
            params: self.config.params,
        }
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
            write_rejection(out, &r);
            return;
        }
        self.plan_validated(snap, out);
    }

    /// Plans a snapshot that already passed `validate` (the daemon
    /// validates its one copy before queueing it).
    pub fn plan_validated(&mut self, snap: &SceneSnapshot, out: &mut PlanResponse) {
        self.plan_validated_preemptible(snap, out, &mut |_, _| u64::MAX);
    }

    /// Like [`Engine::plan_validated`], and at every preemption point (on
    /// the calling thread, between phases and node batches, at most a few
    /// ms apart) asks `hook(estimator, now)` for the latest time planning
    /// should end; the plan then stops by the earliest of that and
    /// `deadline − margin` and answers with its last complete stage. The
    /// estimator prices other requests (the daemon's other clients).
    pub fn plan_validated_preemptible(
        &mut self,
        snap: &SceneSnapshot,
        out: &mut PlanResponse,
        hook: &mut PreemptHook<'_>,
    ) {
        let request = Request {
            snap,
            received_ns: now_ns(),
            stream: None,
        };
        self.plan_request(request, out, hook);
    }

    /// Plans a validated request as [`Engine::plan_validated_preemptible`]
    /// does, with the time it was taken in and the calibration state of its
    /// stream. `expired` means the deadline had passed when it was taken in;
    /// a request whose deadline passes later (in a queue, during the copy)
    /// is owed an answer, however late: the cheapest safe plan when not even
    /// stage 0 fits.
    pub fn plan_request(
        &mut self,
        request: Request<'_>,
        out: &mut PlanResponse,
        hook: &mut PreemptHook<'_>,
    ) {
        let deadline = request
            .snap
            .header
            .deadline_ns
            .saturating_sub(self.config.margin_ns);
        self.run(request, deadline, out, hook);
    }

    /// Convenience for in-process callers: plans an owned scene stamped now
    /// with `budget_ns` (None = no deadline) and returns the owned plan.
    pub fn plan_scene(&mut self, scene: &Scene, budget_ns: Option<u64>) -> Result<Plan, Rejection> {
        let mut out = PlanResponse::new_boxed();
        self.plan_scene_into(scene, budget_ns, &mut out)?;
        Ok(Plan::from_response(&out))
    }

    /// Like [`Engine::plan_scene`] but into a caller-owned response.
    pub fn plan_scene_into(
        &mut self,
        scene: &Scene,
        budget_ns: Option<u64>,
        out: &mut PlanResponse,
    ) -> Result<(), Rejection> {
        self.plan_scene_online(scene, budget_ns, None, out)
    }

    /// Like [`Engine::plan_scene_into`], with the calibration state of the
    /// scene's stream (see [`Request::stream`]).
    pub fn plan_scene_online(
        &mut self,
        scene: &Scene,
        budget_ns: Option<u64>,
        stream: Option<&mut OnlineCalibration>,
        out: &mut PlanResponse,
    ) -> Result<(), Rejection> {
        let now = now_ns().max(FILE_STAMP_NS);
        let deadline = match budget_ns {
            Some(b) => now.saturating_add(b),
            None => u64::MAX / 2,
        };
        let snap = scene.to_snapshot(now, deadline)?;
        out.reset_for(&snap.header);
        let eff = if budget_ns.is_some() {
            deadline.saturating_sub(self.config.margin_ns)
        } else {
            u64::MAX
        };
        let request = Request {
            snap: &snap,
            received_ns: now,
            stream,
        };
        self.run(request, eff, out, &mut |_, _| u64::MAX);
        Ok(())
    }

    /// Plans `scene` with no deadline and returns the plan and every term of
    /// the problem (DESIGN §4, `plannerd explain`).
    /// Mode `rule` builds no joint model: rejected (`params.mode`).
    pub fn explain(&mut self, scene: &Scene) -> Result<(Plan, Explanation), Rejection> {
        let plan = self.plan_scene(scene, None)?;
        if plan.mode == "rule" {
            return Err(Rejection::new(
                reason::UNSUPPORTED,
                field::PARAMS_MODE,
                0,
                "explain dumps the joint model, which mode rule does not build",
            ));
        }
        let ex = explain::build(self.ws_view(), &plan);
        Ok((plan, ex))
    }

    // ---- internals used by `explain` ----
    /// The workspace of the last run as `explain` reads it.
    fn ws_view(&self) -> explain::View<'_> {
        let ws = &self.ws;
        explain::View {
            params: &ws.params,
            frame: &ws.frame,
            inits: &ws.inits,
            samples: &ws.samples,
            unary: &ws.unary,
            goal: &ws.goal,
            graph: &ws.graph,
            energy: &ws.energy,
            plan_energy: ws.plan_energy_on.then_some(&ws.plan_energy[..]),
            plan_gamma: plan_params(&ws.params, &self.config.weights).model.gamma,
            beliefs: &ws.beliefs,
            cond: &ws.cond,
            cavity: &ws.cavity,
            doubted: &ws.doubted,
            speedup_slack: &ws.speedup_slack,
            cavity_share: &ws.cavity_share,
            online: &ws.online,
            n_ego_edges: ws.n_ego_edges,
            terms: &ws.terms,
            map: &ws.map,
            ego_weights: &self.config.weights.ego,
            ego_off_road: &ws.ego_off_road,
            origin: &ws.origin,
            w_pred: self.config.weights.w_pred,
            ego_unsafe: &ws.ego_unsafe,
            safety: &ws.safety,
            rule: &ws.rule,
            validator: ws.validator,
        }
    }

    fn run(
        &mut self,
        request: Request<'_>,
        deadline: u64,
        out: &mut PlanResponse,
        hook: &mut PreemptHook<'_>,
    ) {
        let t_start = now_ns();
        let Request {
            snap,
            received_ns,
            mut stream,
        } = request;
        out.reset_for(&snap.header);
        if snap.header.flags & flags::ECHO != 0 {
            out.status = status::ECHO;
            return;
        }
        // Expired only when the request's own deadline had passed when it
        // was taken in; inside the margin, or if it passed since, there is
        // still the cheapest plan to send.
        if received_ns >= snap.header.deadline_ns {
            out.status = status::EXPIRED;
            return;
        }
        let params = self.config.params.with_overrides(&snap.params);
        let k = params.model.num_samples as usize;
        let counts = WorkCounts::of(snap, &params);
        out.mode = params.mode;
        out.num_samples = k as u16;
        out.k_cond = params.objective.k_cond;
        let g = Guard {
            clock: Clock {
                stop: AtomicU64::new(deadline),
                cut: AtomicBool::new(false),
            },
            hook: RefCell::new(hook),
            est: Estimator {
                costs: self.costs,
                params: self.config.params,
            },
        };
        // Set-up and stage 0, if they fit; else the cheapest safe plan.
        let est0 = self.costs.stage0_ns(&counts, t_start);
        if !g.poll(est0) {
            write_fallback(snap, &params, out);
            out.degrade_reason = degrade_reason::STAGE1_SKIPPED;
            out.skipped_estimate_ns = (ESTIMATE_SAFETY * est0) as u64;
            out.stage_ns[timing::TOTAL] = now_ns() - t_start;
            self.costs.stage1_skips += 1;
            return;
        }
        self.ws.params = params;
        setup_scene(&mut self.ws, snap);
        self.ws.online.clear();
        if let Some(st) = stream.as_deref_mut().filter(|_| params.online.enabled) {
            st.observe(snap, &params.online);
            for init in &self.ws.inits {
                self.ws.online.push(st.estimate(init.id, &params.online));
            }
        }
        out.edges_total = (self.ws.nodes * (self.ws.nodes - 1) / 2) as u32;

        // Stage 0.
        let mut ans = stage0(&mut self.ws, &self.config);
        let t0_end = now_ns();
        out.stage_ns[timing::STAGE0] = t0_end - t_start;
        self.costs
            .stage0
            .observe((t0_end - t_start) as f64, &counts.stage0(), t0_end);

        // Stage 1, if its estimate fits (never in mode `rule`).
        let est1 = self.costs.stage1_ns(&counts, t0_end);
        let mut skipped = (degrade_reason::NONE, 0.0f64);
        if params.mode == mode::RULE {
            out.num_samples = self.ws.rule.kinds().len() as u16;
        } else if !g.poll(est1) {
            self.costs.stage1_skips += 1;
            skipped = (degrade_reason::STAGE1_SKIPPED, ESTIMATE_SAFETY * est1);
        } else if !self.stage1(out, &counts, &g) {
            // Cut by the deadline (or preempted) mid-stage: stage 0 stands.
            self.costs.stage1_skips += 1;
            let left = g.stop_ns().saturating_sub(now_ns()) as f64;
            skipped = (
                degrade_reason::STAGE1_SKIPPED,
                (ESTIMATE_SAFETY * est1).max(left + 1.0),
            );
        } else {
            apply_temperature(&mut self.ws);
            ans = self.objective_stage1();
            ans.stage = 1;
            // Stage 2.
            let pair_units = counts.actor_pair_units();
            let now = now_ns();
            let est_pairs = self.costs.stage2_ns(pair_units, now);
            if !g.poll(est_pairs) {
                self.costs.stage2_skips += 1;
                skipped = (degrade_reason::STAGE2_SKIPPED, ESTIMATE_SAFETY * est_pairs);
            } else {
                let p0 = now_ns();
                let done = self.actor_edges(&g);
                let p1 = now_ns();
                out.stage_ns[timing::ACTOR_EDGES] = p1 - p0;
                if !done {
                    self.costs.stage2_skips += 1;
                    let left = g.stop_ns().saturating_sub(p1) as f64;
                    skipped = (
                        degrade_reason::STAGE2_SKIPPED,
                        (ESTIMATE_SAFETY * est_pairs).max(left + 1.0),
                    );
                } else {
                    if pair_units > 0.0 {
                        self.costs
                            .pair_per_unit
                            .observe((p1 - p0) as f64 / pair_units, p1);
                    }
                    let (res, settled) = self.run_lbp(&g);
                    let p2 = now_ns();
                    out.stage_ns[timing::LBP] = p2 - p1;
                    if res.iterations > 0 {
                        // The settled stop's last check is the answer.
                        let mut a2 = match settled {
                            Some(a) => a,
                            None => self.objective_stage2(),
                        };
                        a2.lbp = res;
                        a2.stage = 2;
                        ans = a2;
                        let p3 = now_ns();
                        out.stage_ns[timing::OBJECTIVE] = p3 - p2;
                    }
                }
            }
            out.edges_kept = self.ws.graph.edges.len() as u32;
            out.ego_edges = self.ws.n_ego_edges as u32;
        }
        let o0 = now_ns();
        let outcome = validate_answer(&mut self.ws, &mut ans);
        if let Some(st) = stream.filter(|_| !self.ws.online.is_empty()) {
            record_predictions(&self.ws, &ans, snap, st);
        }
        write_answer(&self.ws, &ans, out);
        out.validator = outcome.verdict;
        out.validator_rule = outcome.rule;
        out.violations = outcome.sent_mask;
        out.degrade_reason = skipped.0;
        out.skipped_estimate_ns = skipped.1.clamp(0.0, u64::MAX as f64) as u64;
        if skipped.0 == degrade_reason::NONE && out.stop_reason == stop_reason::DEADLINE {
            out.degrade_reason = degrade_reason::LBP_DEADLINE;
        } else if skipped.0 == degrade_reason::NONE && ans.stage < 2 && params.mode != mode::RULE {
            // Stage 2 ran but no LBP iteration completed before the deadline.
            out.degrade_reason = degrade_reason::LBP_DEADLINE;
        }
        let end = now_ns();
        out.stage_ns[timing::OUTPUT] = end - o0;
        out.stage_ns[timing::TOTAL] = end - t_start;
        if ans.stage >= 1 {
            self.costs.finish_ns.observe(
                (out.stage_ns[timing::OBJECTIVE] + out.stage_ns[timing::OUTPUT]) as f64 * 1.5,
                end,
            );
        }
    }
}

/// A validated scene in the planning frame, as the engine sets it up
/// before sampling (used to build training problems from recordings).
pub struct SceneInputs<'a> {
    /// The ego frame (world ↔ planning).
    pub frame: Frame,
    /// Per node (ego first): the sampler's start state.
    pub inits: &'a [AgentInit],
    /// Lanes, obstacles and goal in the planning frame.
    pub map: &'a MapContext,
    /// The effective model parameters (defaults with the scene's overrides).
    pub params: ModelParams,
    /// The safety envelope read from the scene.
    pub safety: &'a SafetyContext,
}

impl Engine {
    /// Validates `scene` and sets it up exactly as a plan would (frame,
    /// agent states, map, effective parameters) without planning it.
    pub fn scene_inputs(&mut self, scene: &Scene) -> Result<SceneInputs<'_>, Rejection> {
        let snap = scene.to_snapshot(FILE_STAMP_NS, u64::MAX / 2)?;
        validate(&snap)?;
        self.ws.params = self.config.params.with_overrides(&snap.params);
        setup_scene(&mut self.ws, &snap);
        Ok(SceneInputs {
            frame: self.ws.frame,
            inits: &self.ws.inits,
            map: &self.ws.map,
            params: self.ws.params,
            safety: &self.ws.safety,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::{self, PairGeom, PairScratch, PairSide};
    use rp_testkit::scene::highway_scene;

    const MS: u64 = 1_000_000;

    fn poison(engine: &mut Engine, at_ns: u64) {
        let c = &mut engine.costs;
        for e in [
            &mut c.sample_per_unit,
            &mut c.unary.unit[0],
            &mut c.pair_per_unit,
            &mut c.finish_ns,
        ] {
            e.mean = e.base * 1e6;
            e.at_ns = at_ns;
        }
    }

    #[test]
    fn a_stale_inflated_estimate_no_longer_skips_stages() {
        let scene = highway_scene(8, 1);
        let mut engine = Engine::new(EngineConfig::default()).unwrap();
        let budget = Some(1_000_000_000);
        assert_eq!(engine.plan_scene(&scene, budget).unwrap().stage, 2);
        // Just measured as huge: stage 1 and 2 are skipped...
        poison(&mut engine, now_ns());
        let p = engine.plan_scene(&scene, budget).unwrap();
        assert_eq!(p.stage, 0);
        assert_eq!(engine.cost_estimates().stage1_skips, 1);
        // ...but an inflation measured 2 s ago has relaxed: full plan again.
        poison(&mut engine, now_ns() - 2000 * MS);
        assert_eq!(engine.plan_scene(&scene, budget).unwrap().stage, 2);
        let c = engine.cost_estimates();
        assert!(c.stage1_unit_ns < 1e3 && c.finish_ns < 1e8, "{c:?}");
    }

    fn engine_with(gamma: Option<f32>, plan_gamma: Option<f32>) -> Engine {
        engine_on(1, gamma, plan_gamma)
    }

    fn engine_on(threads: usize, gamma: Option<f32>, plan_gamma: Option<f32>) -> Engine {
        let mut cfg = EngineConfig {
            threads,
            ..EngineConfig::default()
        };
        cfg.weights.interaction.gamma = gamma;
        cfg.weights.interaction.plan_gamma = plan_gamma;
        Engine::new(cfg).unwrap()
    }

    #[test]
    fn planning_gamma_equal_to_the_models_changes_nothing() {
        let scene = highway_scene(8, 3);
        let a = engine_with(None, None).plan_scene(&scene, None).unwrap();
        let b = engine_with(None, Some(ModelParams::default().model.gamma))
            .plan_scene(&scene, None)
            .unwrap();
        assert_eq!(a.waypoints, b.waypoints);
        assert_eq!(a.cost, b.cost);
        assert_eq!(a.predictions, b.predictions);
    }

    #[test]
    fn planning_gamma_charges_contacts_its_own_cost() {
        // On one thread the ego edges' contacts are written compacted, on
        // a pool into their candidates' slots and compacted after.
        for threads in [1, 2] {
            planning_gamma_charges_contacts_on(threads);
        }
    }

    fn planning_gamma_charges_contacts_on(threads: usize) {
        // Model γ 20, planning γ 100: the objective's ego-edge costs equal
        // the energies computed from scratch with γ = 100, the model's
        // stay those with γ = 20, and predictions follow the model.
        let scene = highway_scene(10, 5);
        let mut e = engine_on(threads, Some(20.0), Some(100.0));
        let planned = e.plan_scene(&scene, None).unwrap();
        let ws = &e.ws;
        let p = ws.params;
        assert_eq!(p.model.gamma, 20.0);
        let k = p.model.num_samples as usize;
        let kk = k * k;
        assert!(ws.n_ego_edges > 0);
        let mut contacts = 0;
        let mut scratch = PairScratch::with_capacity(MAX_SAMPLES);
        for ed in 0..ws.n_ego_edges {
            let j = ws.graph.edges[ed].j;
            let g = PairGeom::new(&ws.inits[0], &ws.inits[j], p.model.d_safe);
            let mut at = |gamma: f32| {
                let mut q = p;
                q.model.gamma = gamma;
                let mut out = vec![0.0f32; kk];
                energy::interaction_matrix(
                    &PairSide::all(ws.samples.node(0), &ws.bounds[0]),
                    &PairSide::all(ws.samples.node(j), &ws.bounds[j]),
                    &g,
                    &q,
                    &mut scratch,
                    &mut out,
                );
                out
            };
            let (model, plan) = (at(20.0), at(100.0));
            for q in 0..kk {
                assert!((ws.energy[ed * kk + q] - model[q]).abs() <= 1e-4 * model[q].max(1.0));
                let got = ws.plan_energy[ed * kk + q];
                assert!(
                    (got - plan[q]).abs() <= 1e-4 * plan[q].max(1.0),
                    "{got} vs {}",
                    plan[q]
                );
                contacts += (plan[q] - model[q] > 1.0) as usize;
            }
        }
        assert!(contacts > 0, "the scene has contacts to charge");
        assert!(planned.cost.total.is_finite());
    }
}
