//! Warm-started LBP against a cold start on the simulator's replanning
//! stream: every step of every reactive episode of a split is planned by a
//! cold engine (which drives the ego) and by an engine with
//! `EngineConfig::warm_start` (fed the very same scenes, so it warm-starts
//! from its own previous plan of the stream), alternating which goes
//! first. Both see the scenes with the engine's default sampler seed (the
//! simulator's per-step reseeding would start every plan cold). Prints LBP iterations, LBP time (same process, alternating), how
//! often the chosen sample and the stage agree and how far the costs are
//! apart; then closed-loop metrics with each engine driving.
//!
//! ```text
//! cargo run --release -p rp-sim --example warm_start -- classic val
//! cargo run --release -p rp-sim --example warm_start -- map val
//! ```

use rayon::prelude::*;
use rp_planner::{Engine, EngineConfig};
use rp_proto::{Plan, Scene};
use rp_sim::backend::PlannerBackend;
use rp_sim::episode::{run_episode, Outcome, SimOptions, Variant};
use rp_sim::scenario::{builtin_set, scenario_for_seed, set_split_seeds};
use std::sync::Mutex;

fn engine(warm_start: bool) -> Engine {
    Engine::new(EngineConfig {
        threads: 1,
        warm_start,
        ..EngineConfig::default()
    })
    .expect("default config")
}

#[derive(Default, Clone, Copy)]
struct Pairwise {
    plans: u64,
    both_stage2: u64,
    iters_cold: u64,
    iters_warm: u64,
    lbp_ns_cold: u64,
    lbp_ns_warm: u64,
    same_choice: u64,
    max_cost_diff: f64,
    sum_cost_diff: f64,
}

impl Pairwise {
    fn add(&mut self, o: &Pairwise) {
        self.plans += o.plans;
        self.both_stage2 += o.both_stage2;
        self.iters_cold += o.iters_cold;
        self.iters_warm += o.iters_warm;
        self.lbp_ns_cold += o.lbp_ns_cold;
        self.lbp_ns_warm += o.lbp_ns_warm;
        self.same_choice += o.same_choice;
        self.max_cost_diff = self.max_cost_diff.max(o.max_cost_diff);
        self.sum_cost_diff += o.sum_cost_diff;
    }
}

/// Plans with both engines, drives with the cold one.
struct Both {
    cold: Engine,
    warm: Engine,
    stats: Pairwise,
}

fn lbp_ns(p: &Plan) -> u64 {
    p.timings_ns.get("lbp").copied().unwrap_or(0)
}

impl PlannerBackend for Both {
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String> {
        let scene = &fixed_seed(scene);
        let first_cold = self.stats.plans % 2 == 0;
        let (c, w) = if first_cold {
            let c = self.cold.plan_scene(scene, None);
            (c, self.warm.plan_scene(scene, None))
        } else {
            let w = self.warm.plan_scene(scene, None);
            (self.cold.plan_scene(scene, None), w)
        };
        let (c, w) = (
            c.map_err(|r| format!("{r:?}"))?,
            w.map_err(|r| format!("{r:?}"))?,
        );
        let s = &mut self.stats;
        s.plans += 1;
        if c.stage == 2 && w.stage == 2 {
            s.both_stage2 += 1;
            s.iters_cold += u64::from(c.lbp.iterations);
            s.iters_warm += u64::from(w.lbp.iterations);
            s.lbp_ns_cold += lbp_ns(&c);
            s.lbp_ns_warm += lbp_ns(&w);
            s.same_choice += u64::from(c.chosen_index == w.chosen_index);
            let d = f64::from((c.cost.total - w.cost.total).abs());
            s.max_cost_diff = s.max_cost_diff.max(d);
            s.sum_cost_diff += d;
        }
        Ok(c)
    }
}

/// The scene with the daemon's default sampler seed: the simulator reseeds
/// every step, a stack normally does not (and a reseeded request is never
/// warm-started).
fn fixed_seed(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    s.params.seed = None;
    s
}

/// One engine driving.
struct One(Engine);

impl PlannerBackend for One {
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String> {
        self.0
            .plan_scene(&fixed_seed(scene), None)
            .map_err(|r| format!("{r:?}"))
    }
}

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let set = a.first().map_or("classic", |s| s.as_str());
    let split = a.get(1).map_or("val", |s| s.as_str());
    let templates = builtin_set(set).ok_or(format!("no set {set}"))?;
    let seeds = set_split_seeds(set, split).ok_or(format!("no split {split}"))?;
    let scenarios: Vec<_> = seeds.map(|s| scenario_for_seed(&templates, s)).collect();
    let opts = SimOptions::default();
    let total = Mutex::new(Pairwise::default());
    scenarios.par_iter().try_for_each(|sc| {
        let mut b = Both {
            cold: engine(false),
            warm: engine(true),
            stats: Pairwise::default(),
        };
        run_episode(sc, Variant::Reactive, Some(&mut b), &opts, None)?;
        total.lock().map_err(|e| e.to_string())?.add(&b.stats);
        Ok::<(), String>(())
    })?;
    let t = *total.lock().map_err(|e| e.to_string())?;
    let n = t.both_stage2.max(1) as f64;
    println!(
        "set {set}, split {split}: {} scenarios, reactive, K = {}",
        scenarios.len(),
        opts.samples
    );
    println!();
    println!("| start | plans at stage 2 | mean LBP iterations | mean LBP ms (same process, alternating) |");
    println!("|---|---|---|---|");
    println!(
        "| cold | {} | {:.2} | {:.3} |",
        t.both_stage2,
        t.iters_cold as f64 / n,
        t.lbp_ns_cold as f64 / n / 1e6
    );
    println!(
        "| warm | {} | {:.2} | {:.3} |",
        t.both_stage2,
        t.iters_warm as f64 / n,
        t.lbp_ns_warm as f64 / n / 1e6
    );
    println!();
    println!(
        "same chosen sample: {:.2} % of {} plans; |cost difference|: mean {:.2e}, max {:.2e} nats",
        100.0 * t.same_choice as f64 / n,
        t.both_stage2,
        t.sum_cost_diff / n,
        t.max_cost_diff
    );

    // Closed loop with each engine driving.
    println!();
    println!("| start | success % | collision % | mean plan ms |");
    println!("|---|---|---|---|");
    for warm in [false, true] {
        let res: Vec<_> = scenarios
            .par_iter()
            .map(|sc| {
                let mut b = One(engine(warm));
                run_episode(sc, Variant::Reactive, Some(&mut b), &opts, None)
            })
            .collect::<Result<_, _>>()?;
        let n = res.len().max(1) as f64;
        let succ = res.iter().filter(|r| r.outcome == Outcome::Success).count() as f64 / n;
        let coll = res
            .iter()
            .filter(|r| r.outcome == Outcome::Collision)
            .count() as f64
            / n;
        let plans: u64 = res.iter().map(|r| u64::from(r.plans)).sum();
        let ns: u64 = res.iter().map(|r| r.planner_ns).sum();
        println!(
            "| {} | {:.1} | {:.1} | {:.2} |",
            if warm { "warm" } else { "cold" },
            100.0 * succ,
            100.0 * coll,
            ns as f64 / plans.max(1) as f64 / 1e6
        );
    }
    Ok(())
}
