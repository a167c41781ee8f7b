//! Deadlines: short budgets degrade, past deadlines expire.

use rp_client::{PlanError, PlannerClient};
use rp_proto::{degrade_reason, monotonic_ns, status, stop_reason, Plan};
use rp_tests::*;
use std::time::Duration;

#[test]
fn short_budget_comes_back_before_the_deadline_degraded() {
    init();
    let d = DaemonProc::start(
        &unique_service("budget"),
        &["--budget-ms", "60000", "--status-period-ms", "20"],
    );
    let client = PlannerClient::connect(&d.service).unwrap();
    let scene = busy_scene(16);
    // Unhurried plan of the same scene for reference.
    let full = client.plan(&scene, Duration::from_secs(30)).unwrap();
    let mut skipped_stages = 0u64;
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
        // The answer says why: a stage skipped with its estimate, or LBP
        // cut by the deadline.
        match r.degrade_reason {
            degrade_reason::STAGE1_SKIPPED | degrade_reason::STAGE2_SKIPPED => {
                skipped_stages += 1;
                assert!(r.skipped_estimate_ns > 0, "a skip without its estimate");
                // Skipped because it did not fit in what was left when
                // the engine decided (before the answer was sent).
                assert!(
                    r.skipped_estimate_ns + 1 >= deadline.saturating_sub(r.send_ns),
                    "stage skipped though its estimate {} ns fit the {} ns left at sending",
                    r.skipped_estimate_ns,
                    deadline.saturating_sub(r.send_ns)
                );
            }
            degrade_reason::LBP_DEADLINE => assert_eq!(r.skipped_estimate_ns, 0),
            other => panic!("degraded answer with degrade_reason {other}"),
        }
        let plan = Plan::from_response(&r);
        assert!(plan.degraded());
        assert_eq!(plan.degrade_reason, degrade_reason::name(r.degrade_reason));
        assert_eq!(plan.skipped_estimate_ns, r.skipped_estimate_ns);
        assert!(!r.waypoints().is_empty(), "a degraded plan is still a plan");
    }
    // `plannerd status` counts the skipped stages (a sample published
    // after the last answer: the period is 20 ms).
    std::thread::sleep(Duration::from_millis(200));
    let s = plannerd_status_json(&d.service);
    let skips = s["stage1_skips"].as_u64().unwrap() + s["stage2_skips"].as_u64().unwrap();
    assert!(
        skips >= skipped_stages,
        "status counts {skips} skipped stages, the answers said {skipped_stages}: {s}"
    );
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
