//! docs/guide/your-traffic.md runs as written: every command of its bash
//! blocks, in order, on a small case (a few seeds, one epoch), with the
//! real daemon, simulator and trainer. The weights it fits on the
//! population's daemon recordings (a simulator clock that is not real
//! time) predict that population's held-out streams better than the
//! built-in weights.

use rp_proto::record::{recording_files, RecordReader};
use rp_tests::*;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};

const TUTORIAL: &str = "docs/guide/your-traffic.md";

/// The page's bash blocks as one script (the build line left out: the
/// test runs on the binaries `cargo test` built).
fn tutorial_script(root: &Path) -> String {
    let text = std::fs::read_to_string(root.join(TUTORIAL)).unwrap();
    let mut script = String::from("set -euo pipefail\n");
    let mut blocks = 0;
    let mut inside = false;
    for line in text.lines() {
        if !inside && line.trim_start() == "```bash" {
            inside = true;
            blocks += 1;
        } else if inside && line.trim_start() == "```" {
            inside = false;
        } else if inside && !line.trim_start().starts_with("cargo build") {
            script.push_str(line);
            script.push('\n');
        }
    }
    assert!(blocks >= 5, "{TUTORIAL}: {blocks} bash blocks");
    script
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_tutorial_fits_weights_that_predict_its_population_better() {
    init();
    let root = workspace_root();
    let work = std::env::temp_dir().join(format!("rp-tutorial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    let bin = target_profile_dir();
    let child = Command::new("bash")
        .arg("-c")
        .arg(tutorial_script(&root))
        .current_dir(&root)
        .env("S", bin.join("planner-sim"))
        .env("T", bin.join("planner-train"))
        .env("D", plannerd_bin())
        .env("WORK", &work)
        .env("SVC", unique_service("tutorial"))
        .env("TRAIN_SEEDS", "1000..1006")
        .env("HELDOUT_SEEDS", "2000..2003")
        .env("FRESH_SEEDS", "3000..3002")
        .env("EPOCHS", "1")
        .env("EVERY", "2")
        .env("IOX2_LOG_LEVEL", "Error")
        .stdin(Stdio::null())
        // A process group of its own: a daemon the script leaves behind
        // when it fails is killed with it.
        .process_group(0)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let group = child.id() as i32;
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // SAFETY: kill(2) of the script's own process group (its pid); a
    // group with no process left is ESRCH, which is fine.
    unsafe {
        libc::kill(-group, libc::SIGKILL);
    }
    assert!(
        out.status.success(),
        "{TUTORIAL} failed: {:?}\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        out.status
    );
    // The simulator ran faster than real time: the streams' monotonic
    // stamps span much less time than their scenes' own clock.
    let files = recording_files(&work.join("stream/train")).unwrap();
    assert!(!files.is_empty());
    let frames = RecordReader::open(&files[0]).unwrap().read_all().unwrap();
    let (a, b) = (&frames[0], frames.last().unwrap());
    let wall = (b.stamp_ns - a.stamp_ns) as f64;
    let scene = (b.scene.scene_time_ns - a.scene.scene_time_ns) as f64;
    assert!(
        scene > 0.0 && (wall / scene - 1.0).abs() > 0.25,
        "{wall} ns of stamps for {scene} ns of scene time"
    );
    // Joined, with the frames before each episode's end kept.
    let joined = recording_files(&work.join("joined/train")).unwrap();
    let mut partial = 0;
    for f in &joined {
        let frames = RecordReader::open(f).unwrap().read_all().unwrap();
        partial += frames.iter().filter(|f| f.after_end > 0).count();
    }
    assert!(partial > 0);
    let builtin = read_json(&work.join("eval-builtin.json"));
    let own = read_json(&work.join("eval-own.json"));
    let nll = |v: &serde_json::Value| v["nll_conditional"].as_f64().unwrap();
    assert!(
        nll(&own) < nll(&builtin),
        "held-out nll_conditional: own {} vs built-in {}",
        nll(&own),
        nll(&builtin)
    );
    assert!(stdout.contains("nll_conditional"), "{stdout}");
    // The daemon swapped the weights on SIGHUP and both closed loops ran.
    assert!(stderr.contains("weights reloaded"), "{stderr}");
    for run in ["closed-builtin", "closed-own"] {
        assert!(work.join(run).join("summary.csv").exists(), "{run}");
    }
    let _ = std::fs::remove_dir_all(&work);
}
