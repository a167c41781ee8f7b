//! LBP convergence against damping, cap and schedule on a scene file:
//! `cargo run --release -p rp-planner --example lbp_conv -- FILE THREADS DAMPING MAX_ITERS [sweep|flood [GAMMA]]`.
use rp_planner::{Engine, EngineConfig};
use rp_proto::Scene;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let scene = Scene::from_json(&std::fs::read_to_string(&a[0]).unwrap()).unwrap();
    let mut cfg = EngineConfig {
        threads: a[1].parse().unwrap(),
        ..Default::default()
    };
    cfg.params.lbp.damping = a[2].parse().unwrap();
    cfg.params.lbp.max_iters = a[3].parse().unwrap();
    if let Some(g) = a.get(5) {
        cfg.params.model.gamma = g.parse().unwrap();
    }
    if a.get(4).map(String::as_str) == Some("flood") {
        cfg.params.lbp.schedule = rp_planner::LbpSchedule::Flood;
    }
    let mut engine = Engine::new(cfg).unwrap();
    for _ in 0..2 {
        let plan = engine.plan_scene(&scene, None).unwrap();
        println!(
            "chosen {:3} total {:.2} lbp {:?} lbp_ms {:.2} actor_ms {:.2}",
            plan.chosen_index,
            plan.cost.total,
            plan.lbp,
            plan.timings_ns["lbp"] as f64 / 1e6,
            plan.timings_ns["actor_edges"] as f64 / 1e6
        );
    }
}
