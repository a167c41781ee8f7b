//! The hot path allocates nothing after warm-up: a counting global
//! allocator watches a second plan of the same size.

use rp_planner::{Engine, EngineConfig, ModelParams, OnlineCalibration, OnlineParams, Request};
use rp_proto::*;
use rp_testkit::alloc::{CountingAllocator, Scope};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator::new();

/// On one thread and on two (the engine's pool: the caller and a worker,
/// both counted).
#[test]
fn no_allocation_per_request_after_warm_up() {
    for threads in [1, 2] {
        no_allocation_on(threads);
    }
}

fn no_allocation_on(threads: usize) {
    let path = format!(
        "{}/../examples/scenes/lane_merge.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let scene = Scene::from_json(&std::fs::read_to_string(path).unwrap()).unwrap();
    let snap = scene
        .to_snapshot(monotonic_ns(), monotonic_ns() + 10_000_000_000)
        .unwrap();
    let other = {
        let mut s = scene.clone();
        s.params.mode = Some("interpolated".into());
        s.to_snapshot(monotonic_ns(), monotonic_ns() + 10_000_000_000)
            .unwrap()
    };
    let rule = {
        let mut s = scene.clone();
        s.params.mode = Some("rule".into());
        s.to_snapshot(monotonic_ns(), monotonic_ns() + 10_000_000_000)
            .unwrap()
    };
    // A stream of the scene 0.1 s apart, planned with its online
    // calibration state (predictions stored, then due).
    let stream: Vec<_> = (0..16u64)
        .map(|i| {
            let mut s = scene.clone();
            s.episode = 3;
            s.scene_time_ns = 10_000_000_000 + i * 100_000_000;
            s.to_snapshot(monotonic_ns(), monotonic_ns() + 10_000_000_000)
                .unwrap()
        })
        .collect();
    let mut calibration = OnlineCalibration::new();
    let mut out = PlanResponse::new_boxed();
    let mut e = Engine::new(EngineConfig {
        threads,
        ..EngineConfig::default()
    })
    .unwrap();
    let mut online = Engine::new(EngineConfig {
        threads,
        params: ModelParams {
            online: OnlineParams {
                enabled: true,
                ..OnlineParams::default()
            },
            ..ModelParams::default()
        },
        ..EngineConfig::default()
    })
    .unwrap();
    for snap in &stream[..12] {
        let request = Request {
            snap,
            received_ns: monotonic_ns(),
            stream: Some(&mut calibration),
        };
        online.plan_request(request, &mut out, &mut |_, _| u64::MAX);
    }
    e.plan(&rule, &mut out);
    assert_eq!((out.status, out.stage), (status::OK, 0));
    e.plan(&snap, &mut out);
    e.plan(&other, &mut out);
    assert_eq!(out.status, status::OK);
    ALLOC.start(Scope::AllThreads);
    for _ in 0..3 {
        e.plan(&rule, &mut out);
        e.plan(&snap, &mut out);
        e.plan(&other, &mut out);
    }
    for snap in &stream[12..] {
        let request = Request {
            snap,
            received_ns: monotonic_ns(),
            stream: Some(&mut calibration),
        };
        online.plan_request(request, &mut out, &mut |_, _| u64::MAX);
    }
    let allocations = ALLOC.stop();
    assert_eq!(out.stage, 2);
    assert_eq!(
        allocations, 0,
        "allocations on the request path after warm-up ({threads} threads)"
    );
}
