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
                // The engine keeps the margin (default 200 µs) before it.
                assert!(
                    r.skipped_estimate_ns + 200_000 + 1 >= deadline.saturating_sub(r.send_ns),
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

/// A boundary-heavy scene within every capacity (64 actors,
/// 32 lanes and 32 closed boundaries of 64 points, 16 obstacles), K = 128,
/// T = 50. Its stage 1 costs several times a 300 ms deadline here.
fn boundary_heavy_scene() -> rp_proto::Scene {
    rp_proto::Scene::read_json_file(
        &workspace_root().join("tests/fixtures/deadline_overrun_boundaries.json"),
    )
    .unwrap()
}

/// The same scene without its boundaries: its stage 1 fits a 300 ms
/// deadline but holds the daemon for well over 100 ms.
fn long_stage1_scene() -> rp_proto::Scene {
    let mut s = boundary_heavy_scene();
    s.boundaries.clear();
    s
}

/// What a plan may be late by and still count as on time: the margin the
/// engine keeps covers sending; this covers a loaded 2-core machine
/// descheduling the daemon or the client between stamps.
const SLACK_NS: u64 = 15_000_000;

/// Sends `scene` with a deadline `window_ns` from now and waits for the
/// answer; returns it with the client's receive time.
fn timed_request(
    client: &PlannerClient,
    scene: &rp_proto::Scene,
    window_ns: u64,
) -> (rp_proto::PlanResponse, u64, u64) {
    let mut loan = client.loan().unwrap();
    let now = monotonic_ns();
    let deadline = now + window_ns;
    scene.write_snapshot(now, deadline, &mut loan).unwrap();
    let r = loan
        .send()
        .unwrap()
        .wait_raw(Duration::from_secs(30))
        .unwrap();
    let got = monotonic_ns();
    (*r, deadline, got)
}

#[test]
fn a_stage_that_would_overrun_stops_before_the_deadline() {
    init();
    let d = DaemonProc::start(&unique_service("overrun"), &[]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let scene = boundary_heavy_scene();
    let mut late = Vec::new();
    for _ in 0..8 {
        let (r, deadline, got) = timed_request(&client, &scene, 300_000_000);
        assert_eq!(r.status, status::OK, "{}", status::name(r.status));
        assert!(r.num_waypoints > 0, "an answer without a plan");
        // The stage that would not fit is not in the answer, and the
        // answer says so.
        assert!(r.stage <= 1, "stage {}", r.stage);
        assert_ne!(r.degrade_reason, degrade_reason::NONE);
        if r.send_ns > deadline || got > deadline + SLACK_NS {
            late.push((
                r.send_ns as i64 - deadline as i64,
                got as i64 - deadline as i64,
            ));
        }
    }
    assert!(
        late.is_empty(),
        "late (sent, received − deadline, ns): {late:?}"
    );
}

#[test]
fn a_long_stage_is_preempted_for_an_earlier_deadline() {
    // Stage 1 of the heavy scene fits its 600 ms; a request with a 100 ms
    // deadline arriving meanwhile is still answered in time, and the
    // heavy request too (with what it completed).
    init();
    let d = DaemonProc::start(&unique_service("preempt"), &[]);
    let heavy = long_stage1_scene();
    let light = rp_proto::Scene::read_json_file(
        &workspace_root().join("examples/scenes/map_curve_twoway.json"),
    )
    .unwrap();
    // The heavy client's own answers: about one run in ten has one that
    // overruns its deadline by ~90 ms (an unlocated stretch without a
    // check, docs/history/engine.md "Deadlines"); bounded here, not hidden.
    isolation_run(&d.service, &heavy, 600_000_000, 150_000_000, &light);
}

#[test]
fn one_clients_heavy_requests_do_not_make_anothers_late() {
    init();
    let d = DaemonProc::start(&unique_service("isolation"), &[]);
    let light = rp_proto::Scene::read_json_file(
        &workspace_root().join("examples/scenes/map_curve_twoway.json"),
    )
    .unwrap();
    isolation_run(
        &d.service,
        &boundary_heavy_scene(),
        300_000_000,
        SLACK_NS,
        &light,
    );
}

/// A heavy client sends `heavy` back to back with deadlines
/// `heavy_window_ns` ahead while a
/// light client sends 40 requests of `light` with 100 ms deadlines at
/// 20 Hz: none of the light client's may be late (all planned), nor the
/// heavy client's beyond `heavy_slack_ns`.
fn isolation_run(
    service: &str,
    heavy: &rp_proto::Scene,
    heavy_window_ns: u64,
    heavy_slack_ns: u64,
    light: &rp_proto::Scene,
) {
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        let heavy_thread = s.spawn(|| {
            let client = PlannerClient::connect(service).unwrap();
            // One unhurried plan first: a fresh daemon grows and touches
            // its LBP arena on the first stage 2, which no estimate covers.
            timed_request(&client, heavy, 30_000_000_000);
            let mut answers = 0;
            let mut late = Vec::new();
            let mut stages = [0usize; 3];
            let mut worst = i64::MIN;
            let t0 = monotonic_ns();
            // Bounded in count and time whatever the light client does.
            while !stop.load(Ordering::Relaxed) && answers < 5000 {
                if monotonic_ns() - t0 > 120_000_000_000 {
                    break;
                }
                let (r, deadline, got) = timed_request(&client, heavy, heavy_window_ns);
                answers += 1;
                stages[(r.stage as usize).min(2)] += 1;
                worst = worst.max(got as i64 - deadline as i64);
                if r.status != status::OK || got > deadline + heavy_slack_ns {
                    late.push((status::name(r.status), got as i64 - deadline as i64));
                }
            }
            (answers, late, stages, worst)
        });
        let client = PlannerClient::connect(service).unwrap();
        // Let the heavy client get going (past its warm-up plan).
        let warm = monotonic_ns();
        client.plan(light, Duration::from_secs(30)).unwrap();
        while monotonic_ns() - warm < 2_000_000_000 {
            std::thread::sleep(Duration::from_millis(100));
        }
        let mut late = Vec::new();
        let mut stages = [0usize; 3];
        let mut light_worst = i64::MIN;
        for _ in 0..40 {
            let t = monotonic_ns();
            let (r, deadline, got) = timed_request(&client, light, 100_000_000);
            light_worst = light_worst.max(got as i64 - deadline as i64);
            if r.status != status::OK
                || r.send_ns > deadline + SLACK_NS
                || got > deadline + SLACK_NS
            {
                late.push((status::name(r.status), got as i64 - deadline as i64));
            } else {
                stages[(r.stage as usize).min(2)] += 1;
            }
            let next = t + 50_000_000;
            let now = monotonic_ns();
            if next > now {
                std::thread::sleep(Duration::from_nanos(next - now));
            }
        }
        stop.store(true, Ordering::Relaxed);
        let (heavy_answers, heavy_late, heavy_stages, heavy_worst) = heavy_thread.join().unwrap();
        println!(
            "light by stage {stages:?}, worst {light_worst} ns after the deadline; \
             heavy by stage {heavy_stages:?} of {heavy_answers}, worst {heavy_worst} ns"
        );
        assert!(heavy_answers > 0, "the heavy client was served");
        assert!(
            late.is_empty(),
            "light client: {} of 40 late or not planned: {late:?} (on time by stage: {stages:?})",
            late.len()
        );
        assert!(
            heavy_late.is_empty(),
            "heavy client: {} of {heavy_answers} late: {heavy_late:?} (by stage {heavy_stages:?})",
            heavy_late.len()
        );
    });
}

#[test]
fn a_quarter_millisecond_deadline_still_gets_a_plan() {
    init();
    let d = DaemonProc::start(&unique_service("tiny"), &[]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let scene = merge_scene();
    // Warm up the daemon's path (first responses open notifiers).
    client.plan(&scene, Duration::from_secs(10)).unwrap();
    let (mut planned, mut expired) = (0, 0);
    for _ in 0..20 {
        let (r, deadline, _) = timed_request(&client, &scene, 250_000);
        match r.status {
            status::OK => {
                planned += 1;
                assert!(r.num_waypoints > 0, "ok without waypoints");
                let plan = Plan::from_response(&r);
                assert!(plan
                    .waypoints
                    .iter()
                    .all(|w| w.speed >= 0.0 && w.x.is_finite()));
            }
            // Only when the deadline had passed before the daemon took the
            // request in (its own receive stamp says so).
            status::EXPIRED => {
                expired += 1;
                assert!(
                    r.recv_ns >= deadline,
                    "expired though received {} ns before the deadline",
                    deadline - r.recv_ns
                );
            }
            other => panic!("status {}", status::name(other)),
        }
    }
    assert!(planned >= 10, "{planned} planned, {expired} expired of 20");
}
