//! Plans one scene file REPS times (for `perf record`) and prints the
//! median of each stage:
//! `cargo run --release -p rp-planner --example profile_plan -- FILE THREADS REPS [K]`.
use rp_planner::{Engine, EngineConfig};
use rp_proto::Scene;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let mut scene = Scene::from_json(&std::fs::read_to_string(&a[0]).expect("read scene"))
        .expect("parse scene");
    let reps: usize = a.get(2).map_or(10, |s| s.parse().expect("REPS"));
    if let Some(k) = a.get(3) {
        scene.params.samples = Some(k.parse().expect("K"));
    }
    let mut engine = Engine::new(EngineConfig {
        threads: a.get(1).map_or(1, |s| s.parse().expect("THREADS")),
        ..Default::default()
    })
    .expect("engine");
    let mut stages: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    let mut lbp = None;
    for _ in 0..reps {
        let plan = engine.plan_scene(&scene, None).expect("plan");
        for (k, v) in &plan.timings_ns {
            stages.entry(k.clone()).or_default().push(*v as f64 / 1e6);
        }
        lbp = Some(plan.lbp);
    }
    println!("lbp {lbp:?}");
    for (k, mut v) in stages {
        v.sort_by(f64::total_cmp);
        println!(
            "{k:12} median {:8.3} ms  min {:8.3} ms",
            v[v.len() / 2],
            v[0]
        );
    }
}
