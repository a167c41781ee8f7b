//! Criterion: engine time per plan for N ∈ {8, 32, 64}, K ∈ {50, 100},
//! T = 30, non-reactive and reactive, one and two threads.
//! `cargo bench -p rp-bench --bench engine`

// criterion_group! generates undocumented items.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rp_bench::{highway_scene, with_mode};
use rp_planner::{Engine, EngineConfig};
use rp_proto::*;
use std::time::Duration;

fn bench_engine(c: &mut Criterion) {
    let mut g = c.benchmark_group("engine");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for threads in [1usize, 2] {
        let mut engine = Engine::new(EngineConfig {
            threads,
            ..Default::default()
        })
        .unwrap();
        for n in [8usize, 32, 64] {
            for k in [50u16, 100] {
                for mode in ["nonreactive", "reactive"] {
                    let scene = with_mode(highway_scene(n, 1), mode, k);
                    let snap = scene.to_snapshot(FILE_STAMP_NS, u64::MAX / 2).unwrap();
                    let mut out = PlanResponse::new_boxed();
                    let id = BenchmarkId::new(format!("{mode}/t{threads}"), format!("N{n}_K{k}"));
                    g.bench_with_input(id, &snap, |b, snap| b.iter(|| engine.plan(snap, &mut out)));
                }
            }
        }
    }
    g.finish();
}

criterion_group!(benches, bench_engine);
criterion_main!(benches);
