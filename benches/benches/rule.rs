//! Criterion: the rule-based planner (mode `rule`, the engine's stage 0)
//! per request on the bench scene at N ∈ {8, 32, 64} and on the v2 map
//! example scenes, one thread.
//! `cargo bench -p rp-bench --bench rule`

// criterion_group! generates undocumented items.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rp_bench::highway_scene;
use rp_planner::{Engine, EngineConfig};
use rp_proto::*;
use std::time::Duration;

fn rule_mode(mut s: Scene) -> Scene {
    s.params.mode = Some("rule".into());
    s
}

fn bench_rule(c: &mut Criterion) {
    let mut g = c.benchmark_group("rule");
    g.sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    let mut engine = Engine::new(EngineConfig::default()).unwrap();
    let mut scenes: Vec<(String, Scene)> = [8usize, 32, 64]
        .iter()
        .map(|&n| (format!("highway_N{n}"), rule_mode(highway_scene(n, 1))))
        .collect();
    for name in [
        "map_merge_edges",
        "map_turn_oncoming",
        "map_roundabout_2lane",
        "map_curve_twoway",
    ] {
        let path = format!(
            "{}/../examples/scenes/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let text = std::fs::read_to_string(&path).unwrap();
        scenes.push((
            name.to_string(),
            rule_mode(Scene::from_json(&text).unwrap()),
        ));
    }
    for (name, scene) in &scenes {
        let snap = scene.to_snapshot(FILE_STAMP_NS, u64::MAX / 2).unwrap();
        let mut out = PlanResponse::new_boxed();
        g.bench_with_input(BenchmarkId::new("plan", name), &snap, |b, snap| {
            b.iter(|| engine.plan(snap, &mut out))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_rule);
criterion_main!(benches);
