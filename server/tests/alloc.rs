//! The request path allocates nothing in our code after warm-up.
//!
//! The daemon runs on a thread of this test process under a counting global
//! allocator that only counts on that thread while armed. iceoryx2 0.10
//! itself allocates in `Server::receive` (the shared loan counter `Arc` of
//! every `ActiveRequest`, measured 2 per request, traced to
//! `port/server.rs:648`); the bound is exactly that, so any allocation the
//! daemon or the engine adds on the request path makes this fail. (This is
//! also why the daemon sleeps on the listener rather than a WaitSet: in 0.10
//! the WaitSet allocates a Vec of triggered fds on every wake-up.)

use rp_client::PlannerClient;
use rp_proto::{monotonic_ns, Scene};
use rp_server::{Daemon, ServerConfig};
use rp_testkit::alloc::{mark_this_thread, CountingAllocator, Scope};
use std::time::Duration;

/// Counts on the daemon's thread only (it marks itself).
#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator::new();

/// Allocations iceoryx2 0.10 makes per request in `Server::receive`.
const ICEORYX2_ALLOCS_PER_REQUEST: f64 = 2.0;

fn per_request(spin: bool, echo: bool, record: bool) -> f64 {
    iceoryx2_log_quiet();
    let record_dir = std::env::temp_dir().join(format!("rp-alloc-record-{}", std::process::id()));
    let cfg = ServerConfig {
        service: format!(
            "rp-alloc-test/{}/{spin}-{echo}-{record}",
            std::process::id()
        ),
        spin,
        echo,
        // Two engine threads: the daemon's thread takes part in the
        // engine's parallel sections (the worker's own allocations are
        // counted by rp-planner's tests/alloc.rs).
        threads: 2,
        record_dir: record.then(|| record_dir.clone()),
        summary_secs: 0,
        status_period_ms: 60_000,
        ..Default::default()
    };
    let service = cfg.service.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    let t = std::thread::spawn(move || {
        let mut d = Daemon::new(cfg).unwrap();
        tx.send(d.stop_handle()).unwrap();
        mark_this_thread(true);
        d.run().unwrap();
    });
    let stop = rx.recv().unwrap();
    let scene = Scene::from_json(include_str!("../src/demo_scene.json")).unwrap();
    let client = PlannerClient::connect(&service).unwrap();
    let run = |n: usize| {
        for _ in 0..n {
            let mut loan = client.loan().unwrap();
            let now = monotonic_ns();
            scene
                .write_snapshot(now, now + 10_000_000_000, &mut loan)
                .unwrap();
            let r = loan.send().unwrap().wait(Duration::from_secs(10)).unwrap();
            assert!(r.num_waypoints > 0 || echo);
        }
    };
    run(50);
    ALLOC.start(Scope::MarkedThreads);
    let n = 200;
    run(n);
    let per = ALLOC.stop() as f64 / n as f64;
    stop.stop();
    t.join().unwrap();
    if record {
        // Every request was handed to the recorder (none dropped at this
        // pace) and written.
        let files = rp_proto::record::recording_files(&record_dir).unwrap();
        let frames: usize = files
            .iter()
            .map(|f| {
                rp_proto::record::RecordReader::open(f)
                    .unwrap()
                    .read_all()
                    .unwrap()
                    .len()
            })
            .sum();
        assert_eq!(frames, 50 + n);
        std::fs::remove_dir_all(&record_dir).unwrap();
    }
    eprintln!(
        "spin={spin} echo={echo} record={record}: {per:.2} allocations per request on the daemon thread"
    );
    per
}

fn iceoryx2_log_quiet() {
    rp_client::init_iceoryx2_logging();
}

#[test]
fn hot_path_allocations_stay_within_iceoryx2s_own() {
    for (spin, echo, record) in [
        (false, true, false),
        (false, false, false),
        (true, false, false),
        (false, false, true),
    ] {
        let per = per_request(spin, echo, record);
        assert!(
            per <= ICEORYX2_ALLOCS_PER_REQUEST,
            "spin={spin} echo={echo} record={record}: {per} allocations per request"
        );
    }
}
