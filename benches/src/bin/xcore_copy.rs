//! What the daemon's one copy of a request costs when the client has just
//! written it on the other core: a writer thread on core 1 fills a snapshot
//! exactly as `planner-load` does (the 20.8 KB template copy, then the
//! stamps), a reader thread on core 0 then times one operation on it. Runs
//! the four harness scenes and prints one markdown table.
//!
//! Operations: `copy_validated` (the daemon's intake: the counted copy and
//! validation in one pass); `validate` in place on the other core's lines
//! (reads the same bytes without copying — what skipping the copy would
//! cost; the daemon never does it, a peer could still write); a whole
//! 20.8 KB struct copy; and `validate` of a private copy already in this
//! core's cache (validation alone).
//!
//! `cargo run --release -p rp-bench --bin xcore_copy [-- --count N]`

use rp_bench::procs::{available_cpus, pin_self};
use rp_bench::{harness_scene, HARNESS_SCENES};
use rp_load::Template;
use rp_proto::{copy_validated, monotonic_ns, validate, SceneSnapshot};
use std::cell::UnsafeCell;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU32, Ordering};

/// The snapshot both threads use, handed over by `turn` (0: writer's,
/// 1: reader's), as a request chunk is handed over by iceoryx2.
struct Handover {
    snap: UnsafeCell<SceneSnapshot>,
    turn: AtomicU32,
}

// SAFETY: `snap` is only accessed by the thread whose turn it is; the
// turn is passed with release/acquire, so the accesses never overlap.
unsafe impl Sync for Handover {}

/// One timed operation of the reader.
#[derive(Clone, Copy)]
enum Op {
    CopyValidated,
    ValidateInPlace,
    WholeCopy,
    ValidateHot,
}

impl Op {
    const ALL: [Op; 4] = [
        Op::CopyValidated,
        Op::ValidateInPlace,
        Op::WholeCopy,
        Op::ValidateHot,
    ];

    fn label(self) -> &'static str {
        match self {
            Op::CopyValidated => "copy_validated (daemon intake)",
            Op::ValidateInPlace => "validate in place, other core's lines",
            Op::WholeCopy => "whole 20.8 KB struct copy",
            Op::ValidateHot => "validate a private copy in cache",
        }
    }
}

/// Percentiles (µs) of `count` timed runs of `op` on snapshots of
/// `template` written by the other core.
fn measure(template: &Template, op: Op, count: usize) -> [f64; 3] {
    const WARMUP: usize = 500;
    let shared = Handover {
        snap: UnsafeCell::new(*SceneSnapshot::new_boxed()),
        turn: AtomicU32::new(0),
    };
    let total = WARMUP + count;
    let mut ns = Vec::with_capacity(count);
    // Captured whole: a closure would capture the fields apart, and the
    // cell alone is not `Sync`.
    let shared = &shared;
    std::thread::scope(|scope| {
        scope.spawn(move || {
            pin_self(&[1]);
            for _ in 0..total {
                while shared.turn.load(Ordering::Acquire) != 0 {
                    std::hint::spin_loop();
                }
                let now = monotonic_ns();
                // SAFETY: the writer's turn (see `Handover`).
                template.fill(unsafe { &mut *shared.snap.get() }, now, now + 1_000_000_000);
                shared.turn.store(1, Ordering::Release);
            }
        });
        pin_self(&[0]);
        let mut private = SceneSnapshot::new_boxed();
        for i in 0..total {
            while shared.turn.load(Ordering::Acquire) != 1 {
                std::hint::spin_loop();
            }
            // SAFETY: the reader's turn (see `Handover`).
            let src = unsafe { &*shared.snap.get() };
            if let Op::ValidateHot = op {
                *private = *src;
            }
            let t0 = monotonic_ns();
            let ok = match op {
                Op::CopyValidated => copy_validated(src, &mut private).is_ok(),
                Op::ValidateInPlace => validate(src).is_ok(),
                Op::WholeCopy => {
                    *private = *std::hint::black_box(src);
                    true
                }
                Op::ValidateHot => validate(&private).is_ok(),
            };
            let dt = monotonic_ns() - t0;
            std::hint::black_box(&private);
            assert!(ok, "the template is valid");
            shared.turn.store(0, Ordering::Release);
            if i >= WARMUP {
                ns.push(dt);
            }
        }
    });
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() as f64 * q) as usize).min(ns.len() - 1)] as f64 / 1000.0;
    [at(0.5), at(0.9), at(0.99)]
}

fn main() -> ExitCode {
    let mut count = 20_000usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match (a.as_str(), args.next().and_then(|v| v.parse().ok())) {
            ("--count", Some(n)) if n > 0 => count = n,
            _ => {
                eprintln!("usage: xcore_copy [--count N]  (N > 0 timed runs per row)");
                return ExitCode::from(2);
            }
        }
    }
    if available_cpus() < 2 {
        eprintln!("xcore_copy: needs cores 0 and 1");
        return ExitCode::from(2);
    }
    println!("Snapshot written on core 1, operation timed on core 0; {count} runs per row after 500 warm-up.\n");
    println!("| scene | operation | p50 µs | p90 µs | p99 µs |");
    println!("|---|---|---|---|---|");
    for (label, n, k) in HARNESS_SCENES {
        // Sent as the latency harness's echo rows send them.
        let scene = harness_scene(n, k);
        let template = match Template::new(&scene, true) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("xcore_copy: scene {label}: {e}");
                return ExitCode::FAILURE;
            }
        };
        for op in Op::ALL {
            let [p50, p90, p99] = measure(&template, op, count);
            println!(
                "| {label} | {} | {p50:.2} | {p90:.2} | {p99:.2} |",
                op.label()
            );
        }
    }
    ExitCode::SUCCESS
}
