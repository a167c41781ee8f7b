//! The ping-pong hot loop of `planner-load` (`rp_load::ping_pong`)
//! allocates nothing per request in our code, against a real daemon
//! process, in event and in spin mode. Measured as the difference between
//! a run of 600 and one of 100 requests (the fixed cost is the histograms).
//! iceoryx2 0.10 itself allocates once per request on the client side:
//! `Client::loan_uninit` creates a 48-byte shared-state `Rc`
//! (`ChunkMutSharedState::new`, `request_mut_uninit.rs:270`; traced with a
//! backtrace from this allocator), like `Server::receive` on the daemon
//! side (see `server/tests/alloc.rs`). The bound is exactly that one, so
//! any allocation the client or the load loop adds makes this fail.

use rp_client::{ClientOptions, PlannerClient};
use rp_load::{ping_pong, Limits, RunConfig, Template};
use rp_testkit::alloc::{mark_this_thread, CountingAllocator, Scope};
use rp_testkit::scene::highway_scene;
use rp_tests::{init, unique_service, DaemonProc};
use std::time::Duration;

/// Counts on the thread running the loop only (it marks itself).
#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator::new();

fn allocations_of(client: &PlannerClient, t: &Template, count: u64) -> (u64, u64) {
    let cfg = RunConfig {
        budget: Duration::from_secs(1),
        timeout: Duration::from_secs(10),
        limits: Limits::new(Some(count), Some(Duration::from_secs(60)), 0),
        warmup: 0,
        daemon_pid: None,
        progress: false,
    };
    ALLOC.start(Scope::MarkedThreads);
    mark_this_thread(true);
    let st = ping_pong(client, t, &cfg);
    mark_this_thread(false);
    let n = ALLOC.stop();
    assert_eq!((st.sent, st.echoed, st.lost), (count, count, 0));
    (n, st.sent)
}

#[test]
fn ping_pong_allocates_nothing_per_request() {
    init();
    let t = Template::new(&highway_scene(8, 1), true).unwrap();
    for spin in [false, true] {
        let args: &[&str] = if spin { &["--spin"] } else { &[] };
        let d = DaemonProc::start(&unique_service("load-alloc"), args);
        let client = PlannerClient::connect_with(
            &d.service,
            ClientOptions {
                spin,
                ..Default::default()
            },
        )
        .unwrap();
        // Warm up the connection (first-use allocations of the ports).
        allocations_of(&client, &t, 50);
        let (small, _) = allocations_of(&client, &t, 100);
        let (large, _) = allocations_of(&client, &t, 600);
        // iceoryx2's own: one per loan.
        const ICEORYX2_PER_REQUEST: u64 = 1;
        assert_eq!(
            large - small,
            500 * ICEORYX2_PER_REQUEST,
            "spin = {spin}: 100 requests allocated {small} times, 600 requests {large} times"
        );
    }
}
