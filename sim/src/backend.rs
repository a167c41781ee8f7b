//! Where plans come from: the engine in process, or `plannerd` over IPC.
//! Every model parameter the simulator varies travels in `Scene.params`,
//! so both backends see the same problem.

use rp_planner::{Engine, EngineConfig, ExplicitParams, ModelParams, OnlineCalibration, Weights};
use rp_proto::{Plan, PlanResponse, Scene};

/// A source of plans for owned scenes.
pub trait PlannerBackend {
    /// Plans one scene; an `Err` is a transport or rejection failure (the
    /// ego then brakes for that step).
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String>;
}

/// The engine in this process, one per worker thread, `threads: 1`, no
/// deadline by default (plans are then bit-identical run to run). It keeps
/// the online calibration of the stream it plans (reset by each new
/// episode's id and clock), as the daemon does per client.
pub struct InProcess {
    engine: Engine,
    budget_ns: Option<u64>,
    stream: Box<OnlineCalibration>,
    out: Box<PlanResponse>,
}

/// Model parameters of the in-process engine that the simulator may set
/// (each `None` / `false` keeps the engine's default).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Tuning {
    /// Collision energy γ.
    pub gamma: Option<f32>,
    /// LBP iteration cap.
    pub lbp_cap: Option<u32>,
    /// Approximate mode's pruned unary mass.
    pub prune_mass: Option<f32>,
    /// Yield doubt ε of the reactive objective.
    pub yield_doubt: Option<f32>,
    /// Turns the online calibration on or off (`ModelParams::online.enabled`;
    /// `None` keeps what `params` or the engine's default says).
    pub online: Option<bool>,
    /// Model parameters replacing the engine's defaults (the fields above
    /// then apply on top).
    pub params: Option<ModelParams>,
    /// Which of `params`' γ, w_s and λ_c the params file set itself (they
    /// win over the weights'; [`ExplicitParams::of_params`]).
    pub params_explicit: ExplicitParams,
}

impl InProcess {
    /// An engine with default parameters, the given unary weights and,
    /// if given, collision energy γ.
    pub fn new(weights: Weights, gamma: Option<f32>) -> Result<InProcess, String> {
        InProcess::tuned(
            weights,
            Tuning {
                gamma,
                ..Tuning::default()
            },
        )
    }

    /// An engine with the given unary weights and model parameters.
    pub fn tuned(weights: Weights, tuning: Tuning) -> Result<InProcess, String> {
        let mut config = EngineConfig {
            weights,
            // An explicit γ wins over the one a weights file carries.
            explicit: ExplicitParams {
                gamma: tuning.params_explicit.gamma || tuning.gamma.is_some(),
                ..tuning.params_explicit
            },
            threads: 1,
            ..EngineConfig::default()
        };
        if let Some(p) = tuning.params {
            config.params = p;
        }
        if let Some(g) = tuning.gamma {
            config.params.model.gamma = g;
        }
        if let Some(c) = tuning.lbp_cap {
            config.params.lbp.max_iters = c;
        }
        if let Some(m) = tuning.prune_mass {
            config.params.lbp.prune_mass = m;
        }
        if let Some(e) = tuning.yield_doubt {
            config.params.objective.yield_doubt = e;
        }
        if let Some(on) = tuning.online {
            config.params.online.enabled = on;
        }
        Ok(InProcess {
            engine: Engine::new(config).map_err(|e| e.to_string())?,
            budget_ns: None,
            stream: Box::new(OnlineCalibration::new()),
            out: PlanResponse::new_boxed(),
        })
    }

    /// Plans every scene with this budget (request deadline = now +
    /// budget; the engine answers by the deadline less its 0.2 ms margin,
    /// with the stages that fit). `None`: no deadline.
    pub fn with_budget(mut self, budget_ns: Option<u64>) -> InProcess {
        self.budget_ns = budget_ns;
        self
    }
}

impl PlannerBackend for InProcess {
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String> {
        self.engine
            .plan_scene_online(scene, self.budget_ns, Some(&mut self.stream), &mut self.out)
            .map_err(|r| format!("rejected: {r:?}"))?;
        Ok(Plan::from_response(&self.out))
    }
}

/// A backend that answers with a fixed function of the scene (tests,
/// scripted egos).
pub struct Scripted<F: FnMut(&Scene) -> Plan>(pub F);

impl<F: FnMut(&Scene) -> Plan> PlannerBackend for Scripted<F> {
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String> {
        Ok((self.0)(scene))
    }
}

/// Plans through a running `plannerd` over iceoryx2 (`--ipc SERVICE`). The
/// daemon plans with its own configuration (weights, defaults); the scene's
/// parameter overrides travel with each request. A generous budget keeps
/// every plan at stage 2, so metrics match the in-process engine.
pub struct Ipc {
    client: rp_client::PlannerClient,
    budget: std::time::Duration,
}

/// Budget of each IPC plan: far above any plan time, so nothing degrades.
pub const IPC_BUDGET: std::time::Duration = std::time::Duration::from_secs(20);

impl Ipc {
    /// Connects to the daemon on `service`.
    pub fn connect(service: &str) -> Result<Ipc, String> {
        rp_client::PlannerClient::connect(service)
            .map(|client| Ipc {
                client,
                budget: IPC_BUDGET,
            })
            .map_err(|e| e.to_string())
    }

    /// Plans every scene with this budget instead of [`IPC_BUDGET`].
    pub fn with_budget(mut self, budget: std::time::Duration) -> Ipc {
        self.budget = budget;
        self
    }
}

impl PlannerBackend for Ipc {
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String> {
        self.client
            .plan(scene, self.budget)
            .map_err(|e| e.to_string())
    }
}
