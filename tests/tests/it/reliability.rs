//! Reliability: recovery after stalls (F1) and isolation of answers (F2).

use rp_client::PlannerClient;
use rp_proto::{monotonic_ns, status, Scene};
use rp_tests::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Sends `scene` with a deadline of `budget` from now and waits for the raw
/// answer.
fn ask(client: &PlannerClient, scene: &Scene, budget: Duration) -> rp_proto::PlanResponse {
    let mut loan = client.loan().unwrap();
    let now = monotonic_ns();
    scene
        .write_snapshot(now, now + budget.as_nanos() as u64, &mut loan)
        .unwrap();
    *loan.send().unwrap().wait_raw(WATCHDOG).unwrap()
}

use rp_tests::plannerd_status_json as status_json;

/// F1: a daemon stopped (SIGSTOP) and continued 50 times while a stream of
/// small scenes keeps it busy measures some stages as taking the length of
/// the stop. One second after the last stop, a larger scene with a
/// generous deadline must again get the full (stage 2) plan.
#[test]
fn stalls_do_not_leave_the_daemon_degraded() {
    init();
    let d = DaemonProc::start(
        &unique_service("stall"),
        &["--budget-ms", "1000", "--status-period-ms", "50"],
    );
    let big = busy_scene(12);
    let probe = PlannerClient::connect(&d.service).unwrap();
    assert_eq!(ask(&probe, &big, Duration::from_secs(1)).stage, 2);

    let stop = Arc::new(AtomicBool::new(false));
    let stream = {
        let (service, stop) = (d.service.clone(), stop.clone());
        std::thread::spawn(move || {
            let c = PlannerClient::connect(&service).unwrap();
            let small = busy_scene(3);
            let mut n = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let r = ask(&c, &small, Duration::from_millis(50));
                assert_ne!(r.status, status::REJECTED);
                n += 1;
            }
            n
        })
    };
    std::thread::sleep(Duration::from_millis(200));
    for i in 0..50u64 {
        d.signal(libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(60));
        d.signal(libc::SIGCONT);
        std::thread::sleep(Duration::from_millis(10 + (i * 7) % 30));
    }
    stop.store(true, Ordering::Relaxed);
    let streamed = stream.join().unwrap();
    assert!(
        streamed > 30,
        "the stream kept the daemon busy ({streamed})"
    );

    std::thread::sleep(Duration::from_secs(1));
    let r = ask(&probe, &big, Duration::from_secs(1));
    assert_eq!(r.status, status::OK);
    assert_eq!(
        r.stage,
        2,
        "still degraded 1 s after the stalls; status: {}",
        status_json(&d.service)
    );
    // The estimates are visible in `plannerd status` and have relaxed.
    std::thread::sleep(Duration::from_millis(120));
    let s = status_json(&d.service);
    for k in [
        "est_stage1_unit_ns",
        "est_pair_unit_ns",
        "est_finish_ns",
        "stage1_skips",
        "stage2_skips",
    ] {
        assert!(s[k].is_number(), "status lacks {k}: {s}");
    }
    assert!(s["est_stage1_unit_ns"].as_f64().unwrap() > 0.0);
}

/// F2: answers that carry no plan (rejected, expired, echo) reuse chunks
/// that held another client's full plan; past their counts they must be
/// all zero, and so must a plan's unused entries.
#[test]
fn rejected_and_expired_answers_carry_no_other_clients_data() {
    init();
    let d = DaemonProc::start(&unique_service("isolation"), &[]);
    let a = PlannerClient::connect(&d.service).unwrap();
    let b = PlannerClient::connect(&d.service).unwrap();
    let big = busy_scene(16);
    let small = busy_scene(2);
    for i in 0..50 {
        let plan = ask(&a, &big, Duration::from_secs(5));
        assert_eq!(plan.status, status::OK);
        assert!(plan.num_predictions as usize == big.actors.len());
        assert!(plan.beyond_counts_is_zero(), "plan {i}: unused entries");
        // Fewer actors than the chunk's previous answer had.
        let p2 = ask(&b, &small, Duration::from_secs(5));
        assert_eq!(p2.status, status::OK);
        assert!(p2.beyond_counts_is_zero(), "small plan {i} holds old data");
        ask(&a, &big, Duration::from_secs(5));
        let mut loan = b.loan().unwrap();
        let now = monotonic_ns();
        let (stamp, deadline) = match i % 3 {
            1 => (now - 20_000_000, now - 10_000_000),
            _ => (now, now + 5_000_000_000),
        };
        big.write_snapshot(stamp, deadline, &mut loan).unwrap();
        match i % 3 {
            0 => loan.header.num_actors = 200,
            1 => {}
            _ => loan.header.flags |= rp_proto::flags::ECHO,
        }
        let r = loan.send().unwrap().wait_raw(WATCHDOG).unwrap();
        let want = [status::REJECTED, status::EXPIRED, status::ECHO][i % 3];
        assert_eq!(r.status, want);
        assert_eq!((r.num_waypoints, r.num_predictions), (0, 0));
        assert!(
            r.beyond_counts_is_zero(),
            "answer {i} ({}) carries another request's plan",
            status::name(r.status)
        );
    }
}

/// F7: stamps far from the daemon's clock are rejected with their own
/// reason (an hour ahead, 30 s behind); a stamp just behind is planned.
#[test]
fn stamps_far_from_the_daemon_clock_are_rejected() {
    init();
    let d = DaemonProc::start(&unique_service("stamps"), &[]);
    let c = PlannerClient::connect(&d.service).unwrap();
    let scene = merge_scene();
    let hour = 3_600_000_000_000u64;
    let now = monotonic_ns();
    for (stamp, deadline) in [
        (now + hour, now + hour + 1_000_000_000),
        (now - 30_000_000_000, now + 5_000_000_000),
    ] {
        let mut loan = c.loan().unwrap();
        scene.write_snapshot(stamp, deadline, &mut loan).unwrap();
        let r = loan.send().unwrap().wait_raw(WATCHDOG).unwrap();
        assert_eq!(r.status, status::REJECTED);
        assert_eq!(
            (r.reject_reason, r.reject_field),
            (
                rp_proto::reason::STAMP_FAR_FROM_CLOCK,
                rp_proto::field::HEADER_STAMP
            )
        );
        assert!(r.beyond_counts_is_zero());
    }
    let now = monotonic_ns();
    let mut loan = c.loan().unwrap();
    scene
        .write_snapshot(now - 2_000_000_000, now + 5_000_000_000, &mut loan)
        .unwrap();
    assert_eq!(
        loan.send().unwrap().wait_raw(WATCHDOG).unwrap().status,
        status::OK
    );
}

/// F5/F6: SIGTERM while start-up waits (here for a rival daemon's server
/// slot, which it would retry for 3 s) ends the process at once with code
/// 0 and says so, instead of finishing start-up.
#[test]
fn sigterm_during_start_up_is_honoured() {
    init();
    let d = DaemonProc::start(&unique_service("startterm"), &[]);
    let rival = std::process::Command::new(plannerd_bin())
        .args(["serve", "--service", &d.service])
        .env("IOX2_LOG_LEVEL", "Error")
        .env("RUST_LOG", "warn")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(rival.id() as i32, libc::SIGTERM) };
    let out = rival.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.contains("during start-up"), "{err}");
    // The daemon that was serving is undisturbed.
    let c = PlannerClient::connect(&d.service).unwrap();
    c.plan(&merge_scene(), Duration::from_secs(10)).unwrap();
}

/// F4: a peer that created the service first with other limits makes
/// `plannerd serve` exit 2 with a message naming both sides' limits.
#[test]
fn a_service_created_with_other_limits_is_a_clear_start_up_error() {
    use iceoryx2::prelude::*;
    init();
    let service = unique_service("otherlimits");
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&rp_proto::names::request_response(&service)).unwrap();
    let _squatter = node
        .service_builder(&name)
        .request_response::<rp_proto::SceneSnapshot, rp_proto::PlanResponse>()
        .max_clients(2)
        .create()
        .unwrap();
    let out = std::process::Command::new(plannerd_bin())
        .args(["serve", "--service", &service])
        .env("IOX2_LOG_LEVEL", "Error")
        .env("RUST_LOG", "warn")
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("already exists"), "{err}");
    assert!(err.contains("max_clients = 2"), "{err}");
    assert!(err.contains("max_clients >= 16"), "{err}");
}

/// F4: the (max_clients + 1)-th client gets a typed `TooManyClients`, and
/// a port freed by a closed connection admits the next one.
#[test]
fn too_many_clients_is_a_typed_error() {
    init();
    let d = DaemonProc::start(&unique_service("maxclients"), &["--max-clients", "2"]);
    // DaemonProc's readiness probe has closed its connection.
    let a = PlannerClient::connect(&d.service).unwrap();
    let b = PlannerClient::connect(&d.service).unwrap();
    match PlannerClient::connect(&d.service) {
        Err(rp_client::ConnectError::TooManyClients) => {}
        other => panic!("expected TooManyClients, got {:?}", other.map(|_| ())),
    }
    drop(b);
    let c = PlannerClient::connect(&d.service).unwrap();
    c.plan(&merge_scene(), Duration::from_secs(10)).unwrap();
    a.plan(&merge_scene(), Duration::from_secs(10)).unwrap();
}

/// F4 policy: one process with many client ports keeping every request
/// slot busy gets at most max(max_requests_per_client, queue_depth / 2)
/// queued at once; another process's requests still find room and are
/// planned, never answered `unavailable` for a full queue.
#[test]
fn one_process_cannot_hold_the_whole_queue() {
    use std::io::{BufRead, BufReader};
    init();
    let d = DaemonProc::start(
        &unique_service("hog"),
        &[
            "--queue-depth",
            "8",
            "--max-clients",
            "12",
            "--max-requests-per-client",
            "4",
            "--budget-ms",
            "1000",
        ],
    );
    let mut hog = std::process::Command::new(env!("CARGO_BIN_EXE_rp-test-peer"))
        .args(["hog", &d.service, "6"])
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(hog.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "READY");
    let c = PlannerClient::connect(&d.service).unwrap();
    let mut statuses = Vec::new();
    for _ in 0..40 {
        let r = ask(&c, &merge_scene(), Duration::from_secs(10));
        statuses.push(r.status);
    }
    let s = status_json(&d.service);
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(hog.id() as i32, libc::SIGKILL) };
    let _ = hog.wait();
    assert!(
        statuses.iter().all(|&st| st == status::OK),
        "{statuses:?}; status {s}"
    );
    assert!(
        s["unavailable"].as_u64().unwrap() > 0,
        "the hog was never held to its share: {s}"
    );
}
