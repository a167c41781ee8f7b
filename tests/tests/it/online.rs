//! The online calibration through the daemon: each client's stream state
//! is its own. Two simulators with different actor populations drive
//! closed loops against one daemon at the same time, and each gets the
//! episodes (every plan of them) a fresh daemon gives it alone; a rerun
//! on a fresh daemon is identical (deterministic for the same stream),
//! and differs from the same seeds planned with the calibration off.

use rp_testkit::csv::episodes_without_timing;
use rp_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn online_config(dir: &Path) -> PathBuf {
    let path = dir.join("online.toml");
    std::fs::write(&path, "[params.online]\nenabled = true\n").unwrap();
    path
}

/// `planner-sim eval --ipc SVC --traffic POP` over a few seeds, one worker.
fn sim(service: &str, traffic: &str, out: &Path) -> Child {
    Command::new(target_profile_dir().join("planner-sim"))
        .args(["eval", "--seeds", "0..3", "--variants", "reactive"])
        .args(["--traffic", traffic, "--threads", "1", "--quiet", "--json"])
        .args(["--ipc", service, "--out"])
        .arg(out)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// episodes.csv without the timing column (`planner_ms`).
fn episodes(out: &Path) -> Vec<Vec<String>> {
    episodes_without_timing(&std::fs::read_to_string(out.join("episodes.csv")).unwrap())
}

/// The same seeds planned in-process with the calibration off.
fn sim_without_calibration(traffic: &str, out: &Path) -> Child {
    Command::new(target_profile_dir().join("planner-sim"))
        .args(["eval", "--seeds", "0..3", "--variants", "reactive"])
        .args(["--traffic", traffic, "--threads", "1", "--quiet", "--json"])
        .args(["--no-online", "--out"])
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

fn wait_ok(mut c: Child, what: &str) {
    assert!(c.wait().unwrap().success(), "{what}");
}

#[test]
fn each_clients_calibration_is_its_own() {
    init();
    let dir = std::env::temp_dir().join(format!("rp-online-it-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = online_config(&dir);
    let args = ["--config", config.to_str().unwrap(), "--budget-ms", "60000"];
    let out = |name: &str| dir.join(name);

    // Both populations at once on one daemon.
    let shared = DaemonProc::start(&unique_service("online-shared"), &args);
    let a = sim(&shared.service, "cooperative", &out("a-shared"));
    let b = sim(&shared.service, "idm-mobil", &out("b-shared"));
    wait_ok(a, "cooperative on the shared daemon");
    wait_ok(b, "idm-mobil on the shared daemon");
    // The calibration was on and saw the streams.
    let st = plannerd_status_json(&shared.service);
    assert!(
        st["online_updates"].as_u64().unwrap() > 0,
        "no online update: {st}"
    );
    drop(shared);

    // Each alone on a fresh daemon, and the cooperative one twice.
    for (name, traffic) in [
        ("a-alone", "cooperative"),
        ("b-alone", "idm-mobil"),
        ("a-again", "cooperative"),
    ] {
        let d = DaemonProc::start(&unique_service("online-alone"), &args);
        wait_ok(sim(&d.service, traffic, &out(name)), name);
    }
    let (a_shared, a_alone) = (episodes(&out("a-shared")), episodes(&out("a-alone")));
    assert_eq!(a_shared.len(), 3);
    assert_eq!(a_shared, a_alone, "cooperative: shared daemon vs alone");
    assert_eq!(
        episodes(&out("b-shared")),
        episodes(&out("b-alone")),
        "idm-mobil: shared daemon vs alone"
    );
    assert_eq!(a_alone, episodes(&out("a-again")), "the same stream twice");
    // The calibration acted: without it the same seeds drive otherwise.
    wait_ok(
        sim_without_calibration("cooperative", &out("a-off")),
        "cooperative, calibration off",
    );
    assert_ne!(
        a_alone,
        episodes(&out("a-off")),
        "the calibration changed nothing"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
