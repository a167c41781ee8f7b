//! CLI smoke tests of the `plannerd` binary. Their presence also makes
//! `cargo test --workspace` build `target/<profile>/plannerd`, which the
//! `rp-tests` integration tests start.

use std::process::Command;

fn plannerd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_plannerd"));
    c.env("IOX2_LOG_LEVEL", "Error").env("RUST_LOG", "warn");
    c
}

#[test]
fn help_lists_every_subcommand() {
    let out = plannerd().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in ["serve", "status", "demo", "plan", "explain"] {
        assert!(text.contains(sub), "{sub} missing in:\n{text}");
    }
}

#[test]
fn bad_config_is_a_usage_error() {
    let out = plannerd()
        .args([
            "serve",
            "--queue-depth",
            "0",
            "--service",
            "rp-cli-test/bad",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn plan_prints_json_of_the_plan() {
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/src/demo_scene.json");
    let out = plannerd()
        .args(["plan", "--scene", scene])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "ok");
    assert!(!v["waypoints"].as_array().unwrap().is_empty());
}

#[test]
fn status_without_daemon_exits_3() {
    let out = plannerd()
        .args([
            "status",
            "--service",
            "rp-cli-test/nobody-here",
            "--timeout-ms",
            "10",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
}

#[test]
fn demo_plans_the_merge_scene() {
    let out = plannerd().arg("demo").output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("status: ok"), "{text}");
    assert!(text.contains("stage:"), "{text}");
    assert!(text.contains("round trip"), "{text}");
    assert!(text.contains("predicted reactions"), "{text}");
}
