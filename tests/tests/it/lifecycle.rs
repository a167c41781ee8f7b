//! Daemon death, restart and graceful shutdown.

use rp_client::{PlanError, PlannerClient};
use rp_proto::{monotonic_ns, status};
use rp_tests::*;
use std::time::Duration;

#[test]
fn sigkilled_daemon_is_detected_and_clients_reconnect_after_restart() {
    init();
    let mut d = DaemonProc::start(&unique_service("restart"), &[]);
    let client = PlannerClient::connect(&d.service).unwrap();
    client
        .plan(&merge_scene(), Duration::from_secs(10))
        .unwrap();
    d.kill9();
    // In-flight or new: an error, within the request's timeout.
    let e = client
        .plan(&merge_scene(), Duration::from_millis(200))
        .unwrap_err();
    assert!(
        matches!(e, PlanError::DaemonGone | PlanError::DaemonAbsent),
        "got {e:?}"
    );
    // Still an error while the daemon is down (no hang).
    let e = client
        .plan(&merge_scene(), Duration::from_millis(200))
        .unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::DaemonGone | PlanError::DaemonAbsent | PlanError::Timeout
        ),
        "{e:?}"
    );
    d.restart();
    // The same client object plans again once it has reconnected.
    let plan = eventually("plan after restart", || {
        client.plan(&merge_scene(), Duration::from_secs(5))
    });
    assert_eq!(plan.status, "ok");
    // A request in flight while the daemon dies.
    let mut loan = client.loan().unwrap();
    let now = monotonic_ns();
    rp_tests::busy_scene(48)
        .write_snapshot(now, now + 30_000_000_000, &mut loan)
        .unwrap();
    let pending = loan.send().unwrap();
    d.kill9();
    match pending.wait(Duration::from_secs(20)) {
        // Either it was answered before the kill, or the death is reported.
        Ok(r) => assert_eq!(r.status, status::OK),
        Err(e) => assert!(matches!(e, PlanError::DaemonGone), "got {e:?}"),
    }
    d.restart();
    eventually("plan after second restart", || {
        client.plan(&merge_scene(), Duration::from_secs(5))
    });
}

#[test]
fn sigterm_answers_in_flight_requests_and_exits_zero() {
    init();
    let mut d = DaemonProc::start(&unique_service("sigterm"), &[]);
    let clients: Vec<_> = (0..4)
        .map(|_| PlannerClient::connect(&d.service).unwrap())
        .collect();
    let scene = busy_scene(24);
    let mut pendings = vec![];
    for c in &clients {
        for _ in 0..4 {
            let mut loan = c.loan().unwrap();
            let now = monotonic_ns();
            scene
                .write_snapshot(now, now + 30_000_000_000, &mut loan)
                .unwrap();
            pendings.push(loan.send().unwrap());
        }
    }
    d.signal(libc::SIGTERM);
    let mut answered = 0;
    for p in pendings {
        let r = p
            .wait_raw(Duration::from_secs(30))
            .unwrap_or_else(|e| panic!("in-flight request not answered: {e}\n{}", d.log_text()));
        assert!(
            matches!(r.status, status::OK | status::UNAVAILABLE),
            "status {}",
            r.status
        );
        answered += 1;
    }
    assert_eq!(answered, 16);
    let st = d.wait_exit();
    assert_eq!(st.code(), Some(0), "log:\n{}", d.log_text());
    // After a clean exit nothing serves the name any more.
    let e = clients[0]
        .plan(&scene, Duration::from_millis(100))
        .unwrap_err();
    assert!(
        matches!(e, PlanError::DaemonAbsent | PlanError::DaemonGone),
        "{e:?}"
    );
}
