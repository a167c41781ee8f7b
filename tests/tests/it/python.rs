//! The Python client: layout mirror and round trip against the daemon.

use crate::common::{assert_same_plan, in_process};
use rp_proto::{PlanResponse, SceneSnapshot};
use rp_tests::*;
use std::path::PathBuf;
use std::process::Command;

fn py_dir() -> PathBuf {
    workspace_root().join("client/python")
}

fn run_py(py: &PathBuf, script: &str, args: &[&str]) -> String {
    let out = Command::new(py)
        .arg(py_dir().join(script))
        .args(args)
        .env("PYTHONPATH", py_dir())
        .env("IOX2_LOG_LEVEL", "Error")
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{script} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn python_mirror_matches_the_rust_layout() {
    let path = std::env::temp_dir().join(format!("rp-wire-layout-{}.json", std::process::id()));
    std::fs::write(&path, rp_tests::layout::layout_json()).unwrap();
    let Some(py) = python() else { return };
    let out = run_py(&py, "tests/test_layout.py", &[path.to_str().unwrap()]);
    assert!(out.contains("layout ok"), "{out}");
}

fn hex_decode(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn from_bytes<T: Copy>(bytes: &[u8], mut into: Box<T>) -> Box<T> {
    assert_eq!(bytes.len(), std::mem::size_of::<T>());
    // SAFETY: T is a plain-number wire type and `bytes` has its exact size.
    unsafe {
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), &mut *into as *mut T as *mut u8, bytes.len());
    }
    into
}

#[test]
fn python_plan_equals_in_process_engine() {
    init();
    let Some(py) = python() else { return };
    let d = DaemonProc::start(&unique_service("python"), &["--budget-ms", "60000"]);
    let scene = workspace_root().join("tests/fixtures/merge.json");
    let out = run_py(
        &py,
        "tests/roundtrip.py",
        &["--service", &d.service, "--scene", scene.to_str().unwrap()],
    );
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(v["status"], "ok");
    let snap = from_bytes(
        &hex_decode(v["request_hex"].as_str().unwrap()),
        SceneSnapshot::new_boxed(),
    );
    let resp = from_bytes(
        &hex_decode(v["response_hex"].as_str().unwrap()),
        PlanResponse::new_boxed(),
    );
    assert_eq!(resp.seq, snap.header.seq);
    let local = in_process(&snap);
    assert_same_plan(&resp, &local);
    // The Python scene writer agrees with Scene::write_snapshot.
    let rust_scene = rp_proto::Scene::from_json(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    let mut mine = SceneSnapshot::new_boxed();
    rust_scene
        .write_snapshot(snap.header.stamp_ns, snap.header.deadline_ns, &mut mine)
        .unwrap();
    mine.header.seq = snap.header.seq;
    mine.header.client_id = snap.header.client_id;
    assert_eq!(mine.header, snap.header);
    assert_eq!(mine.ego, snap.ego);
    assert_eq!(mine.actors(), snap.actors());
    assert_eq!(mine.goal, snap.goal);
    assert_eq!(mine.params, snap.params);
    // Errors are typed in Python as well (rejected, expired, absent).
    let out = run_py(
        &py,
        "tests/errors.py",
        &["--service", &d.service, "--scene", scene.to_str().unwrap()],
    );
    assert!(out.contains("errors ok"), "{out}");
}

/// F4: every iceoryx2 limit the Python client meets is a typed error.
#[test]
fn python_limits_are_typed_errors() {
    init();
    let Some(py) = python() else { return };
    let d = DaemonProc::start(&unique_service("pylimits"), &["--max-clients", "2"]);
    let out = run_py(&py, "tests/limits.py", &["--service", &d.service]);
    assert!(out.contains("limits ok"), "{out}");
}
