//! Deadlines: short budgets degrade, past deadlines expire.

use rp_client::{PlanError, PlannerClient};
use rp_proto::{monotonic_ns, status, stop_reason, Plan};
use rp_tests::*;
use std::time::Duration;

#[test]
fn short_budget_comes_back_before_the_deadline_degraded() {
    init();
    let d = DaemonProc::start(&unique_service("budget"), &["--budget-ms", "60000"]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let scene = busy_scene(16);
    // Unhurried plan of the same scene for reference.
    let full = client.plan(&scene, Duration::from_secs(30)).unwrap();
    for budget_us in [1_000u64, 3_000] {
        let mut loan = client.loan().unwrap();
        let now = monotonic_ns();
        let deadline = now + budget_us * 1000;
        scene.write_snapshot(now, deadline, &mut loan).unwrap();
        let r = loan
            .send()
            .unwrap()
            .wait_raw(Duration::from_secs(30))
            .unwrap();
        if r.status == status::EXPIRED {
            // The daemon could not even start before the deadline (a loaded
            // machine); that is the contract too, but then try once more.
            continue;
        }
        assert_eq!(r.status, status::OK);
        assert!(
            r.send_ns <= deadline,
            "sent {} ns after the deadline",
            r.send_ns - deadline
        );
        let degraded = r.stage < 2 || r.stop_reason == stop_reason::DEADLINE;
        assert!(degraded, "stage {} stop {}", r.stage, r.stop_reason);
        assert!(
            r.stage <= full.stage,
            "short budget reached a higher stage than the full plan"
        );
        assert!(Plan::from_response(&r).degraded());
        assert!(!r.waypoints().is_empty(), "a degraded plan is still a plan");
    }
}

#[test]
fn past_deadline_is_expired_without_planning() {
    init();
    let d = DaemonProc::start(&unique_service("expired"), &[]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let mut loan = client.loan().unwrap();
    let now = monotonic_ns();
    merge_scene()
        .write_snapshot(now - 20_000_000, now - 10_000_000, &mut loan)
        .unwrap();
    let pending = loan.send().unwrap();
    let e = pending.wait(Duration::from_secs(10)).unwrap_err();
    assert_eq!(e, PlanError::Expired);
    // The raw response says so as well, with nothing planned.
    let mut loan = client.loan().unwrap();
    merge_scene()
        .write_snapshot(now - 20_000_000, now - 10_000_000, &mut loan)
        .unwrap();
    let r = loan
        .send()
        .unwrap()
        .wait_raw(Duration::from_secs(10))
        .unwrap();
    assert_eq!(r.status, status::EXPIRED);
    assert_eq!(r.num_waypoints, 0);
    // And the daemon still plans what is on time.
    client
        .plan(&merge_scene(), Duration::from_secs(10))
        .unwrap();
}
