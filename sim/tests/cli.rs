//! The command line as a pipeline stage: a reader that closes early
//! (`planner-sim list | head -1`) ends the process by SIGPIPE, not by a
//! panic in `println!`.

use std::process::{Command, Stdio};

#[test]
fn a_closed_stdout_is_no_panic() {
    let svg = std::env::temp_dir().join(format!("rp-sim-cli-{}.svg", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_planner-sim"))
        .args(["render", "--set", "map", "--scenario", "map-turn-oncoming"])
        .args(["--seed", "3", "--variant", "reactive", "--threads", "1"])
        .arg("--out")
        .arg(&svg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("planner-sim");
    drop(child.stdout.take()); // the reader is gone before the first line
    let out = child.wait_with_output().unwrap();
    let _ = std::fs::remove_file(&svg);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
}
