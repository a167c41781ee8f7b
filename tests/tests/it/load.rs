//! `planner-load` against a real daemon: ping-pong echo and rate mode with
//! `--json`; nothing lost or mismatched, percentiles present and ordered.

use rp_tests::*;
use serde_json::Value;
use std::process::Command;

fn planner_load(args: &[&str]) -> Value {
    let bin = target_profile_dir().join("planner-load");
    assert!(
        bin.exists(),
        "{} not found: run `cargo build -p rp-load` (or `cargo test --workspace`)",
        bin.display()
    );
    let out = Command::new(&bin)
        .args(args)
        .env(
            "IOX2_LOG_LEVEL",
            std::env::var("IOX2_LOG_LEVEL").unwrap_or("Error".into()),
        )
        .output()
        .expect("run planner-load");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "planner-load {args:?} failed: {}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"))
}

fn u(v: &Value, k: &str) -> u64 {
    v[k].as_u64()
        .unwrap_or_else(|| panic!("field {k} missing or not a count in {v}"))
}

fn check_clean(v: &Value, expect_sent: u64) {
    assert_eq!(u(v, "sent"), expect_sent, "{v}");
    assert_eq!(u(v, "answered"), u(v, "sent"), "{v}");
    for k in ["lost", "mismatched", "rejected", "expired", "errors"] {
        assert_eq!(u(v, k), 0, "{k} in {v}");
    }
    let _ = u(v, "degraded");
    for h in ["rtt", "queue", "compute"] {
        let p = |k: &str| {
            v[h][k]
                .as_f64()
                .unwrap_or_else(|| panic!("{h}.{k} missing in {v}"))
        };
        let (p50, p90, p99, p999, max) = (
            p("p50_us"),
            p("p90_us"),
            p("p99_us"),
            p("p999_us"),
            p("max_us"),
        );
        assert!(
            0.0 <= p50 && p50 <= p90 && p90 <= p99 && p99 <= p999 && p999 <= max,
            "{h} percentiles not ordered: {}",
            v[h]
        );
        assert_eq!(v[h]["count"].as_u64(), Some(u(v, "answered")), "{h}.count");
    }
    assert!(v["rtt"]["p50_us"].as_f64().unwrap() > 0.0, "{v}");
}

#[test]
fn ping_pong_echo_json() {
    init();
    let d = DaemonProc::start(&unique_service("load"), &[]);
    let v = planner_load(&[
        "ping-pong",
        "--service",
        &d.service,
        "--echo",
        "--count",
        "300",
        "--json",
    ]);
    check_clean(&v, 300);
    assert_eq!(u(&v, "echoed"), 300, "{v}");
    assert_eq!(v["mode"], "ping-pong");
    // The daemon was found from the service (its pid), and its CPU time read.
    assert_eq!(v["cpu"]["daemon_pid"].as_i64(), Some(d.pid() as i64), "{v}");
    assert!(v["cpu"]["daemon_ms"].as_f64().is_some(), "{v}");
    assert!(
        v["from_schedule"].is_null(),
        "ping-pong has no schedule: {v}"
    );
    // Echo work is copy + validate: the daemon's share of the round trip
    // is below the round trip itself.
    assert!(v["compute"]["p50_us"].as_f64().unwrap() <= v["rtt"]["p50_us"].as_f64().unwrap());
}

#[test]
fn rate_mode_json() {
    init();
    let d = DaemonProc::start(&unique_service("load"), &[]);
    let v = planner_load(&[
        "rate",
        "--service",
        &d.service,
        "--clients",
        "3",
        "--hz",
        "40",
        "--count",
        "8",
        "--actors",
        "4",
        "--samples",
        "20",
        "--budget-ms",
        "200",
        "--json",
    ]);
    check_clean(&v, 24);
    assert_eq!(u(&v, "ok"), 24, "planned, not echoed: {v}");
    assert_eq!(v["mode"], "rate");
    assert_eq!(u(&v, "clients"), 3);
    assert_eq!(v["from_schedule"]["count"].as_u64(), Some(24), "{v}");
}

/// Asking for more than the daemon can answer: 5 000 plans per second of
/// an 8-actor scene (each takes ~2 ms on one engine thread here, well over
/// the 0.2 ms period anywhere), so the schedule falls further behind with
/// every request. The round trip from the send hides that backlog; the
/// latency from the schedule shows it, and is never below the round trip.
#[test]
fn rate_beyond_capacity_shows_in_the_latency_from_the_schedule() {
    init();
    let d = DaemonProc::start(&unique_service("load"), &[]);
    let v = planner_load(&[
        "rate",
        "--service",
        &d.service,
        "--clients",
        "1",
        "--hz",
        "5000",
        "--count",
        "30",
        "--actors",
        "8",
        "--samples",
        "50",
        "--budget-ms",
        "500",
        "--json",
    ]);
    check_clean(&v, 30);
    assert!(u(&v, "late_sends") > 0, "{v}");
    let f = |h: &str, k: &str| v[h][k].as_f64().unwrap_or_else(|| panic!("{h}.{k} in {v}"));
    for k in ["p50_us", "p90_us", "p99_us", "p999_us", "max_us"] {
        assert!(f("from_schedule", k) >= f("rtt", k), "{k}: {v}");
    }
    // The last request was due ~6 ms after the first but sent ≥ 29 plans
    // later: ≥ 20 ms behind at 1 ms per plan.
    assert!(
        f("from_schedule", "max_us") > f("rtt", "max_us") + 10_000.0,
        "{v}"
    );
    assert_eq!(v["from_schedule"]["count"].as_u64(), Some(30), "{v}");
}

#[test]
fn scene_file_ping_pong() {
    init();
    let d = DaemonProc::start(&unique_service("load"), &[]);
    let scene = workspace_root().join("examples/scenes/lane_merge.json");
    let v = planner_load(&[
        "ping-pong",
        "--service",
        &d.service,
        "--scene",
        scene.to_str().unwrap(),
        "--count",
        "5",
        "--warmup",
        "1",
        "--budget-ms",
        "500",
        "--json",
    ]);
    check_clean(&v, 5);
    assert_eq!(u(&v, "ok"), 5, "{v}");
}
