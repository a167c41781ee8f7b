//! `planner-train`: fit the joint model's weights to recordings and
//! evaluate weights on held-out recordings.
//!
//! ```text
//! planner-sim record --seeds 10000..10400 --out rec/train
//! planner-sim record --seeds 20000..20100 --out rec/heldout
//! planner-train fit --data rec/train --heldout rec/heldout --out weights/learned.json
//! planner-train eval --data rec/heldout --weights weights/learned.json --json
//! ```

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use rp_planner::{ModelParams, Weights};
use rp_train::bp::{BpConfig, LossKind};
use rp_train::fit::{self, FitOptions, LossOptions};
use rp_train::{eval, problem::Problem, table};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "planner-train",
    about = "Learn the reactive planner's joint model from recordings"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Fit the weights (paper's loss through unrolled LBP, Adam).
    Fit(FitArgs),
    /// Prediction metrics of a weights file on held-out recordings.
    Eval(EvalArgs),
    /// Build futures for recorded snapshot streams from their later snapshots.
    Join(JoinArgs),
}

#[derive(Args)]
struct JoinArgs {
    /// Snapshot stream(s): a *.rprec file or a directory of them.
    #[arg(long)]
    input: PathBuf,
    /// Output directory (one file per input, with futures).
    #[arg(long)]
    out: PathBuf,
    /// Future steps per agent.
    #[arg(long, default_value_t = 30)]
    horizon: usize,
    /// Step of the futures, ms.
    #[arg(long, default_value_t = 100)]
    dt_ms: u64,
    /// Largest gap between two observations of a track that is
    /// interpolated, ms.
    #[arg(long, default_value_t = 250)]
    max_gap_ms: u64,
    /// Least observed future of every agent for a frame to be kept, ms
    /// (the rest is completed and counted in the frame's `after_end`);
    /// the horizon keeps only wholly observed futures.
    #[arg(long, default_value_t = 100)]
    min_observed_ms: u64,
}

#[derive(Args, Clone)]
struct Common {
    /// Use every n-th recorded frame of each episode.
    #[arg(long, default_value_t = 4)]
    every: usize,
    /// Ignore-set size |Δ|: samples nearest the truth not penalised.
    #[arg(long, default_value_t = 3)]
    ignore_k: usize,
    /// Unrolled LBP iterations.
    #[arg(long, default_value_t = 10)]
    lbp_iters: usize,
    /// Log-domain damping of the unrolled LBP on loopy graphs.
    #[arg(long, default_value_t = 0.5)]
    damping: f64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct FitArgs {
    #[command(flatten)]
    c: Common,
    /// Training recordings (directory of *.rprec).
    #[arg(long)]
    data: PathBuf,
    /// Held-out recordings for the loss curve and model selection.
    #[arg(long)]
    heldout: Option<PathBuf>,
    /// Output weights file (JSON, version 2).
    #[arg(long)]
    out: PathBuf,
    /// Starting weights (default: the hand-set ones, `Weights::handset`,
    /// as in weights/handset.json).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Loss: ignore (the paper's, ignore set Δ) or plain (cross-entropy).
    #[arg(long, default_value = "ignore")]
    loss: String,
    /// Weight of the pairwise-belief terms.
    #[arg(long, default_value_t = 1.0)]
    pair_weight: f64,
    /// Adam step size, relative to each weight's scale.
    #[arg(long, default_value_t = 0.05)]
    lr: f64,
    /// Epochs.
    #[arg(long, default_value_t = 6)]
    epochs: usize,
    /// Scenes per step.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Shuffle seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Comma-separated name prefixes of weights to hold fixed (e.g. `ego.`).
    #[arg(long, default_value = "")]
    freeze: String,
    /// The planner's own collision cost written into the file
    /// (`interaction.plan_gamma`), so a fitted γ shapes the predictions
    /// only (default: the starting weights' own, none in the hand-set ones).
    #[arg(long)]
    plan_gamma: Option<f32>,
    /// The planning λ_c written into the file (`lambda_c`, the default
    /// of an engine built with it; the fit does not use it): choose it in
    /// closed loop for the fitted weights (default: the starting weights'
    /// own, 16 in the hand-set ones).
    #[arg(long)]
    lambda_c: Option<f32>,
    /// Loss-curve SVG (default: OUT with .svg).
    #[arg(long)]
    curve: Option<PathBuf>,
}

#[derive(Args)]
struct EvalArgs {
    #[command(flatten)]
    c: Common,
    /// Held-out recordings.
    #[arg(long)]
    data: PathBuf,
    /// Weights file (default: the built-in ones, weights/learned.json).
    #[arg(long)]
    weights: Option<PathBuf>,
    /// One JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// A mistake in the command line or in a file it names (exit code 2);
/// every other failure exits with 1.
#[derive(Debug)]
struct ConfigError(String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

/// Fails with a [`ConfigError`].
fn config_error<T>(msg: impl Into<String>) -> Result<T> {
    Err(ConfigError(msg.into()).into())
}

/// Fails with a [`ConfigError`] when the input `path` given with `flag`
/// does not exist.
fn input_exists(flag: &str, path: &std::path::Path) -> Result<()> {
    if path.exists() {
        Ok(())
    } else {
        config_error(format!(
            "{flag} {}: no such file or directory",
            path.display()
        ))
    }
}

/// The weights file at `p`, or `none` without one.
fn load_weights(p: &Option<PathBuf>, none: Weights) -> Result<Weights> {
    match p {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| ConfigError(format!("{}: {e}", p.display())))?;
            Weights::from_json(&text)
                .map_err(|e| ConfigError(format!("{}: {e}", p.display())).into())
        }
        None => Ok(none),
    }
}

fn pool(c: &Common) -> Result<()> {
    if let Some(n) = c.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global()?;
    }
    Ok(())
}

fn bp_cfg(c: &Common) -> BpConfig {
    BpConfig {
        iters: c.lbp_iters,
        damping: c.damping,
    }
}

fn run_fit(a: FitArgs) -> Result<()> {
    input_exists("--data", &a.data)?;
    if let Some(h) = &a.heldout {
        input_exists("--heldout", h)?;
    }
    pool(&a.c)?;
    let kind = match a.loss.as_str() {
        "ignore" => LossKind::Ignore,
        "plain" => LossKind::Plain,
        o => return config_error(format!("--loss {o}: use ignore or plain")),
    };
    let start = std::time::Instant::now();
    let mut init = load_weights(&a.init, Weights::handset())?;
    if let Some(g) = a.plan_gamma {
        if !(g.is_finite() && g >= 0.0) {
            return config_error(format!("--plan-gamma {g}: must be finite and >= 0"));
        }
        init.interaction.plan_gamma = Some(g);
    }
    if let Some(l) = a.lambda_c {
        if !(l.is_finite() && l >= 0.0) {
            return config_error(format!("--lambda-c {l}: must be finite and >= 0"));
        }
        init.lambda_c = Some(l);
    }
    let params = ModelParams::default();
    let base = table::materialise(&init, &params);
    let train = fit::load(&a.data, a.c.every, a.c.ignore_k, &base, !a.c.quiet)?;
    let held = match &a.heldout {
        Some(d) => fit::load(d, a.c.every, a.c.ignore_k, &base, !a.c.quiet)?,
        None => Vec::new(),
    };
    if train.is_empty() {
        bail!("{}: no frame with complete futures", a.data.display());
    }
    let tr: Vec<&Problem> = train.iter().map(|p| &p.1).collect();
    let ho: Vec<&Problem> = held.iter().map(|p| &p.1).collect();
    eprintln!(
        "{} training scenes, {} held-out ({:.1} s to build features)",
        tr.len(),
        ho.len(),
        start.elapsed().as_secs_f64()
    );
    let opts = FitOptions {
        loss: LossOptions {
            kind,
            pair_weight: a.pair_weight,
            bp: bp_cfg(&a.c),
        },
        lr: a.lr,
        epochs: a.epochs,
        batch: a.batch,
        seed: a.seed,
        freeze: a.freeze.split(',').map(|s| s.trim().to_string()).collect(),
        progress: !a.c.quiet,
    };
    let theta0 = table::read(&base);
    let (theta, curve) = fit::fit(&tr, &ho, &theta0, &opts);
    let w = fit::weights_for(&init, &params, &theta);
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&a.out, serde_json::to_string_pretty(&w)? + "\n")
        .with_context(|| a.out.display().to_string())?;
    let svg = a
        .curve
        .clone()
        .unwrap_or_else(|| a.out.with_extension("svg"));
    fit::loss_svg(
        &curve,
        &format!("{} loss, {} scenes", a.loss, tr.len()),
        &svg,
    )?;
    let csv = svg.with_extension("csv");
    let mut text = String::from("epoch,train,heldout\n");
    for e in &curve {
        text.push_str(&format!("{},{:.6},{:.6}\n", e.epoch, e.train, e.heldout));
    }
    std::fs::write(&csv, text)?;
    for (n, (t0, t1)) in table::names().iter().zip(theta0.iter().zip(&theta)) {
        if t0 != t1 {
            eprintln!("  {n:<28} {t0:>10.4} -> {t1:>10.4}");
        }
    }
    eprintln!(
        "wrote {}, {} and {} in {:.1} s",
        a.out.display(),
        svg.display(),
        csv.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn run_eval(a: EvalArgs) -> Result<()> {
    input_exists("--data", &a.data)?;
    pool(&a.c)?;
    let w = load_weights(&a.weights, Weights::default())?;
    let base = table::materialise(&w, &ModelParams::default());
    let data = fit::load(
        &a.data,
        a.c.every,
        a.c.ignore_k,
        &base,
        !a.c.quiet && !a.json,
    )?;
    let pbs: Vec<&Problem> = data.iter().map(|p| &p.1).collect();
    let r = eval::evaluate(&pbs, &table::read(&base), &bp_cfg(&a.c));
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("scenes {}  actors {}", r.scenes, r.actors);
        println!("nll_marginal     {:.4}", r.nll_marginal);
        println!("nll_conditional  {:.4}", r.nll_conditional);
        println!(
            "min_ade_1 / min_fde_1  {:.3} / {:.3} m",
            r.min_ade_1, r.min_fde_1
        );
        println!(
            "min_ade_3 / min_fde_3  {:.3} / {:.3} m",
            r.min_ade_3, r.min_fde_3
        );
        println!("min_fde_all      {:.3} m", r.min_fde_all);
        println!("plan_fde_1       {:.3} m", r.plan_fde_1);
        println!("actor_collision_rate {:.4}", r.actor_collision_rate);
        println!(
            "ego edges: model p(collide | a*) {:.5}, true collision rate {:.5} ({} actors)",
            r.cond_collision_prob, r.true_collision_rate, r.ego_edge_actors
        );
        println!("yield_ece        {:.4}", r.yield_ece);
    }
    Ok(())
}

fn run_join(a: JoinArgs) -> Result<()> {
    use rp_proto::record::{recording_files, RecordReader, RecordWriter, KIND_FUTURES};
    input_exists("--input", &a.input)?;
    if a.dt_ms == 0 {
        return config_error("--dt-ms must be > 0");
    }
    let opts = rp_train::join::JoinOptions {
        horizon: a.horizon,
        dt_ns: a.dt_ms * 1_000_000,
        max_gap_ns: a.max_gap_ms * 1_000_000,
        min_observed: a.min_observed_ms.div_ceil(a.dt_ms) as usize,
    };
    if opts.min_observed == 0 || opts.min_observed > opts.horizon {
        return config_error(format!(
            "--min-observed-ms {}: must be 1..={} ms (the horizon)",
            a.min_observed_ms,
            opts.horizon as u64 * a.dt_ms
        ));
    }
    std::fs::create_dir_all(&a.out)?;
    let (mut n_in, mut n_out, mut partial) = (0, 0, 0);
    for f in recording_files(&a.input)? {
        let frames = RecordReader::open(&f)?.read_all()?;
        let joined = rp_train::join::join(&frames, &opts)
            .map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
        let path = a.out.join(f.file_name().unwrap_or_default());
        let mut w = RecordWriter::create(&path, KIND_FUTURES)?;
        for fr in &joined {
            w.write(fr)?;
        }
        w.finish()?;
        n_in += frames.len();
        n_out += joined.len();
        partial += joined.iter().filter(|fr| fr.after_end > 0).count();
    }
    println!(
        "{n_in} snapshots in, {n_out} frames with futures out ({partial} of them completed past \
         an agent's last observation), in {}",
        a.out.display()
    );
    Ok(())
}

fn main() -> std::process::ExitCode {
    let run = match Cli::parse().cmd {
        Cmd::Fit(a) => run_fit(a),
        Cmd::Eval(a) => run_eval(a),
        Cmd::Join(a) => run_join(a),
    };
    match run {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("planner-train: {e:#}");
            let config = e.downcast_ref::<ConfigError>().is_some();
            std::process::ExitCode::from(if config { 2 } else { 1 })
        }
    }
}
