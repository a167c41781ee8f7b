//! Plans a scene file in process and prints a summary per mode:
//! `cargo run --release -p rp-planner --example plan_scene -- FILE [threads]`.

use rp_planner::{Engine, EngineConfig};
use rp_proto::Scene;

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("usage: plan_scene FILE [threads]");
    let threads: usize = args
        .next()
        .map(|s| s.parse().expect("threads"))
        .unwrap_or(1);
    let scene = Scene::from_json(&std::fs::read_to_string(&path).expect("read scene"))
        .expect("parse scene");
    let mut engine = Engine::new(EngineConfig {
        threads,
        ..Default::default()
    })
    .expect("engine");
    for mode in ["reactive", "nonreactive", "interpolated"] {
        let mut s = scene.clone();
        s.params.mode = Some(mode.to_string());
        let plan = engine.plan_scene(&s, None).expect("plan");
        let last = plan.waypoints.last().unwrap();
        println!(
            "{mode:12} stage {} chosen {:3} end ({:7.2}, {:6.2}) v {:5.2} cost {:?} lbp {:?} edges {:?} total {:.2} ms",
            plan.stage,
            plan.chosen_index,
            last.x,
            last.y,
            last.speed,
            plan.cost,
            plan.lbp,
            plan.edges,
            plan.timings_ns["total"] as f64 / 1e6
        );
    }
    let plan = engine.plan_scene(&scene, None).expect("plan");
    println!("{}", serde_json::to_string(&plan.timings_ns).unwrap());
    if let Ok(dump) = std::env::var("DUMP") {
        let (_, ex) = engine.explain(&scene).expect("explain");
        std::fs::write(dump, serde_json::to_string(&ex).unwrap()).unwrap();
    }
}
