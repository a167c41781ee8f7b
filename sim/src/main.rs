//! `planner-sim`: closed-loop evaluation of the reactive planner.
//!
//! ```text
//! planner-sim eval --split test            # every variant, table + CSV
//! planner-sim eval --seeds 1000..1100 --json
//! planner-sim sweep --split val            # λ_b / λ_c trade-off (SVG)
//! planner-sim render --scenario merge-tight-slow --seed 3 --variant reactive
//! planner-sim list | planner-sim dump --scenario left-turn --seed 5
//! planner-sim scene --set map --scenario map-turn-oncoming --seed 3 > turn.json
//! planner-sim record --seeds 10000..10400 --out rec/train   # training data
//! planner-sim eval --set map --split val --traffic idm-mobil  # other actors
//! ```

use anyhow::{anyhow, Context, Result};
use clap::{Args, Parser, Subcommand};
use rp_planner::{ExplicitParams, ModelParams, Weights};
use rp_sim::backend::{InProcess, PlannerBackend, Tuning};
use rp_sim::ego::Controller;
use rp_sim::episode::{run_episode_observed, Observer, SimOptions, Variant, Watch};
use rp_sim::eval::{run_all, BackendFactory, Report};
use rp_sim::predictor::Predictor;
use rp_sim::progress::Progress;
use rp_sim::record::RecordSpec;
use rp_sim::render;
use rp_sim::scenario::{
    builtin_set, load_templates, scenario_for_seed, set_split_seeds, Scenario, Template,
};
use rp_sim::traffic::Traffic;
use rp_sim::world::World;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "planner-sim",
    about = "Closed-loop simulation of the reactive planner"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run scenarios for every variant and print the paper's metrics.
    Eval(EvalArgs),
    /// Vary λ_b and λ_c and plot success against collisions (SVG + CSV).
    Sweep(SweepArgs),
    /// Write an SVG strip of one episode at t = 0, 1, 2, 3 s.
    Render(RenderArgs),
    /// List the templates.
    List(TemplateArgs),
    /// Print the concrete scenario a template and seed give (TOML).
    Dump(DumpArgs),
    /// Print the scene the ego sends at t = 0 (scene JSON, for `plannerd
    /// plan --scene`).
    Scene(DumpArgs),
    /// Record training data: per step the scene and every agent's true future.
    Record(RecordArgs),
}

#[derive(Args)]
struct RecordArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// Scenario seeds A..B (half-open). Training seeds should be disjoint
    /// from val (0..50) and test (50..300): e.g. 10000..10400.
    #[arg(long)]
    seeds: String,
    /// Output directory (one ep-SEED.rprec file per episode).
    #[arg(long)]
    out: PathBuf,
    /// Record every n-th step.
    #[arg(long, default_value_t = 1)]
    stride: u64,
}

#[derive(Args, Clone)]
struct TemplateArgs {
    /// Built-in template set: classic (the twelve) or map (road edges,
    /// routes, speed limits: four templates with their own seed splits).
    #[arg(long, default_value = "classic")]
    set: String,
    /// Directory of *.toml templates to use instead of a built-in set
    /// (seed splits as in the classic set).
    #[arg(long)]
    templates: Option<PathBuf>,
    /// Ablation of the actor model: every actor reacts at once (no reaction
    /// delay, no late reactors, full politeness). Not the benchmark: it
    /// shows how much of a result depends on how reliably actors yield.
    #[arg(long)]
    attentive_actors: bool,
    /// Actor population: cooperative (the actors as always: they react to
    /// whatever reaches into their lane), idm-mobil (IDM + MOBIL lane
    /// changes, right of way as the map gives it, no making way for a
    /// vehicle that must give way), aggressive (the same with short gaps
    /// and curves at up to 8 m/s²) or mixed (each actor drawn from the
    /// seed: 40 / 40 / 20 %). Layouts, starts and sizes stay the seed's.
    #[arg(long, default_value = "cooperative")]
    traffic: Traffic,
}

#[derive(Args, Clone)]
struct SimArgs {
    #[command(flatten)]
    tpl: TemplateArgs,
    /// Samples per agent K (32 by default to fit the 5-minute budget).
    #[arg(long, default_value_t = 32)]
    samples: u16,
    /// Horizon T, steps of 0.1 s.
    #[arg(long, default_value_t = 30)]
    horizon: u16,
    /// λ_b: weight of the expected ego–actor interaction energy.
    #[arg(long, default_value_t = 1.0)]
    lambda_b: f32,
    /// λ_c: weight of the expected actor energies (reactive terms), sent
    /// with every request. Default: not sent, so the planner uses the λ_c
    /// its weights carry: 12 for the built-in learned weights (chosen on
    /// `val` and map 1000..1200 among {4, 8, 12, 16}, docs/history/learning.md:
    /// lower values let the reactive planner force actors into hard
    /// braking for a few metres of progress), 16 for
    /// weights/handset.json (tuned on `val`).
    #[arg(long)]
    lambda_c: Option<f32>,
    /// λ_b of the non-reactive variant (default: --lambda-b); the paper
    /// tunes it separately on the validation split.
    #[arg(long)]
    nr_lambda_b: Option<f32>,
    /// Goal weight (default: the engine's).
    #[arg(long)]
    w_goal: Option<f32>,
    /// Plan tracking: perfect (first waypoint) or bicycle (pure pursuit).
    #[arg(long, default_value = "perfect")]
    controller: Controller,
    /// Nearest actors sent to the planner (within 60 m).
    #[arg(long, default_value_t = 12)]
    max_actors: usize,
    /// Collision energy γ of the in-process engine (default: the engine's,
    /// 100). A model parameter, not a request override: with --ipc it is
    /// the daemon's.
    #[arg(long)]
    gamma: Option<f32>,
    /// LBP iteration cap of the in-process engine (default: the engine's,
    /// 50); the paper unrolls a fixed few iterations.
    #[arg(long)]
    lbp_cap: Option<u32>,
    /// Approximate mode of the in-process engine: unary mass left out per
    /// actor (default 0, the exact model; 1e-6 is the speed setting).
    #[arg(long)]
    prune_mass: Option<f32>,
    /// Yield doubt ε of the in-process engine's reactive objective
    /// (default: the engine's, 0.1; 0 is the paper's): the expected
    /// ego–actor interaction is taken under (1 − ε)·p(y_i | y_0) +
    /// ε·b_i(y_i).
    #[arg(long)]
    yield_doubt: Option<f32>,
    /// Turns the in-process engine's online calibration on (per track:
    /// how far each actor has shown it responds to the ego, and how far
    /// its motion surprises the model; off by default, docs/online.md),
    /// for A/B comparisons.
    #[arg(long, conflicts_with = "no_online")]
    online: bool,
    /// Turns the in-process engine's online calibration off, whatever
    /// --params says (the other side of an A/B comparison).
    #[arg(long)]
    no_online: bool,
    /// Model weights file (JSON, rp-planner format version 2, e.g.
    /// weights/handset.json; default: the built-in weights/learned.json);
    /// --gamma, and a γ, w_s or λ_c that --params sets, override the values
    /// it carries.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Model parameters file of the in-process engine (JSON object with
    /// the groups of rp-planner's ModelParams, e.g. {"model":
    /// {"lane_follow_fraction": 0}}; absent fields keep the engine's defaults, or the weights' for
    /// γ, w_s and λ_c). The flags above apply on top; the request overrides
    /// the simulator sends (K, T, λ_b, --lambda-c, w_goal, mode) still win.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Plan through a running plannerd on this service instead of in process.
    #[arg(long)]
    ipc: Option<String>,
    /// Request budget per plan, µs (deadline = now + budget; the engine
    /// answers by the deadline less its 0.2 ms margin with the stages that
    /// fit, at least stage 0, the rule planner). Default: no deadline in
    /// process, 20 s over IPC. 300 leaves room for stage 0 only.
    #[arg(long)]
    plan_budget_us: Option<u64>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct EvalArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// Scenario split: val or test (classic: 50 / 250 scenarios, map: 40 / 200).
    #[arg(long, default_value = "test")]
    split: String,
    /// Instead of a split, the scenarios of seeds A..B (half-open).
    #[arg(long)]
    seeds: Option<String>,
    /// Comma-separated variants (default: all eight).
    #[arg(long)]
    variants: Option<String>,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    json: bool,
    /// Directory for summary.csv and episodes.csv.
    #[arg(long, default_value = "sim-results")]
    out: PathBuf,
    /// External predictor stand-in filling the actors' predicted modes:
    /// none, oracle-noisy (calibrated noisy modes around the true future)
    /// or wrong (confident modes that miss).
    #[arg(long, default_value = "none")]
    predictor: Predictor,
}

#[derive(Args)]
struct SweepArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// Scenario split.
    #[arg(long, default_value = "val")]
    split: String,
    /// Instead of a split, the scenarios of seeds A..B.
    #[arg(long)]
    seeds: Option<String>,
    /// λ_b values (λ_c held at --lambda-c).
    #[arg(long, default_value = "0.25,0.5,1,2,4,8")]
    lambda_b_values: String,
    /// λ_c values (λ_b held at --lambda-b).
    #[arg(long, default_value = "0,0.5,1,2,4")]
    lambda_c_values: String,
    /// Variants to sweep.
    #[arg(long, default_value = "reactive,nonreactive")]
    variants: String,
    /// Output directory (sweep.csv, sweep.svg).
    #[arg(long, default_value = "sim-results")]
    out: PathBuf,
}

#[derive(Args)]
struct RenderArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// Template name.
    #[arg(long)]
    scenario: Option<String>,
    /// Perturbation seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A concrete scenario file (TOML) instead of --scenario/--seed.
    #[arg(long)]
    scenario_file: Option<PathBuf>,
    /// Variant.
    #[arg(long, default_value = "reactive")]
    variant: String,
    /// Panel times, s.
    #[arg(long, default_value = "0,1,2,3")]
    times: String,
    /// Output SVG (default: render-<scenario>-<seed>-<variant>.svg).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also write the scene the ego's planner got at every step to
    /// DIR/scene-NNN.json (NNN = step), to replay one step with
    /// `plannerd explain --scene`.
    #[arg(long)]
    scenes: Option<PathBuf>,
}

#[derive(Args)]
struct DumpArgs {
    #[command(flatten)]
    tpl: TemplateArgs,
    /// Template name.
    #[arg(long)]
    scenario: String,
    /// Perturbation seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn templates(a: &TemplateArgs) -> Result<Vec<Template>> {
    let mut t = match &a.templates {
        Some(d) => load_templates(d).map_err(|e| config(format!("--templates {e}")))?,
        None => builtin_set(&a.set)
            .ok_or_else(|| config(format!("unknown --set {} (classic, map)", a.set)))?,
    };
    if a.attentive_actors {
        for t in &mut t {
            t.perturb.reaction_delay_s = [0.0, 0.0];
            t.perturb.late_fraction = 0.0;
            t.perturb.politeness = [1.0, 1.0];
        }
    }
    Ok(t)
}

fn options(a: &SimArgs) -> SimOptions {
    SimOptions {
        samples: a.samples,
        horizon: a.horizon,
        lambda_b: a.lambda_b,
        lambda_c: a.lambda_c,
        nonreactive_lambda_b: a.nr_lambda_b,
        w_goal: a.w_goal,
        controller: a.controller,
        max_actors: a.max_actors,
        ..SimOptions::default()
    }
}

/// The λ_c the planner uses under these flags: `--lambda-c`, else (in
/// process) the one the weights carry over `--params`' and the engine's
/// default; with `--ipc` and no `--lambda-c`, the daemon's (shown as such).
fn lambda_c_shown(a: &SimArgs, opts: &SimOptions) -> Result<String> {
    if let Some(l) = opts.lambda_c {
        return Ok(l.to_string());
    }
    if a.ipc.is_some() {
        return Ok("the daemon's".into());
    }
    let (weights, params, explicit) = in_process_model(a)?;
    Ok(weights
        .apply_to(&params.unwrap_or_default(), explicit)
        .objective
        .lambda_c
        .to_string())
}

/// The in-process engine's weights (`--weights`, else the built-in ones),
/// model parameters (`--params`, if given) and which of γ, w_s and λ_c
/// that file set itself (those win over the weights').
fn in_process_model(a: &SimArgs) -> Result<(Weights, Option<ModelParams>, ExplicitParams)> {
    let weights = match &a.weights {
        Some(p) => {
            let text = read_input("--weights", p)?;
            Weights::from_json(&text)
                .map_err(|e| config(format!("--weights {}: {e}", p.display())))?
        }
        None => Weights::default(),
    };
    let (params, explicit) = match &a.params {
        Some(p) => {
            let text = read_input("--params", p)?;
            let bad = |e: &dyn std::fmt::Display| config(format!("--params {}: {e}", p.display()));
            let params: ModelParams = serde_json::from_str(&text).map_err(|e| bad(&e))?;
            params.check().map_err(|e| bad(&e))?;
            // The object's keys say what the file set (the parse above
            // already rejected anything but known keys).
            let keys: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(&e))?;
            (Some(params), ExplicitParams::of_params(&keys))
        }
        None => (None, ExplicitParams::default()),
    };
    Ok((weights, params, explicit))
}

fn factory(a: &SimArgs) -> Result<Box<BackendFactory>> {
    let (weights, params, params_explicit) = in_process_model(a)?;
    if let Some(service) = &a.ipc {
        if a.gamma.is_some()
            || a.lbp_cap.is_some()
            || a.prune_mass.is_some()
            || a.yield_doubt.is_some()
            || a.online
            || a.no_online
            || a.weights.is_some()
            || a.params.is_some()
        {
            return Err(config("--gamma, --lbp-cap, --prune-mass, --yield-doubt, --online, --no-online, --weights and --params configure the in-process engine; with --ipc set them in plannerd's configuration"));
        }
        return ipc_factory(service.clone(), a.plan_budget_us);
    }
    let tuning = Tuning {
        gamma: a.gamma,
        lbp_cap: a.lbp_cap,
        prune_mass: a.prune_mass,
        yield_doubt: a.yield_doubt,
        online: match (a.online, a.no_online) {
            (true, _) => Some(true),
            (_, true) => Some(false),
            _ => None,
        },
        params,
        params_explicit,
    };
    // Fail early on a bad configuration rather than inside a worker.
    InProcess::tuned(weights, tuning).map_err(config)?;
    let budget_ns = a.plan_budget_us.map(|us| us.saturating_mul(1000));
    Ok(Box::new(move || {
        InProcess::tuned(weights, tuning)
            .map(|b| Box::new(b.with_budget(budget_ns)) as Box<dyn PlannerBackend>)
    }))
}

fn ipc_factory(service: String, budget_us: Option<u64>) -> Result<Box<BackendFactory>> {
    // Fail early when no daemon answers on the service.
    rp_sim::backend::Ipc::connect(&service).map_err(|e| anyhow!("--ipc {service}: {e}"))?;
    let budget = budget_us.map_or(
        rp_sim::backend::IPC_BUDGET,
        std::time::Duration::from_micros,
    );
    Ok(Box::new(move || {
        rp_sim::backend::Ipc::connect(&service)
            .map(|b| Box::new(b.with_budget(budget)) as Box<dyn PlannerBackend>)
    }))
}

fn parse_range(s: &str) -> Result<std::ops::Range<u64>> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| config(format!("--seeds wants A..B, got {s}")))?;
    let bound = |x: &str| {
        x.trim()
            .parse::<u64>()
            .map_err(|e| config(format!("--seeds {s}: {x}: {e}")))
    };
    let (a, b) = (bound(a)?, bound(b)?);
    if b <= a || b - a > 1_000_000 {
        return Err(config(format!(
            "--seeds {s}: need A < B and at most 1e6 seeds"
        )));
    }
    Ok(a..b)
}

fn scenarios(
    tpl: &[Template],
    set: &str,
    split: &str,
    seeds: Option<&str>,
) -> Result<(String, Vec<Scenario>)> {
    let prefix = if set == "classic" {
        String::new()
    } else {
        format!("{set} ")
    };
    let (label, range) = match seeds {
        Some(s) => (format!("{prefix}seeds {s}"), parse_range(s)?),
        None => (
            format!("{prefix}{split}"),
            set_split_seeds(set, split)
                .ok_or_else(|| config(format!("unknown split {split} (val, test)")))?,
        ),
    };
    Ok((label, range.map(|s| scenario_for_seed(tpl, s)).collect()))
}

/// The scenario of `seed` with the population of `--traffic`.
fn scenario_of(tpl: &[Template], a: &TemplateArgs, seed: u64) -> Scenario {
    scenario_for_seed(tpl, seed).with_traffic(a.traffic)
}

fn with_traffic(scs: Vec<Scenario>, traffic: Traffic) -> Vec<Scenario> {
    scs.into_iter().map(|s| s.with_traffic(traffic)).collect()
}

fn parse_variants(s: &str) -> Result<Vec<Variant>> {
    s.split(',')
        .map(|v| Variant::parse(v.trim()).map_err(|e| config(format!("--variants: {e}"))))
        .collect()
}

fn threads(a: &SimArgs) -> usize {
    a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2)
    })
}

fn eval(a: EvalArgs) -> Result<()> {
    let tpl = templates(&a.sim.tpl)?;
    let (label, scs) = scenarios(&tpl, &a.sim.tpl.set, &a.split, a.seeds.as_deref())?;
    let scs = with_traffic(scs, a.sim.tpl.traffic);
    let variants = match &a.variants {
        Some(v) => parse_variants(v)?,
        None => Variant::all(),
    };
    let opts = SimOptions {
        predictor: a.predictor,
        ..options(&a.sim)
    };
    let f = factory(&a.sim)?;
    let start = std::time::Instant::now();
    let progress = Progress::new("eval", scs.len() * variants.len(), !a.sim.quiet);
    let eps =
        run_all(&scs, &variants, &opts, &*f, threads(&a.sim), &progress).map_err(|e| anyhow!(e))?;
    let wall = start.elapsed().as_secs_f64();
    let report = Report::new(&label, &scs, &variants, eps);
    std::fs::create_dir_all(&a.out).with_context(|| a.out.display().to_string())?;
    std::fs::write(a.out.join("summary.csv"), report.summary_csv())?;
    std::fs::write(a.out.join("episodes.csv"), report.episodes_csv())?;
    if a.json {
        println!("{}", report.json());
    } else {
        print!("{}", report.table());
        println!(
            "\n{} episodes in {wall:.1} s on {} threads (K = {}, λ_b = {} (non-reactive {}), λ_c = {}); CSV in {}",
            report.episodes.len(),
            threads(&a.sim),
            opts.samples,
            opts.lambda_b,
            opts.nonreactive_lambda_b.unwrap_or(opts.lambda_b),
            lambda_c_shown(&a.sim, &opts)?,
            a.out.display()
        );
    }
    Ok(())
}

fn parse_list(s: &str) -> Result<Vec<f32>> {
    s.split(',')
        .map(|x| {
            x.trim()
                .parse::<f32>()
                .map_err(|e| config(format!("{x}: {e}")))
        })
        .collect()
}

fn sweep(a: SweepArgs) -> Result<()> {
    let tpl = templates(&a.sim.tpl)?;
    let (label, scs) = scenarios(&tpl, &a.sim.tpl.set, &a.split, a.seeds.as_deref())?;
    let scs = with_traffic(scs, a.sim.tpl.traffic);
    let variants = parse_variants(&a.variants)?;
    let base = options(&a.sim);
    let f = factory(&a.sim)?;
    let lb = parse_list(&a.lambda_b_values)?;
    let lc = parse_list(&a.lambda_c_values)?;
    let mut settings: Vec<(&str, f32, SimOptions)> = Vec::new();
    for &v in &lb {
        settings.push((
            "lambda_b",
            v,
            SimOptions {
                lambda_b: v,
                ..base.clone()
            },
        ));
    }
    for &v in &lc {
        settings.push((
            "lambda_c",
            v,
            SimOptions {
                lambda_c: Some(v),
                ..base.clone()
            },
        ));
    }
    let progress = Progress::new(
        "sweep",
        settings.len() * scs.len() * variants.len(),
        !a.sim.quiet,
    );
    let mut csv = String::from(
        "swept,value,lambda_b,lambda_c,variant,success,ttc_s,goal_m,collision,brakes\n",
    );
    let mut panels: Vec<(String, Vec<render::Series>)> = vec![
        ("λ_b sweep".into(), Vec::new()),
        ("λ_c sweep".into(), Vec::new()),
    ];
    for (which, value, opts) in &settings {
        let lambda_c = lambda_c_shown(&a.sim, opts)?;
        let eps = run_all(&scs, &variants, opts, &*f, threads(&a.sim), &progress)
            .map_err(|e| anyhow!(e))?;
        let r = Report::new(&label, &scs, &variants, eps);
        let panel = if *which == "lambda_b" { 0 } else { 1 };
        for v in &r.variants {
            let s = r.overall[v];
            csv.push_str(&format!(
                "{which},{value},{},{},{v},{:.4},{:.3},{:.3},{:.4},{:.3}\n",
                opts.lambda_b, lambda_c, s.success, s.ttc_s, s.goal_m, s.collision, s.brakes
            ));
            let series = &mut panels[panel].1;
            let idx = match series.iter().position(|(n, _)| n == v) {
                Some(i) => i,
                None => {
                    series.push((v.clone(), Vec::new()));
                    series.len() - 1
                }
            };
            series[idx]
                .1
                .push((100.0 * s.collision, 100.0 * s.success, format!("{value}")));
        }
    }
    std::fs::create_dir_all(&a.out)?;
    std::fs::write(a.out.join("sweep.csv"), &csv)?;
    let svg = render::tradeoff_plot(
        &panels
            .into_iter()
            .map(|(t, s)| {
                (
                    format!("{t} ({label})"),
                    "collision %".into(),
                    "success %".into(),
                    s,
                )
            })
            .collect::<Vec<_>>(),
    );
    std::fs::write(a.out.join("sweep.svg"), svg)?;
    print!("{csv}");
    eprintln!("wrote {0}/sweep.csv and {0}/sweep.svg", a.out.display());
    Ok(())
}

fn render_cmd(a: RenderArgs) -> Result<()> {
    let sc = match (&a.scenario_file, &a.scenario) {
        (Some(p), _) => {
            let text = read_input("--scenario-file", p)?;
            Scenario::from_toml(&text)
                .map_err(|e| config(format!("--scenario-file {}: {e}", p.display())))?
        }
        (None, Some(name)) => {
            let tpl = templates(&a.sim.tpl)?;
            let t = tpl
                .iter()
                .find(|t| &t.name == name)
                .ok_or_else(|| config(format!("no template {name} (see planner-sim list)")))?;
            t.generate(a.seed).with_traffic(a.sim.tpl.traffic)
        }
        (None, None) => return Err(config("give --scenario NAME or --scenario-file FILE")),
    };
    let variant = Variant::parse(&a.variant).map_err(|e| config(format!("--variant: {e}")))?;
    let opts = options(&a.sim);
    let mut backend = if !variant.needs_planner() {
        None
    } else {
        Some(factory(&a.sim)?().map_err(|e| anyhow!(e))?)
    };
    if let Some(dir) = &a.scenes {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    let mut frames = Vec::new();
    let mut step = 0usize;
    let mut write_error: Option<anyhow::Error> = None;
    let mut write_scene = |_: &World, scene: Option<&rp_proto::Scene>| {
        let (Some(dir), Some(scene)) = (&a.scenes, scene) else {
            return;
        };
        let path = dir.join(format!("scene-{step:03}.json"));
        step += 1;
        let written = serde_json::to_string_pretty(scene)
            .map_err(anyhow::Error::from)
            .and_then(|text| std::fs::write(&path, text).map_err(anyhow::Error::from));
        if let Err(e) = written {
            write_error.get_or_insert(e.context(path.display().to_string()));
        }
    };
    let observer: Option<Observer<'_>> = Some(&mut write_scene);
    let res = match backend.as_mut() {
        Some(b) => run_episode_observed(
            &sc,
            variant,
            Some(&mut **b),
            &opts,
            Watch {
                frames: Some(&mut frames),
                observer,
                past_end_steps: 0,
            },
        ),
        None => run_episode_observed(
            &sc,
            variant,
            None,
            &opts,
            Watch {
                frames: Some(&mut frames),
                observer,
                past_end_steps: 0,
            },
        ),
    }
    .map_err(|e| anyhow!(e))?;
    if let Some(e) = write_error {
        return Err(e);
    }
    let world = World::new(&sc).map_err(|e| anyhow!(e))?;
    let times: Vec<f64> = parse_list(&a.times)?.iter().map(|t| *t as f64).collect();
    let title = format!(
        "{} seed {} — {}: {:?} at {:.1} s, goal {:.1} m, {} actor brake events",
        sc.template,
        sc.seed,
        variant.name(),
        res.outcome,
        res.time_s,
        res.goal_m,
        res.brakes
    );
    let svg = render::strip(&title, &world, &sc.goal, &frames, &times);
    let out = a.out.unwrap_or_else(|| {
        PathBuf::from(format!(
            "render-{}-{}-{}.svg",
            sc.template,
            sc.seed,
            variant.name()
        ))
    });
    std::fs::write(&out, svg).with_context(|| out.display().to_string())?;
    println!("{title}\nwrote {}", out.display());
    Ok(())
}

fn record_cmd(a: RecordArgs) -> Result<()> {
    use rayon::prelude::*;
    use rp_proto::record::{RecordWriter, KIND_FUTURES};
    let tpl = templates(&a.sim.tpl)?;
    let range = parse_range(&a.seeds)?;
    if range.start < 300 {
        eprintln!(
            "warning: seeds {} overlap val (0..50) / test (50..300)",
            a.seeds
        );
    }
    let base = options(&a.sim);
    let f = factory(&a.sim)?;
    std::fs::create_dir_all(&a.out).with_context(|| a.out.display().to_string())?;
    let seeds: Vec<u64> = range.collect();
    let progress = Progress::new("record", seeds.len(), !a.sim.quiet);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads(&a.sim))
        .build()?;
    let start = std::time::Instant::now();
    let horizon = a.sim.horizon as usize;
    let results: Vec<Result<(String, String, usize)>> = pool.install(|| {
        seeds
            .par_iter()
            .with_max_len(1)
            .map_init(
                || None::<Box<dyn PlannerBackend>>,
                |slot, &seed| -> Result<(String, String, usize)> {
                    let sc = scenario_of(&tpl, &a.sim.tpl, seed);
                    let (variant, opts) = rp_sim::record::ego_mix(seed, &base);
                    let backend: Option<&mut dyn PlannerBackend> = if !variant.needs_planner() {
                        None
                    } else {
                        if slot.is_none() {
                            *slot = Some(f().map_err(|e| anyhow!(e))?);
                        }
                        slot.as_deref_mut().map(|b| b as &mut dyn PlannerBackend)
                    };
                    let (res, frames) = rp_sim::record::record_episode(
                        &sc,
                        variant,
                        backend,
                        &opts,
                        RecordSpec {
                            horizon,
                            stride: a.stride,
                            episode: seed,
                        },
                    )
                    .map_err(|e| anyhow!("{}: {e}", sc.label()))?;
                    let path = a
                        .out
                        .join(format!("ep-{seed:07}.{}", rp_proto::record::EXTENSION));
                    let mut w = RecordWriter::create(&path, KIND_FUTURES)?;
                    for fr in &frames {
                        w.write(fr)?;
                    }
                    w.finish()?;
                    progress.inc();
                    Ok((variant.name(), format!("{:?}", res.outcome), frames.len()))
                },
            )
            .collect()
    });
    let mut by: std::collections::BTreeMap<String, (usize, usize, usize)> = Default::default();
    let mut total = 0;
    for r in results {
        let (v, outcome, n) = r?;
        let e = by.entry(v).or_default();
        e.0 += 1;
        e.1 += (outcome == "Collision") as usize;
        e.2 += n;
        total += n;
    }
    println!(
        "{} episodes, {total} frames in {:.1} s into {} (traffic {})",
        seeds.len(),
        start.elapsed().as_secs_f64(),
        a.out.display(),
        a.sim.tpl.traffic
    );
    for (v, (n, c, fr)) in by {
        println!("  ego {v:<12} {n:>5} episodes ({c} collisions), {fr:>6} frames");
    }
    Ok(())
}

/// A mistake in the command line or in a file it names (exit code 2).
#[derive(Debug)]
struct ConfigError(String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

/// A [`ConfigError`] saying `msg`.
fn config(msg: impl std::fmt::Display) -> anyhow::Error {
    ConfigError(msg.to_string()).into()
}

/// The text of the input file `path` given with `flag`; a configuration
/// error naming both when it cannot be read.
fn read_input(flag: &str, path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| config(format!("{flag} {}: {e}", path.display())))
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("planner-sim: {e:#}");
            let config = e.downcast_ref::<ConfigError>().is_some();
            std::process::ExitCode::from(if config { 2 } else { 1 })
        }
    }
}

fn run() -> Result<()> {
    // A closed stdout (`planner-sim list | head`) ends the process quietly,
    // as for other command-line tools, instead of a panic in `println!`.
    // SAFETY: restoring a signal's default disposition at start-up, before
    // any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    match Cli::parse().cmd {
        Cmd::Eval(a) => eval(a),
        Cmd::Sweep(a) => sweep(a),
        Cmd::Render(a) => render_cmd(a),
        Cmd::Record(a) => record_cmd(a),
        Cmd::List(a) => {
            for t in templates(&a)? {
                println!(
                    "{:<20} {:>4.0} s  {:>3} actors  {}",
                    t.name,
                    t.timer_s,
                    t.traffic.iter().map(|s| s.count).sum::<usize>(),
                    t.description
                );
            }
            Ok(())
        }
        Cmd::Dump(a) => {
            let tpl = templates(&a.tpl)?;
            let t = tpl.iter().find(|t| t.name == a.scenario).ok_or_else(|| {
                config(format!("no template {} (see planner-sim list)", a.scenario))
            })?;
            print!(
                "{}",
                t.generate(a.seed).with_traffic(a.tpl.traffic).to_toml()
            );
            Ok(())
        }
        Cmd::Scene(a) => {
            let tpl = templates(&a.tpl)?;
            let t = tpl.iter().find(|t| t.name == a.scenario).ok_or_else(|| {
                config(format!("no template {} (see planner-sim list)", a.scenario))
            })?;
            let sc = t.generate(a.seed).with_traffic(a.tpl.traffic);
            let world = World::new(&sc).map_err(|e| anyhow!(e))?;
            let opts = SimOptions::default();
            let params = rp_proto::ParamOverrides {
                mode: Some("reactive".into()),
                ..Default::default()
            };
            let scene = rp_sim::episode::build_scene(&world, &sc, params, &opts, None);
            println!("{}", serde_json::to_string_pretty(&scene)?);
            Ok(())
        }
    }
}
