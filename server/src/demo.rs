//! `plannerd demo`: start the daemon on a private service in this process,
//! plan the bundled merge scene through the real Rust client, and report.

use rp_client::PlannerClient;
use rp_proto::{monotonic_ns, Plan, Scene};
use rp_server::config::ServerConfig;
use rp_server::error::ServerError;
use rp_server::service::Daemon;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The built-in merge scene (used when `examples/scenes/lane_merge.json`
/// is not found).
pub const BUILTIN_SCENE: &str = include_str!("demo_scene.json");

/// What the demo measured.
#[derive(Debug, Clone)]
pub struct DemoReport {
    /// Where the scene came from.
    pub scene_source: String,
    /// The private service name used.
    pub service: String,
    /// The plan as received.
    pub plan: Plan,
    /// Client-side round trip of the second (warm) request, loan →
    /// response in hand, ns.
    pub round_trip_ns: u64,
}

/// The merge scene: `path` if given, else the repository's
/// `examples/scenes/lane_merge.json` if present, else the built-in one.
pub fn load_scene(path: Option<&Path>) -> Result<(Scene, String), ServerError> {
    let candidates: Vec<PathBuf> = match path {
        Some(p) => vec![p.to_path_buf()],
        None => vec![
            PathBuf::from("examples/scenes/lane_merge.json"),
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes/lane_merge.json"),
        ],
    };
    for c in &candidates {
        match Scene::read_json_file(c) {
            Ok(s) => return Ok((s, c.display().to_string())),
            Err(rp_proto::SceneFileError::Io(_)) => {}
            Err(e) => {
                return Err(ServerError::Scene {
                    path: c.display().to_string(),
                    problem: e.to_string(),
                })
            }
        }
    }
    if path.is_some() {
        return Err(ServerError::Scene {
            path: candidates[0].display().to_string(),
            problem: "cannot be read".into(),
        });
    }
    let s = Scene::from_json(BUILTIN_SCENE).map_err(|e| ServerError::Scene {
        path: "built-in scene".into(),
        problem: e.to_string(),
    })?;
    Ok((s, "built-in merge scene".to_string()))
}

/// Runs the demo: daemon thread on `rp/demo/<pid>`, one planning request
/// with `budget`, clean shutdown.
pub fn run(
    mut cfg: ServerConfig,
    scene_path: Option<&Path>,
    budget: Duration,
) -> Result<DemoReport, ServerError> {
    let (scene, scene_source) = load_scene(scene_path)?;
    cfg.service = format!("rp/demo/{}", std::process::id());
    let service = cfg.service.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    let daemon = std::thread::spawn(move || match Daemon::new(cfg) {
        Ok(mut d) => {
            let _ = tx.send(Ok(d.stop_handle()));
            d.run()
        }
        Err(e) => {
            let _ = tx.send(Err(()));
            Err(e)
        }
    });
    let Ok(Ok(stop)) = rx.recv() else {
        // The daemon thread ended before serving: its error says why.
        return Err(match daemon.join() {
            Ok(Err(e)) => e,
            _ => ServerError::Runtime("daemon thread ended early".into()),
        });
    };
    let result: Result<DemoReport, ServerError> = (|| {
        let client =
            PlannerClient::connect(&service).map_err(|e| ServerError::ipc("connect", e))?;
        // The first request also opens the daemon's notifier to this client
        // and faults in the shared memory: send it once unmeasured.
        let mut reply = None;
        let mut t0 = 0;
        for _ in 0..2 {
            t0 = monotonic_ns();
            let mut loan = client.loan().map_err(|e| ServerError::ipc("loan", e))?;
            let now = monotonic_ns();
            scene
                .write_snapshot(now, now + budget.as_nanos() as u64, &mut loan)
                .map_err(|e| ServerError::Scene {
                    path: scene_source.clone(),
                    problem: e.to_string(),
                })?;
            reply = Some(
                loan.send()
                    .and_then(|p| p.wait(budget + Duration::from_secs(2)))
                    .map_err(|e| ServerError::ipc("plan request", e))?,
            );
        }
        let reply = reply.ok_or_else(|| ServerError::Runtime("no reply".into()))?;
        let round_trip_ns = monotonic_ns() - t0;
        let plan = reply.to_plan();
        Ok(DemoReport {
            scene_source,
            service: service.clone(),
            plan,
            round_trip_ns,
        })
    })();
    stop.stop();
    let joined = daemon
        .join()
        .map_err(|_| ServerError::Runtime("daemon thread panicked".into()))?;
    let report = result?;
    joined?;
    Ok(report)
}

/// Human-readable report: plan, predicted reactions, stage, latency.
pub fn render(r: &DemoReport) -> String {
    let p = &r.plan;
    let mut s = String::new();
    use std::fmt::Write;
    let _ = writeln!(s, "scene: {}", r.scene_source);
    let _ = writeln!(s, "service: {} (private, removed on exit)", r.service);
    let _ = writeln!(
        s,
        "status: {}  stage: {}  mode: {}  lbp: {} iterations, stop {}  chosen sample {}",
        p.status, p.stage, p.mode, p.lbp.iterations, p.lbp.stop_reason, p.chosen_index
    );
    let _ = writeln!(
        s,
        "cost: total {:.3} (unary {:.3}, goal {:.3}, interaction {:.3}, actor {:.3})",
        p.cost.total, p.cost.unary, p.cost.goal, p.cost.interaction, p.cost.actor
    );
    let _ = writeln!(s, "plan ({} waypoints):", p.waypoints.len());
    let _ = writeln!(s, "    t[s]     x[m]     y[m]  v[m/s]  a[m/s2]");
    let n = p.waypoints.len();
    for (k, w) in p.waypoints.iter().enumerate() {
        if k % 5 == 4 || k + 1 == n {
            let _ = writeln!(
                s,
                "  {:6.2} {:8.2} {:8.2} {:7.2} {:8.2}",
                w.t, w.x, w.y, w.speed, w.accel
            );
        }
    }
    let _ = writeln!(s, "predicted reactions ({} actors):", p.predictions.len());
    for pr in &p.predictions {
        match pr.trajectories.first() {
            Some(t) => {
                let end = t.points.last().copied().unwrap_or([f32::NAN; 2]);
                let _ = writeln!(
                    s,
                    "  actor {}: most likely sample {} (p = {:.2}) ends at ({:.1}, {:.1}); {} alternatives",
                    pr.id,
                    t.sample,
                    t.probability,
                    end[0],
                    end[1],
                    pr.trajectories.len() - 1
                );
            }
            None => {
                let _ = writeln!(s, "  actor {}: no prediction", pr.id);
            }
        }
    }
    let total = p.timings_ns.get("total").copied().unwrap_or(0);
    let _ = writeln!(
        s,
        "round trip (second request, warm): {:.1} us (daemon receive->send {:.1} us, engine {:.1} us)",
        r.round_trip_ns as f64 / 1e3,
        p.daemon_ns[2].saturating_sub(p.daemon_ns[0]) as f64 / 1e3,
        total as f64 / 1e3
    );
    s
}
