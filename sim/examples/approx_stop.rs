//! An approximate engine against the exact one on the simulator's
//! replanning stream: every step of every reactive episode of a split is
//! planned by the exact engine (which drives the ego) and by an engine
//! with the settled LBP stop (`LbpParams::stop`, and `prune_mass`
//! if given), both fed the very same scenes. Prints the LBP sweeps of
//! each, how often the approximate engine stopped `settled`, how often the
//! chosen sample agrees and how far the chosen plans' costs are apart.
//! Closed-loop metrics with each engine driving: `planner-sim eval
//! --params FILE` with `{"lbp_stop": "settled"}` (docs/history/engine.md).
//! `TRAFFIC=idm-mobil` (etc.) runs another actor population.
//!
//! ```text
//! cargo run --release -p rp-sim --example approx_stop -- map val
//! cargo run --release -p rp-sim --example approx_stop -- classic val
//! cargo run --release -p rp-sim --example approx_stop -- map val 1e-6
//! cargo run --release -p rp-sim --example approx_stop -- map val 0 4 2   # settle_first 4, settle_every 2
//! ```

use rayon::prelude::*;
use rp_planner::{Engine, EngineConfig, LbpStop};
use rp_proto::{Plan, Scene};
use rp_sim::backend::PlannerBackend;
use rp_sim::episode::{run_episode, SimOptions, Variant};
use rp_sim::scenario::{builtin_set, scenario_for_seed, set_split_seeds};
use std::sync::Mutex;

fn engine(approx: Option<(f32, u32, u32)>) -> Engine {
    let mut config = EngineConfig {
        threads: 1,
        ..EngineConfig::default()
    };
    if let Some((m, first, every)) = approx {
        config.params.lbp.stop = LbpStop::Settled;
        config.params.lbp.prune_mass = m;
        config.params.lbp.settle_first = first;
        config.params.lbp.settle_every = every;
    }
    Engine::new(config).expect("valid config")
}

#[derive(Default, Clone, Copy)]
struct Pairwise {
    plans: u64,
    both_stage2: u64,
    iters_exact: u64,
    iters_approx: u64,
    settled: u64,
    same_choice: u64,
    max_cost_diff: f64,
    sum_cost_diff: f64,
}

impl Pairwise {
    fn add(&mut self, o: &Pairwise) {
        self.plans += o.plans;
        self.both_stage2 += o.both_stage2;
        self.iters_exact += o.iters_exact;
        self.iters_approx += o.iters_approx;
        self.settled += o.settled;
        self.same_choice += o.same_choice;
        self.max_cost_diff = self.max_cost_diff.max(o.max_cost_diff);
        self.sum_cost_diff += o.sum_cost_diff;
    }
}

/// Plans with both engines, drives with the exact one.
struct Both {
    exact: Engine,
    approx: Engine,
    stats: Pairwise,
}

impl PlannerBackend for Both {
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String> {
        let e = self.exact.plan_scene(scene, None);
        let a = self.approx.plan_scene(scene, None);
        let (e, a) = (
            e.map_err(|r| format!("{r:?}"))?,
            a.map_err(|r| format!("{r:?}"))?,
        );
        let s = &mut self.stats;
        s.plans += 1;
        if e.stage == 2 && a.stage == 2 {
            s.both_stage2 += 1;
            s.iters_exact += u64::from(e.lbp.iterations);
            s.iters_approx += u64::from(a.lbp.iterations);
            s.settled += u64::from(a.lbp.stop_reason == "settled");
            s.same_choice += u64::from(e.chosen_index == a.chosen_index);
            let d = f64::from((e.cost.total - a.cost.total).abs());
            s.max_cost_diff = s.max_cost_diff.max(d);
            s.sum_cost_diff += d;
        }
        Ok(e)
    }
}

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let set = a.first().map_or("classic", |s| s.as_str());
    let split = a.get(1).map_or("val", |s| s.as_str());
    let prune: f32 = a
        .get(2)
        .map_or(Ok(0.0), |s| s.parse())
        .map_err(|e| format!("{e}"))?;
    let d = rp_planner::ModelParams::default();
    let num = |i: usize, d: u32| {
        a.get(i)
            .map_or(Ok(d), |s| s.parse())
            .map_err(|e| format!("{e}"))
    };
    let (first, every) = (num(3, d.lbp.settle_first)?, num(4, d.lbp.settle_every)?);
    let templates = builtin_set(set).ok_or(format!("no set {set}"))?;
    let seeds = set_split_seeds(set, split).ok_or(format!("no split {split}"))?;
    let traffic = rp_sim::traffic::Traffic::from_env()?;
    let scenarios: Vec<_> = seeds
        .map(|s| scenario_for_seed(&templates, s).with_traffic(traffic))
        .collect();
    let opts = SimOptions::default();
    let total = Mutex::new(Pairwise::default());
    scenarios.par_iter().try_for_each(|sc| {
        let mut b = Both {
            exact: engine(None),
            approx: engine(Some((prune, first, every))),
            stats: Pairwise::default(),
        };
        run_episode(sc, Variant::Reactive, Some(&mut b), &opts, None)?;
        total.lock().map_err(|e| e.to_string())?.add(&b.stats);
        Ok::<(), String>(())
    })?;
    let t = *total.lock().map_err(|e| e.to_string())?;
    let n = t.both_stage2.max(1) as f64;
    println!(
        "set {set}, split {split}: {} scenarios, reactive, K = {}, approximate: lbp_stop settled (first check {first}, every {every}), prune_mass {prune}",
        scenarios.len(),
        opts.samples
    );
    println!(
        "| plans at stage 2 | mean LBP sweeps exact → approximate | stopped settled | same chosen sample | mean / max |cost difference|, nats |"
    );
    println!("|---|---|---|---|---|");
    println!(
        "| {} | {:.2} → {:.2} | {:.2} % | {:.2} % | {:.3} / {:.3} |",
        t.both_stage2,
        t.iters_exact as f64 / n,
        t.iters_approx as f64 / n,
        100.0 * t.settled as f64 / n,
        100.0 * t.same_choice as f64 / n,
        t.sum_cost_diff / n,
        t.max_cost_diff
    );
    Ok(())
}
