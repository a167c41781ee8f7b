//! The hot path allocates nothing after warm-up: a counting global
//! allocator watches a second plan of the same size.

use rp_planner::{Engine, EngineConfig};
use rp_proto::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn no_allocation_per_request_after_warm_up() {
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
    let mut out = PlanResponse::new_boxed();
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    e.plan(&rule, &mut out);
    assert_eq!((out.status, out.stage), (status::OK, 0));
    e.plan(&snap, &mut out);
    e.plan(&other, &mut out);
    assert_eq!(out.status, status::OK);
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..3 {
        e.plan(&rule, &mut out);
        e.plan(&snap, &mut out);
        e.plan(&other, &mut out);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(out.stage, 2);
    assert_eq!(
        after - before,
        0,
        "allocations on the request path after warm-up"
    );
}
