//! Loading recordings into problems, the per-scene loss and gradient, and
//! the optimiser (Adam over mini-batches on a rayon pool, deterministic
//! for a seed whatever the thread count: per-scene gradients are summed in
//! scene order).

use crate::bp::{self, BpConfig, BpGraph, LossKind, Target};
use crate::problem::{self, Problem};
use crate::table;
use rayon::prelude::*;
use rp_planner::{Engine, EngineConfig, ModelParams, Weights};
use rp_proto::record::{recording_files, RecordReader};
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A progress bar on stderr (`label [#####.....] i/n`), redrawn when the
/// percentage changes.
pub struct Progress {
    label: String,
    total: usize,
    done: AtomicUsize,
    enabled: bool,
}

impl Progress {
    /// A bar over `total` units (disabled: prints nothing).
    pub fn new(label: &str, total: usize, enabled: bool) -> Progress {
        Progress {
            label: label.into(),
            total: total.max(1),
            done: AtomicUsize::new(0),
            enabled,
        }
    }

    /// Sets a new label (e.g. the epoch) without resetting the count.
    pub fn relabel(&mut self, label: &str) {
        self.label = label.into();
    }

    /// One more unit done.
    pub fn inc(&self) {
        let d = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if !self.enabled {
            return;
        }
        let cells = d * 30 / self.total;
        if (d - 1) * 30 / self.total != cells || d == self.total {
            let bar: String = (0..30).map(|i| if i < cells { '#' } else { '.' }).collect();
            eprint!("\r{} [{bar}] {d}/{}", self.label, self.total);
            if d >= self.total {
                eprintln!();
            }
            let _ = std::io::stderr().flush();
        }
    }
}

/// Reads every frame of the recordings under `dir` (every `every`-th frame
/// of each file) and builds its problem.
pub fn load(
    dir: &Path,
    every: usize,
    ignore_k: usize,
    weights: &Weights,
    progress: bool,
) -> anyhow::Result<Vec<(u64, Problem)>> {
    let files = recording_files(dir)?;
    if files.is_empty() {
        anyhow::bail!("{}: no *.rprec recordings", dir.display());
    }
    let mut frames = Vec::new();
    for f in &files {
        let all = RecordReader::open(f)?.read_all()?;
        frames.extend(all.into_iter().step_by(every.max(1)));
    }
    let bar = Progress::new(
        &format!("features {}", dir.display()),
        frames.len(),
        progress,
    );
    let cfg = EngineConfig {
        weights: *weights,
        ..EngineConfig::default()
    };
    let out: Vec<anyhow::Result<Option<(u64, Problem)>>> = frames
        .par_iter()
        .map_init(
            || Engine::new(cfg).expect("default configuration"),
            |eng, fr| {
                let r = problem::build(eng, fr, ignore_k)
                    .map_err(|e| anyhow::anyhow!("episode {} step {}: {e}", fr.episode, fr.step))?
                    .map(|p| (fr.episode, p));
                bar.inc();
                Ok(r)
            },
        )
        .collect();
    let mut v = Vec::with_capacity(out.len());
    for r in out {
        if let Some(p) = r? {
            v.push(p);
        }
    }
    Ok(v)
}

/// Options of the loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossOptions {
    /// Ignore set or plain cross-entropy.
    pub kind: LossKind,
    /// Weight of the pairwise terms.
    pub pair_weight: f64,
    /// The unrolled LBP.
    pub bp: BpConfig,
}

/// Loss of one problem at θ and (when `grad`) its gradient.
pub fn scene_loss(pb: &Problem, theta: &[f64], o: &LossOptions, grad: bool) -> (f64, Vec<f64>) {
    let g = BpGraph::new(pb.k, pb.nodes, &pb.edges);
    let (mut u, mut en) = (Vec::new(), Vec::new());
    pb.unary_energies(theta, &mut u);
    pb.pair_energies(theta, &mut en);
    let tape = bp::forward(&g, &u, &en, &o.bp);
    let tg = Target {
        truth: pb.gt.expect("training problems carry the truth"),
        ignore: &pb.ignore,
        ignore_k: pb.ignore_k,
        pair_weight: o.pair_weight,
        kind: o.kind,
    };
    let (l, dlb, dlp) = bp::loss(&g, &tape, &tg);
    let mut dtheta = vec![0.0; theta.len()];
    if grad {
        let (du, de) = bp::backward(&g, &u, &en, &tape, &dlb, &dlp);
        pb.chain(&du, &de, &mut dtheta);
    }
    (l, dtheta)
}

/// Mean loss over problems and (when `grad`) the mean gradient; summed in
/// problem order.
pub fn batch_loss(pbs: &[&Problem], theta: &[f64], o: &LossOptions, grad: bool) -> (f64, Vec<f64>) {
    let parts: Vec<(f64, Vec<f64>)> = pbs
        .par_iter()
        .with_max_len(1)
        .map(|p| scene_loss(p, theta, o, grad))
        .collect();
    let n = parts.len().max(1) as f64;
    let mut l = 0.0;
    let mut g = vec![0.0; theta.len()];
    for (pl, pg) in parts {
        l += pl;
        for (a, b) in g.iter_mut().zip(pg) {
            *a += b;
        }
    }
    (l / n, g.into_iter().map(|x| x / n).collect())
}

/// Optimiser settings.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// The loss.
    pub loss: LossOptions,
    /// Adam step size, in units of each weight's scale.
    pub lr: f64,
    /// Epochs.
    pub epochs: usize,
    /// Scenes per step.
    pub batch: usize,
    /// Shuffle seed.
    pub seed: u64,
    /// Parameters held fixed (name prefixes, e.g. `ego.`).
    pub freeze: Vec<String>,
    /// Show progress.
    pub progress: bool,
}

/// One epoch's losses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct EpochLoss {
    /// Epoch (0 = before training).
    pub epoch: usize,
    /// Mean training loss over the epoch's steps (epoch 0: at θ₀).
    pub train: f64,
    /// Mean held-out loss.
    pub heldout: f64,
}

fn splitmix(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Fits θ from `theta0` (returned as the best by held-out loss, with the
/// curve). With `lr` = 0 θ is returned unchanged.
pub fn fit(
    train: &[&Problem],
    heldout: &[&Problem],
    theta0: &[f64],
    o: &FitOptions,
) -> (Vec<f64>, Vec<EpochLoss>) {
    let names = table::names();
    let frozen: Vec<bool> = names
        .iter()
        .map(|n| {
            o.freeze
                .iter()
                .any(|f| !f.is_empty() && n.starts_with(f.as_str()))
        })
        .collect();
    let scale = table::scales(theta0);
    let mut phi: Vec<f64> = theta0.iter().zip(&scale).map(|(t, s)| t / s).collect();
    let theta_of =
        |phi: &[f64]| -> Vec<f64> { phi.iter().zip(&scale).map(|(p, s)| p * s).collect() };
    let (mut m, mut v) = (vec![0.0; phi.len()], vec![0.0; phi.len()]);
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8);
    let mut step = 0i32;
    let eval = |theta: &[f64], set: &[&Problem]| -> f64 {
        if set.is_empty() {
            f64::NAN
        } else {
            batch_loss(set, theta, &o.loss, false).0
        }
    };
    let mut curve = vec![EpochLoss {
        epoch: 0,
        train: eval(theta0, train),
        heldout: eval(theta0, heldout),
    }];
    let mut best = (curve[0].heldout, theta0.to_vec());
    if o.progress {
        eprintln!(
            "epoch 0: train {:.4}  held-out {:.4}",
            curve[0].train, curve[0].heldout
        );
    }
    let mut rng = o.seed ^ 0x7A11_5EED;
    let mut order: Vec<usize> = (0..train.len()).collect();
    for epoch in 1..=o.epochs {
        // Fisher–Yates with the seeded generator.
        for i in (1..order.len()).rev() {
            let j = (splitmix(&mut rng) % (i as u64 + 1)) as usize;
            order.swap(i, j);
        }
        let n_batches = order.len().div_ceil(o.batch.max(1));
        let bar = Progress::new(
            &format!("epoch {epoch}/{}", o.epochs),
            n_batches,
            o.progress,
        );
        let mut running = 0.0;
        for chunk in order.chunks(o.batch.max(1)) {
            let pbs: Vec<&Problem> = chunk.iter().map(|&i| train[i]).collect();
            let theta = theta_of(&phi);
            let (l, g) = batch_loss(&pbs, &theta, &o.loss, true);
            running += l * pbs.len() as f64;
            step += 1;
            for p in 0..phi.len() {
                if frozen[p] || o.lr == 0.0 {
                    continue;
                }
                let gp = g[p] * scale[p];
                m[p] = b1 * m[p] + (1.0 - b1) * gp;
                v[p] = b2 * v[p] + (1.0 - b2) * gp * gp;
                let mh = m[p] / (1.0 - b1.powi(step));
                let vh = v[p] / (1.0 - b2.powi(step));
                phi[p] = (phi[p] - o.lr * mh / (vh.sqrt() + eps)).max(0.0);
            }
            bar.inc();
        }
        let theta = theta_of(&phi);
        // The training loss is the mean over the epoch's steps (each
        // batch at the θ it was evaluated at), which saves a full pass.
        let e = EpochLoss {
            epoch,
            train: running / train.len().max(1) as f64,
            heldout: eval(&theta, heldout),
        };
        if o.progress {
            eprintln!(
                "epoch {epoch}: train {:.4}  held-out {:.4}",
                e.train, e.heldout
            );
        }
        curve.push(e);
        if heldout.is_empty() || e.heldout < best.0 {
            best = (e.heldout, theta);
        }
    }
    if o.lr == 0.0 {
        return (theta0.to_vec(), curve);
    }
    (best.1, curve)
}

/// The weights file for θ over `base` (materialised with `params`). A γ or
/// w_s that `base` left to the configuration and θ kept at the
/// configuration's value stays unset.
pub fn weights_for(base: &Weights, params: &ModelParams, theta: &[f64]) -> Weights {
    let mut w = table::write(&table::materialise(base, params), theta);
    let i = &mut w.interaction;
    if base.interaction.gamma.is_none() && i.gamma == Some(params.model.gamma) {
        i.gamma = None;
    }
    if base.interaction.w_s.is_none() && i.w_s == Some(params.model.w_s) {
        i.w_s = None;
    }
    w
}

/// Writes the loss curve as an SVG line chart (train and held-out).
pub fn loss_svg(curve: &[EpochLoss], title: &str, path: &Path) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (720, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let vals: Vec<f64> = curve
        .iter()
        .flat_map(|e| [e.train, e.heldout])
        .filter(|v| v.is_finite())
        .collect();
    let (lo, hi) = vals
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let xmax = curve.last().map_or(1, |e| e.epoch.max(1));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..xmax as f64, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("loss per scene (nats)")
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            curve.iter().map(|e| (e.epoch as f64, e.train)),
            &BLUE,
        ))?
        .label("train")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
    chart
        .draw_series(LineSeries::new(
            curve
                .iter()
                .filter(|e| e.heldout.is_finite())
                .map(|e| (e.epoch as f64, e.heldout)),
            &RED,
        ))?
        .label("held-out")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
