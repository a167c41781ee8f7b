//! Plans the seeded bench scene REPS times on one thread and nothing else,
//! so that an instruction counter (valgrind's callgrind, driven by
//! `benches/instructions.py`) sees only planning:
//! `plan_count N K MODE REPS [PRUNE_MASS [settled[:FIRST:EVERY]]]` (MODE:
//! reactive | nonreactive; PRUNE_MASS > 0 plans in approximate mode,
//! `LbpParams::prune_mass`; `settled` stops LBP once the decision has
//! settled, `LbpParams::stop`, with optional `settle_first` and
//! `settle_every`, and prints the stop reason). The environment variable
//! `PLAN_COUNT_WEIGHTS` names a weights file (JSON) to plan with instead of
//! the built-in weights. Every plan is made at λ_c = 1 (the weights
//! file's own λ_c would change the objective the tables compare).
//! `PLAN_COUNT_THREADS` (default 1) plans on that many engine threads,
//! for per-thread counts (`valgrind --tool=callgrind --separate-threads=yes`).

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, what: &str| -> String {
        a.get(i).cloned().unwrap_or_else(|| {
            eprintln!("usage: plan_count N K MODE REPS (missing {what})");
            std::process::exit(2)
        })
    };
    let parse = |i: usize, what: &str| -> usize {
        arg(i, what).parse().unwrap_or_else(|_| {
            eprintln!("plan_count: {what} must be a non-negative integer");
            std::process::exit(2)
        })
    };
    let (n, k, mode, reps) = (
        parse(0, "N"),
        parse(1, "K"),
        arg(2, "MODE"),
        parse(3, "REPS"),
    );
    let mut scene = rp_bench::highway_scene(n, 1);
    scene.params.samples = Some(k as u16);
    scene.params.mode = Some(mode);
    // λ_c = 1 whatever the weights file carries: the objective the dd73d62
    // comparison and the committed tables were counted with.
    scene.params.lambda_c = Some(1.0);
    let threads = match std::env::var("PLAN_COUNT_THREADS") {
        Ok(v) => match v.parse::<usize>() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("plan_count: PLAN_COUNT_THREADS must be a positive integer, got {v:?}");
                std::process::exit(2)
            }
        },
        Err(_) => 1,
    };
    let mut config = rp_planner::EngineConfig {
        threads,
        ..Default::default()
    };
    if let Ok(path) = std::env::var("PLAN_COUNT_WEIGHTS") {
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
            eprintln!("plan_count: PLAN_COUNT_WEIGHTS {path}: {e}");
            std::process::exit(2)
        });
        config.weights = rp_planner::Weights::from_json(&text).unwrap_or_else(|e| {
            eprintln!("plan_count: PLAN_COUNT_WEIGHTS {path}: {e}");
            std::process::exit(2)
        });
    }
    if let Some(m) = a.get(4) {
        config.params.lbp.prune_mass = m.parse().unwrap_or_else(|_| {
            eprintln!("plan_count: PRUNE_MASS must be a number");
            std::process::exit(2)
        });
    }
    // `settled` or `settled:FIRST:EVERY` (`settle_first`, `settle_every`).
    let stop: Vec<&str> = a.get(5).map_or(vec![], |s| s.split(':').collect());
    let settled = stop.first() == Some(&"settled");
    if settled {
        config.params.lbp.stop = rp_planner::LbpStop::Settled;
        let num = |i: usize, d: u32| stop.get(i).and_then(|v| v.parse().ok()).unwrap_or(d);
        config.params.lbp.settle_first = num(1, config.params.lbp.settle_first);
        config.params.lbp.settle_every = num(2, config.params.lbp.settle_every);
    }
    let mut engine = rp_planner::Engine::new(config).unwrap_or_else(|e| {
        eprintln!("plan_count: {e}");
        std::process::exit(2)
    });
    let mut last = None;
    for _ in 0..reps {
        match engine.plan_scene(&scene, None) {
            Ok(plan) => {
                last = Some((
                    plan.stage,
                    plan.chosen_index,
                    plan.lbp.iterations,
                    plan.cost.total,
                    plan.lbp.stop_reason,
                ))
            }
            Err(r) => {
                eprintln!("plan_count: scene rejected: {r:?}");
                std::process::exit(2)
            }
        }
    }
    if let Some((stage, chosen, iters, cost, stop)) = last {
        print!("stage {stage} chosen {chosen} lbp_iterations {iters} cost {cost}");
        if settled {
            print!(" stop {stop}");
        }
        println!();
    }
}
