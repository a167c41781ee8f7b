//! SIGHUP reloads the daemon's weights file: a good file changes the plans
//! as the new weights predict, a bad one is refused (counted in the status
//! with its reason) and the weights in use are kept, and a daemon serving
//! the built-in weights takes SIGHUP without harm.

use crate::common::assert_same_plan;
use rp_client::{PendingPlan, PlannerClient};
use rp_planner::{Engine, EngineConfig, Weights};
use rp_proto::{monotonic_ns, status, weights_error, PlanResponse, Scene, SceneSnapshot};
use rp_tests::*;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Deadline of every request: far enough that each is planned in full.
const DEADLINE: Duration = Duration::from_secs(30);

fn scene() -> Scene {
    Scene::read_json_file(&workspace_root().join("examples/scenes/map_merge_edges.json"))
        .expect("example scene")
}

fn write_weights(path: &Path, w: &Weights) {
    std::fs::write(path, serde_json::to_string_pretty(w).unwrap()).unwrap();
}

/// Sends `scene` with [`DEADLINE`]; the request as the daemon sees it
/// (after `send` stamped seq and client id) is rebuilt from the reply.
fn send<'c>(client: &'c PlannerClient, scene: &Scene) -> (PendingPlan<'c>, u64) {
    let mut loan = client.loan().unwrap();
    let now = monotonic_ns();
    scene
        .write_snapshot(now, now + DEADLINE.as_nanos() as u64, &mut loan)
        .unwrap();
    (loan.send().unwrap(), now)
}

/// The daemon's answer to `scene`, checked to equal the in-process engine
/// built with `weights` (the daemon's configuration otherwise: defaults).
fn plan_as(client: &PlannerClient, scene: &Scene, weights: &Weights, what: &str) -> PlanResponse {
    let (pending, now) = send(client, scene);
    let reply = pending.wait_raw(DEADLINE).unwrap();
    check_as(&reply, scene, now, weights, what);
    *reply
}

fn check_as(reply: &PlanResponse, scene: &Scene, stamp: u64, weights: &Weights, what: &str) {
    assert_eq!(reply.status, status::OK, "{what}: status");
    let mut snap = SceneSnapshot::new_boxed();
    scene
        .write_snapshot(stamp, stamp + DEADLINE.as_nanos() as u64, &mut snap)
        .unwrap();
    snap.header.seq = reply.seq;
    snap.header.client_id = reply.client_id;
    let local = in_process_with(weights, &snap);
    assert_same_plan(reply, &local);
}

fn in_process_with(weights: &Weights, snap: &SceneSnapshot) -> Box<PlanResponse> {
    let mut engine = Engine::new(EngineConfig {
        weights: *weights,
        ..EngineConfig::default()
    })
    .unwrap();
    let mut out = PlanResponse::new_boxed();
    engine.plan(snap, &mut out);
    out
}

/// The daemon's status once `done` holds for it (watchdog: [`WATCHDOG`]).
fn status_when(
    d: &DaemonProc,
    what: &str,
    done: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let start = Instant::now();
    loop {
        let v = plannerd_status_json(&d.service);
        if done(&v) {
            return v;
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "{what}: status never showed it: {v}\nlog:\n{}",
            d.log_text()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rp-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn sighup_reloads_the_weights_file_and_a_bad_file_keeps_the_weights_in_use() {
    init();
    let dir = temp_dir("reload");
    let file = dir.join("weights.json");
    let old = Weights::default();
    let mut new = old;
    // The ego's acceleration costs ten times as much: its own energy (the
    // `unary` cost term) and so the plan change.
    new.ego.accel *= 10.0;
    write_weights(&file, &old);
    let scene = scene();
    let d = DaemonProc::start(
        &unique_service("reload"),
        &[
            "--weights",
            file.to_str().unwrap(),
            "--status-period-ms",
            "20",
            "--budget-ms",
            "60000",
        ],
    );
    let client = PlannerClient::connect(&d.service).unwrap();
    let before = plan_as(&client, &scene, &old, "the start-up weights");
    let st = plannerd_status_json(&d.service);
    assert_eq!(st["weights_from_file"], 1, "{st}");
    assert_eq!(st["weights_reloads"], 0, "{st}");
    let start_fingerprint = st["weights_fingerprint"].as_u64().unwrap();

    // A good file: applied, and the plans are the new weights' plans.
    write_weights(&file, &new);
    d.signal(libc::SIGHUP);
    let st = status_when(&d, "first reload", |v| v["weights_reloads"] == 1);
    assert_eq!(
        (
            st["weights_signals"].as_u64(),
            st["weights_rejects"].as_u64()
        ),
        (Some(1), Some(0)),
        "{st}"
    );
    let new_fingerprint = st["weights_fingerprint"].as_u64().unwrap();
    assert_ne!(new_fingerprint, start_fingerprint, "{st}");
    let after = plan_as(&client, &scene, &new, "the reloaded weights");
    assert_ne!(
        before.cost.unary, after.cost.unary,
        "the ego's own energy follows its weights"
    );
    assert_ne!(before.cost.total, after.cost.total);

    // Requests already accepted when SIGHUP comes are all answered (the
    // file is unchanged, so by either engine with the same plan).
    let pendings: Vec<_> = (0..3).map(|_| send(&client, &scene)).collect();
    d.signal(libc::SIGHUP);
    for (i, (p, stamp)) in pendings.into_iter().enumerate() {
        let r = p
            .wait_raw(DEADLINE)
            .unwrap_or_else(|e| panic!("request {i} lost over a reload: {e}\n{}", d.log_text()));
        check_as(&r, &scene, stamp, &new, "in flight over a reload");
    }
    let st = status_when(&d, "second reload", |v| v["weights_reloads"] == 2);
    assert_eq!(st["weights_fingerprint"].as_u64(), Some(new_fingerprint));

    // Bad files: refused with their reason, the new weights stay in use.
    let mut negative = serde_json::to_value(new).unwrap();
    negative["ego"]["accel"] = serde_json::json!(-1.0);
    let cases: [(&str, Option<String>, u8, &str); 4] = [
        (
            "a negative weight",
            Some(negative.to_string()),
            weights_error::INVALID,
            "ego: every weight must be finite and >= 0",
        ),
        (
            "truncated JSON",
            Some("{\"version\": 2, \"ego\": {".into()),
            weights_error::UNPARSABLE,
            "EOF while parsing",
        ),
        (
            "another version",
            Some(serde_json::to_string(&Weights { version: 9, ..new }).unwrap()),
            weights_error::UNPARSABLE,
            "version 9",
        ),
        (
            "a missing file",
            None,
            weights_error::UNREADABLE,
            "No such file",
        ),
    ];
    for (n, (what, text, kind, reason)) in cases.into_iter().enumerate() {
        match text {
            Some(t) => std::fs::write(&file, t).unwrap(),
            None => std::fs::remove_file(&file).unwrap(),
        }
        d.signal(libc::SIGHUP);
        let st = status_when(&d, what, |v| v["weights_rejects"] == n as u64 + 1);
        assert_eq!(st["weights_error_kind"], kind, "{what}: {st}");
        let text = st["weights_error"].as_str().unwrap();
        assert!(text.contains(reason), "{what}: {text:?}");
        assert_eq!(st["weights_reloads"], 2, "{what}: {st}");
        assert_eq!(
            st["weights_fingerprint"].as_u64(),
            Some(new_fingerprint),
            "{what}: {st}"
        );
        plan_as(&client, &scene, &new, what);
        assert!(
            d.log_text()
                .contains(&format!("weights_file {}: ", file.display())),
            "{what}: the warning names the file:\n{}",
            d.log_text()
        );
    }

    // The old file back: applied again.
    write_weights(&file, &old);
    d.signal(libc::SIGHUP);
    let st = status_when(&d, "reload after rejections", |v| v["weights_reloads"] == 3);
    assert_eq!(st["weights_fingerprint"].as_u64(), Some(start_fingerprint));
    assert_eq!(st["weights_rejects"], 4, "{st}");
    let again = plan_as(&client, &scene, &old, "the start-up weights again");
    assert_eq!(again.cost, before.cost);
    drop(client);
    drop(d);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sighup_without_a_weights_file_is_counted_and_harmless() {
    init();
    let mut d = DaemonProc::start(
        &unique_service("reload-builtin"),
        &["--status-period-ms", "20", "--budget-ms", "60000"],
    );
    let client = PlannerClient::connect(&d.service).unwrap();
    let builtin = Weights::default();
    let scene = scene();
    plan_as(&client, &scene, &builtin, "before SIGHUP");
    let fingerprint = plannerd_status_json(&d.service)["weights_fingerprint"].as_u64();
    // One while a request waits for its answer (the daemon planning it or
    // asleep on its listener), one while it is idle.
    let (pending, stamp) = send(&client, &busy_scene(24));
    d.signal(libc::SIGHUP);
    let r = pending
        .wait_raw(DEADLINE)
        .unwrap_or_else(|e| panic!("answer lost to SIGHUP: {e}\n{}", d.log_text()));
    check_as(&r, &busy_scene(24), stamp, &builtin, "planned over SIGHUP");
    drop(r);
    status_when(&d, "first SIGHUP", |v| v["weights_signals"] == 1);
    d.signal(libc::SIGHUP);
    let st = status_when(&d, "second SIGHUP", |v| v["weights_signals"] == 2);
    assert_eq!(st["weights_from_file"], 0, "{st}");
    assert_eq!(
        (
            st["weights_reloads"].as_u64(),
            st["weights_rejects"].as_u64()
        ),
        (Some(0), Some(0)),
        "{st}"
    );
    assert_eq!(st["weights_error"], "", "{st}");
    assert_eq!(st["weights_fingerprint"].as_u64(), fingerprint);
    assert!(d.running(), "SIGHUP ended the daemon:\n{}", d.log_text());
    plan_as(&client, &scene, &builtin, "after SIGHUP");
    assert!(
        d.log_text().contains("nothing to reload"),
        "SIGHUP is logged:\n{}",
        d.log_text()
    );
}
