//! `planner-train` exits with 2 for a configuration mistake (a flag's
//! value, a missing input, an unreadable weights file), naming the flag or
//! the file, and with 1 for a failure of the work itself.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_planner-train"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn configuration_mistakes_exit_with_2() {
    let dir = std::env::temp_dir().join(format!("rp-train-exit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.to_str().unwrap();
    let missing = dir.join("missing");
    let m = missing.to_str().unwrap();
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let cases: [(&[&str], &str); 6] = [
        (
            &["join", "--input", d, "--out", o, "--min-observed-ms", "0"],
            "--min-observed-ms",
        ),
        (
            &["join", "--input", d, "--out", o, "--dt-ms", "0"],
            "--dt-ms",
        ),
        (&["join", "--input", m, "--out", o], "--input"),
        (&["eval", "--data", m], "--data"),
        (&["eval", "--data", d, "--weights", m], m),
        (
            &["fit", "--data", d, "--out", o, "--loss", "squared"],
            "--loss",
        ),
    ];
    for (args, names) in cases {
        let (code, err) = run(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(names), "{args:?}: {err}");
    }
    // A valid command whose data holds no frame fails the work: 1.
    let (code, err) = run(&["fit", "--data", d, "--out", o]);
    assert_eq!(code, 1, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
