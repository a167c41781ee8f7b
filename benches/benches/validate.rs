//! Criterion: `rp_proto::validate` against the detailed checks alone
//! (`rp_proto::validate_detailed`, what validation cost before its fast
//! path; same run) on the dense highway scene
//! (`rp_testkit::scene::dense_scene`: 10-pose histories, 4 × 32-point
//! lanes, 32-point goal lane, 4 obstacles, 30-waypoint previous plan) at
//! N ∈ {0, 8, 32, 64}, plus two rejected N = 64 snapshots (NaN in the
//! first and in the last actor pose).
//! `cargo bench -p rp-bench --bench validate`

// criterion_group! generates undocumented items.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use rp_proto::*;
use rp_testkit::scene::dense_scene;
use std::time::Duration;

type Validator = fn(&SceneSnapshot) -> Result<(), Rejection>;

const VALIDATORS: [(&str, Validator); 2] = [
    ("new", rp_proto::validate),
    ("detailed", rp_proto::validate_detailed),
];

fn bench_validate(c: &mut Criterion) {
    let mut g = c.benchmark_group("validate");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    let mut cases = Vec::new();
    for n in [0usize, 8, 32, 64] {
        let snap = dense_scene(n, 1)
            .to_snapshot(FILE_STAMP_NS, u64::MAX / 2)
            .unwrap();
        cases.push((format!("N{n}"), snap));
    }
    let full = cases.last().unwrap().1.clone();
    let mut first = full.clone();
    first.actors[0].history[0].x = f32::NAN;
    cases.push(("N64_reject_first_actor".into(), first));
    let mut last = full;
    last.actors[63].history[9].speed = f32::NAN;
    cases.push(("N64_reject_last_actor".into(), last));
    for (name, snap) in &cases {
        let expected = rp_proto::validate_detailed(snap);
        for (which, f) in VALIDATORS {
            assert_eq!(f(snap), expected, "{which} on {name}");
            let id = BenchmarkId::new(which, name);
            g.bench_with_input(id, snap, |b, snap| b.iter(|| f(black_box(snap))));
        }
    }
    g.finish();
}

criterion_group!(benches, bench_validate);
criterion_main!(benches);
