//! Rust round trips: plan, echo, status.

use crate::common::{assert_same_plan, in_process};
use rp_client::{PlanError, PlannerClient};
use rp_proto::{monotonic_ns, status, SceneSnapshot};
use rp_tests::*;
use std::time::Duration;

#[test]
fn rust_plan_equals_in_process_engine() {
    init();
    let d = DaemonProc::start(&unique_service("roundtrip"), &["--budget-ms", "60000"]);
    let client = PlannerClient::connect(&d.service).unwrap();
    for scene in [merge_scene(), busy_scene(12)] {
        let mut loan = client.loan().unwrap();
        let now = monotonic_ns();
        scene
            .write_snapshot(now, now + 30_000_000_000, &mut loan)
            .unwrap();
        let pending = loan.send().unwrap();
        let reply = pending.wait(Duration::from_secs(30)).unwrap();
        // The request as the daemon saw it: same bytes (seq/client_id were
        // stamped by send) and the same deadline.
        let mut snap = SceneSnapshot::new_boxed();
        scene
            .write_snapshot(now, now + 30_000_000_000, &mut snap)
            .unwrap();
        snap.header.seq = reply.seq;
        snap.header.client_id = reply.client_id;
        let local = in_process(&snap);
        assert_eq!(reply.status, status::OK);
        assert!(reply.recv_ns <= reply.dequeue_ns && reply.dequeue_ns <= reply.send_ns);
        assert_same_plan(&reply, &local);
        // The convenience path agrees too.
        let plan = client.plan(&scene, Duration::from_secs(30)).unwrap();
        assert_eq!(plan.waypoints, reply.waypoints().to_vec());
    }
}

#[test]
fn echo_flag_and_echo_daemon_answer_without_planning() {
    init();
    let d = DaemonProc::start(&unique_service("echo"), &[]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let r = client.echo(Duration::from_secs(10)).unwrap();
    assert_eq!(r.status, status::ECHO);
    assert_eq!(r.num_waypoints, 0);
    drop(r);
    drop(client);
    drop(d);

    let d = DaemonProc::start(&unique_service("echo-daemon"), &["--echo"]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let mut loan = client.loan().unwrap();
    let now = monotonic_ns();
    merge_scene()
        .write_snapshot(now, now + 5_000_000_000, &mut loan)
        .unwrap();
    let r = loan.send().unwrap().wait(Duration::from_secs(10)).unwrap();
    assert_eq!(r.status, status::ECHO);
    assert_eq!(r.seq, 1);
}

#[test]
fn seq_is_echoed_and_increments() {
    init();
    let d = DaemonProc::start(&unique_service("seq"), &[]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let mut seen = vec![];
    for _ in 0..5 {
        let r = client.echo(Duration::from_secs(10)).unwrap();
        seen.push(r.seq);
    }
    assert_eq!(seen, vec![1, 2, 3, 4, 5]);
}

#[test]
fn connect_without_daemon_is_daemon_absent() {
    init();
    let e = PlannerClient::connect(&unique_service("absent")).unwrap_err();
    assert_eq!(e, rp_client::ConnectError::DaemonAbsent);
    let _ = PlanError::DaemonAbsent;
}

#[test]
fn status_subcommand_reports_counters() {
    init();
    let d = DaemonProc::start(&unique_service("status"), &["--status-period-ms", "20"]);
    let client = PlannerClient::connect(&d.service).unwrap();
    for _ in 0..3 {
        client
            .plan(&merge_scene(), Duration::from_secs(10))
            .unwrap();
    }
    client.echo(Duration::from_secs(10)).unwrap();
    let v = eventually("status shows the requests", || {
        let out = std::process::Command::new(plannerd_bin())
            .args(["status", "--json", "--service", &d.service])
            .env("IOX2_LOG_LEVEL", "Error")
            .output()
            .unwrap();
        let v: serde_json::Value =
            serde_json::from_slice(&out.stdout).map_err(|_| PlanError::Ipc)?;
        // Readiness probing (DaemonProc::start) sent at least one echo too.
        if v["served"].as_u64() == Some(3) && v["echoed"].as_u64() >= Some(2) {
            Ok(v)
        } else {
            Err(PlanError::Timeout)
        }
    });
    assert_eq!(
        v["received"].as_u64(),
        Some(3 + v["echoed"].as_u64().unwrap()),
        "{v}"
    );
    assert_eq!(v["rejected"].as_u64(), Some(0));
    assert_eq!(v["pid"].as_u64(), Some(d.pid() as u64));
    // Text form.
    let out = std::process::Command::new(plannerd_bin())
        .args(["status", "--service", &d.service])
        .env("IOX2_LOG_LEVEL", "Error")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("served 3"));
}

/// Replies kept alive do not use up the client's in-flight requests: more
/// replies than the daemon admits in flight per client (4 by default) can
/// be held at once while new requests go out.
#[test]
fn held_replies_do_not_block_new_requests() {
    init();
    let d = DaemonProc::start(&unique_service("roundtrip"), &[]);
    let client = PlannerClient::connect(&d.service).unwrap();
    let held: Vec<_> = (0..10)
        .map(|i| {
            client
                .echo(Duration::from_secs(5))
                .unwrap_or_else(|e| panic!("echo {i} with {i} replies held: {e}"))
        })
        .collect();
    let seqs: Vec<u64> = held.iter().map(|r| r.seq).collect();
    assert_eq!(seqs, (1..=10).collect::<Vec<_>>());
}
