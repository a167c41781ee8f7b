//! Soak: `planner-load rate` (8 clients × 20 Hz) against the real daemon for
//! `RP_SOAK_SECS` seconds (default 120, the CI size; the one-hour run and
//! its numbers are in docs/reliability.md). Nothing lost or mismatched, the
//! daemon's open fds do not grow and its RSS stays flat, and afterwards a
//! generous request still gets the full plan.

use rp_client::PlannerClient;
use rp_tests::*;
use std::process::{Command, Stdio};
use std::time::Duration;

/// (RSS in kB, open fds) of process `pid`.
fn resources(pid: i32) -> (u64, usize) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("proc status");
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .expect("VmRSS");
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .expect("proc fd")
        .count();
    (rss, fds)
}

#[test]
fn soak_rate_8_clients_20_hz() {
    init();
    let secs: u64 = std::env::var("RP_SOAK_SECS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120);
    let d = DaemonProc::start(&unique_service("soak"), &[]);
    let bin = target_profile_dir().join("planner-load");
    assert!(bin.exists(), "{} not built", bin.display());
    let load = Command::new(&bin)
        .args([
            "rate",
            "--service",
            &d.service,
            "--clients",
            "8",
            "--hz",
            "20",
        ])
        .args(["--duration", &secs.to_string(), "--json", "--no-progress"])
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("planner-load");
    // Start after connections and warm-up.
    std::thread::sleep(Duration::from_secs(5.min(secs / 4)));
    let start = resources(d.pid());
    let out = load.wait_with_output().expect("planner-load");
    let end = resources(d.pid());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("JSON");
    let n = |k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"));
    eprintln!(
        "soak {secs} s: sent {} answered {} lost {} mismatched {} expired {} unavailable {} \
         degraded {} errors {}; daemon RSS {} -> {} kB, fds {} -> {}",
        n("sent"),
        n("answered"),
        n("lost"),
        n("mismatched"),
        n("expired"),
        n("unavailable"),
        n("degraded"),
        n("errors"),
        start.0,
        end.0,
        start.1,
        end.1
    );
    assert!(n("sent") >= 8 * 20 * secs * 9 / 10, "{v}");
    assert_eq!(n("answered"), n("sent"), "{v}");
    for k in ["lost", "mismatched", "errors", "rejected"] {
        assert_eq!(n(k), 0, "{k}: {v}");
    }
    assert!(end.1 <= start.1, "daemon fds grew {} -> {}", start.1, end.1);
    assert!(
        end.0 <= start.0 + 8 * 1024,
        "daemon RSS grew {} -> {} kB",
        start.0,
        end.0
    );
    // Never stuck degraded: a generous request gets the full plan.
    let c = PlannerClient::connect(&d.service).unwrap();
    let p = c.plan(&merge_scene(), Duration::from_secs(1)).unwrap();
    assert_eq!(p.stage, 2, "degraded after the soak");
}
