//! `planner-load` command line: bad flags and a missing daemon give clear
//! errors naming the problem, never a panic.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_planner-load"))
        .args(args)
        .env("IOX2_LOG_LEVEL", "Error")
        .output()
        .expect("run planner-load");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_flags_name_the_flag() {
    for (args, flag) in [
        (&["rate", "--hz", "-3"][..], "--hz"),
        (&["rate", "--hz", "0"][..], "--hz"),
        (&["rate", "--clients", "0"][..], "--clients"),
        (&["ping-pong", "--actors", "65"][..], "--actors"),
        (&["ping-pong", "--samples", "1"][..], "--samples"),
        (&["ping-pong", "--count", "0"][..], "--count"),
        (&["ping-pong", "--duration", "nan"][..], "--duration"),
        (&["ping-pong", "--budget-ms", "x"][..], "--budget-ms"),
        (
            &["ping-pong", "--scene", "a.json", "--actors", "3"][..],
            "--actors",
        ),
        (&["ping-pong", "--bogus"][..], "--bogus"),
    ] {
        let (code, err) = run(args);
        assert_eq!(code, 2, "{args:?}: exit code; stderr: {err}");
        assert!(
            err.contains(flag),
            "{args:?}: stderr does not name {flag}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn missing_scene_file_and_missing_daemon_are_reported() {
    let (code, err) = run(&["ping-pong", "--scene", "/nonexistent/scene.json"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--scene"), "{err}");
    let service = format!("rp-test/cli-absent/{}", std::process::id());
    let (code, err) = run(&["ping-pong", "--service", &service, "--count", "3"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("no plannerd serves"), "{err}");
}
