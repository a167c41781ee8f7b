//! `plannerd explain` replays a simulator step: the scenes that
//! `planner-sim render --scenes` writes, planned by the daemon binary's
//! in-process engine, choose the plan the simulator drove (the next
//! scene's `prev_plan`).

use rp_tests::*;
use std::path::Path;
use std::process::Command;

fn run(cmd: &mut Command) {
    let out = cmd
        .env("IOX2_LOG_LEVEL", "Warn")
        .output()
        .unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn xy(v: &serde_json::Value) -> (f64, f64) {
    (v["x"].as_f64().unwrap(), v["y"].as_f64().unwrap())
}

#[test]
fn explain_chooses_the_plan_the_simulator_drove() {
    let dir = std::env::temp_dir().join(format!("rp-explain-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scenes = dir.join("scenes");
    run(Command::new(target_profile_dir().join("planner-sim"))
        .args(["render", "--set", "map", "--scenario", "map-turn-oncoming"])
        .args(["--seed", "3", "--variant", "reactive", "--threads", "1"])
        .arg("--scenes")
        .arg(&scenes)
        .arg("--out")
        .arg(dir.join("episode.svg")));
    let steps = std::fs::read_dir(&scenes).unwrap().count();
    assert!(steps > 20, "{steps} scenes written");
    let mut checked = 0;
    for k in 0..steps - 1 {
        let next = read_json(&scenes.join(format!("scene-{:03}.json", k + 1)));
        let driven = next["prev_plan"].as_array().expect("prev_plan");
        assert!(!driven.is_empty(), "step {k} drove a plan");
        let dump = dir.join(format!("dump-{k:03}.json"));
        run(Command::new(plannerd_bin())
            .args(["explain", "--threads", "1", "--scene"])
            .arg(scenes.join(format!("scene-{k:03}.json")))
            .arg("--dump")
            .arg(&dump));
        let d = read_json(&dump);
        let chosen = d["chosen"].as_u64().expect("chosen") as usize;
        // The objective's choice, or the rule-planner proposal the
        // validator sent instead (its first T steps).
        let plan = match d["validator"]["sent_proposal"].as_u64() {
            Some(i) => {
                let states = d["safety"]["proposals"][i as usize]["states"]
                    .as_array()
                    .unwrap();
                states[..driven.len().min(states.len())].to_vec()
            }
            None => d["nodes"][0]["samples"][chosen].as_array().unwrap().clone(),
        };
        assert_eq!(plan.len(), driven.len(), "step {k}: horizon");
        for (t, (p, q)) in plan.iter().zip(driven).enumerate() {
            let (px, py) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            let (qx, qy) = xy(q);
            assert!(
                (px - qx).abs() < 1e-3 && (py - qy).abs() < 1e-3,
                "step {k}, waypoint {t}: explain ({px}, {py}) vs simulator ({qx}, {qy})"
            );
        }
        checked += 1;
    }
    assert_eq!(checked, steps - 1);
    let _ = std::fs::remove_dir_all(&dir);
}
