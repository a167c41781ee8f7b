//! `planner-sim --ipc` against the real daemon gives the same metrics as
//! the in-process engine.

use rp_tests::*;
use std::process::Command;

fn eval(extra: &[&str]) -> serde_json::Value {
    let bin = target_profile_dir().join("planner-sim");
    let out = Command::new(&bin)
        .args([
            "eval",
            "--seeds",
            "0..3",
            "--variants",
            "reactive,nonreactive",
            "--json",
            "--quiet",
        ])
        .args(extra)
        .env("IOX2_LOG_LEVEL", "Warn")
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", bin.display()));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("eval --json prints one JSON object")
}

#[test]
fn ipc_metrics_equal_in_process() {
    init();
    let d = DaemonProc::start(&unique_service("sim-ipc"), &[]);
    let local = eval(&[]);
    let remote = eval(&["--ipc", &d.service]);
    assert_eq!(local["variants"], remote["variants"], "in process vs --ipc");
    assert_eq!(local["scenarios"], 3);
}
