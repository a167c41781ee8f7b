//! The command line as a pipeline stage: a reader that closes early
//! (`planner-sim list | head -1`) ends the process by SIGPIPE, not by a
//! panic in `println!`.

use rp_testkit::csv::episodes_without_timing;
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

/// The λ_c `eval` reports for the in-process engine: the built-in weights'
/// 12 by default, and the one a `--params` file sets over it.
#[test]
fn a_params_file_lambda_c_wins_over_the_weights() {
    let run = |params: Option<&str>| {
        let dir = std::env::temp_dir().join(format!(
            "rp-sim-cli-params-{}-{}",
            std::process::id(),
            params.is_some()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_planner-sim"));
        cmd.args([
            "eval",
            "--set",
            "map",
            "--seeds",
            "0..1",
            "--variants",
            "reactive",
        ])
        .args(["--samples", "8", "--threads", "1", "--quiet", "--out"])
        .arg(dir.join("out"));
        if let Some(text) = params {
            let p = dir.join("params.json");
            std::fs::write(&p, text).unwrap();
            cmd.arg("--params").arg(p);
        }
        let out = cmd.output().expect("planner-sim");
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    assert!(run(None).contains("λ_c = 12)"));
    assert!(run(Some(r#"{"objective": {"lambda_c": 3.5}}"#)).contains("λ_c = 3.5)"));
    // A file that sets other keys leaves the weights' λ_c.
    assert!(run(Some(r#"{"objective": {"yield_doubt": 0.1}}"#)).contains("λ_c = 12)"));
}

/// `--no-online` turns the calibration off whatever `--params` says: the
/// episodes equal those of the default engine; `--online` with it is a
/// usage error.
#[test]
fn no_online_turns_the_calibration_off() {
    let dir = std::env::temp_dir().join(format!("rp-sim-cli-online-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let params = dir.join("on.json");
    std::fs::write(&params, r#"{"online": {"enabled": true}}"#).unwrap();
    let run = |name: &str, extra: &[&std::ffi::OsStr]| {
        let out = Command::new(env!("CARGO_BIN_EXE_planner-sim"))
            .args(["eval", "--seeds", "0..3", "--variants", "reactive"])
            .args(["--traffic", "mixed", "--threads", "1", "--quiet", "--out"])
            .arg(dir.join(name))
            .args(extra)
            .output()
            .expect("planner-sim");
        let episodes = std::fs::read_to_string(dir.join(name).join("episodes.csv")).ok();
        (
            out.status.code(),
            episodes.map(|t| episodes_without_timing(&t)),
        )
    };
    let (code, default) = run("default", &[]);
    assert_eq!(code, Some(0));
    let (code, off) = run(
        "off",
        &[
            "--params".as_ref(),
            params.as_os_str(),
            "--no-online".as_ref(),
        ],
    );
    assert_eq!(code, Some(0));
    assert_eq!(off, default);
    // The file alone turns it on, which changes these episodes.
    let (code, on) = run("on", &["--params".as_ref(), params.as_os_str()]);
    assert_eq!(code, Some(0));
    assert_ne!(on, default);
    let (code, _) = run("both", &["--online".as_ref(), "--no-online".as_ref()]);
    assert_eq!(code, Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A mistake in the command line or in a file it names exits with code 2
/// and a message naming the flag and the value; nothing is run.
#[test]
fn configuration_errors_exit_2_naming_the_flag() {
    let dir = std::env::temp_dir().join(format!("rp-sim-cli-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad_params = dir.join("bad.json");
    std::fs::write(&bad_params, r#"{"model": {"num_samples": "many"}}"#).unwrap();
    let missing = dir.join("missing");
    let missing = missing.to_str().unwrap();
    let cases: [(&[&str], &str); 7] = [
        (&["eval", "--templates", missing], "--templates"),
        (&["eval", "--set", "mars"], "--set mars"),
        (&["eval", "--seeds", "5..2"], "--seeds 5..2"),
        (&["eval", "--seeds", "a..9"], "--seeds a..9"),
        (&["eval", "--variants", "reactive,fast"], "--variants"),
        (
            &["eval", "--params", bad_params.to_str().unwrap()],
            "--params",
        ),
        (
            &["dump", "--scenario", "no-such-road"],
            "no template no-such-road",
        ),
    ];
    for (args, names) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_planner-sim"))
            .args(args)
            .args(
                ["--out", dir.join("out").to_str().unwrap()]
                    .iter()
                    .filter(|_| args[0] == "eval"),
            )
            .env_remove("RUST_BACKTRACE")
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(names), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    assert!(
        !dir.join("out").exists(),
        "a failed configuration wrote results"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
