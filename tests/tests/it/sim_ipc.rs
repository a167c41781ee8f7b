//! `planner-sim --ipc` against the real daemon gives the same metrics as
//! the in-process engine.

use rp_tests::*;
use std::process::Command;

fn eval(out_dir: &str, extra: &[&str]) -> serde_json::Value {
    let bin = target_profile_dir().join("planner-sim");
    // CSVs go to a private folder, never into the source tree.
    let dir = std::env::temp_dir().join(format!("rp-sim-ipc-{}-{out_dir}", std::process::id()));
    let out = Command::new(&bin)
        .args([
            "eval",
            "--seeds",
            "0..3",
            "--variants",
            "reactive,nonreactive",
            "--json",
            "--quiet",
            "--out",
        ])
        .arg(&dir)
        .args(extra)
        .env("IOX2_LOG_LEVEL", "Warn")
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", bin.display()));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        dir.join("summary.csv").exists(),
        "eval writes its CSVs to --out"
    );
    let _ = std::fs::remove_dir_all(&dir);
    serde_json::from_slice(&out.stdout).expect("eval --json prints one JSON object")
}

#[test]
fn ipc_metrics_equal_in_process() {
    init();
    let d = DaemonProc::start(&unique_service("sim-ipc"), &[]);
    let local = eval("local", &[]);
    let remote = eval("ipc", &["--ipc", &d.service]);
    assert_eq!(local["variants"], remote["variants"], "in process vs --ipc");
    assert_eq!(local["scenarios"], 3);
    // The map set: v2 scenes (lane links, boundaries, route goal, the
    // previous plan) travel over IPC unchanged.
    let local = eval("local-map", &["--set", "map"]);
    let remote = eval("ipc-map", &["--set", "map", "--ipc", &d.service]);
    assert_eq!(
        local["variants"], remote["variants"],
        "map set: in process vs --ipc"
    );
    assert!(local["variants"]["reactive"]["offroad"].is_number());
}
