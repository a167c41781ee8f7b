//! Criterion: what the daemon adds per answer to keep other requests' data
//! out of it — `PlanResponse::clear_counted_entries` on a chunk that held a
//! plan of N actors (30 waypoints, N predictions), N ∈ {0, 8, 32, 64},
//! next to zeroing the whole 80 KB response.
//! `cargo bench -p rp-bench --bench response`

// criterion_group! generates undocumented items.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use rp_proto::*;
use std::time::Duration;

fn dirty(n: usize) -> Box<PlanResponse> {
    let mut r = PlanResponse::new_boxed();
    r.num_waypoints = 30;
    r.num_predictions = n as u16;
    for w in r.waypoints.iter_mut().take(30) {
        w.x = 1.0;
    }
    for p in r.predictions.iter_mut().take(n) {
        p.num_trajectories = 3;
        p.trajectories[0][0].x = 1.0;
    }
    r
}

fn bench_clear(c: &mut Criterion) {
    let mut g = c.benchmark_group("clear_counted_entries");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for n in [0usize, 8, 32, 64] {
        let src = dirty(n);
        let mut r = PlanResponse::new_boxed();
        g.bench_with_input(BenchmarkId::from_parameter(format!("N{n}")), &n, |b, _| {
            b.iter(|| {
                // Restore the counts (cheap) so every iteration clears N entries.
                r.num_waypoints = src.num_waypoints;
                r.num_predictions = src.num_predictions;
                r.clear_counted_entries();
                black_box(&mut r);
            })
        });
    }
    let mut r = PlanResponse::new_boxed();
    g.bench_function("whole_response_memset", |b| {
        b.iter(|| {
            // SAFETY: PlanResponse is plain numbers; all-zero is valid.
            unsafe { std::ptr::write_bytes(&mut *r as *mut PlanResponse, 0, 1) };
            black_box(&mut r);
        })
    });
    g.finish();
}

criterion_group!(benches, bench_clear);
criterion_main!(benches);
