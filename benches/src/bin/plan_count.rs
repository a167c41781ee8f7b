//! Plans the seeded bench scene REPS times on one thread and nothing else,
//! so that an instruction counter (valgrind's callgrind, driven by
//! `benches/instructions.py`) sees only planning:
//! `plan_count N K MODE REPS` (MODE: reactive | nonreactive).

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
    let mut engine = rp_planner::Engine::new(rp_planner::EngineConfig {
        threads: 1,
        ..Default::default()
    })
    .expect("default engine config is valid");
    let mut last = None;
    for _ in 0..reps {
        match engine.plan_scene(&scene, None) {
            Ok(plan) => last = Some((plan.stage, plan.chosen_index, plan.lbp.iterations)),
            Err(r) => {
                eprintln!("plan_count: scene rejected: {r:?}");
                std::process::exit(2)
            }
        }
    }
    if let Some((stage, chosen, iters)) = last {
        println!("stage {stage} chosen {chosen} lbp_iterations {iters}");
    }
}
