//! The cross-core read benchmark runs and prints one row per scene and
//! operation, and refuses a bad count with exit code 2. Speed is not
//! asserted.

use std::process::Command;

fn xcore_copy() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xcore_copy"))
}

#[test]
fn short_run_prints_every_row() {
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        eprintln!("skipped: xcore_copy needs two cores");
        return;
    }
    let out = xcore_copy().args(["--count", "50"]).output().expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8(out.stdout).expect("utf-8");
    for scene in ["empty", "N8 K50", "N32 K100", "N64 K100"] {
        let rows: Vec<&str> = table
            .lines()
            .filter(|l| l.starts_with(&format!("| {scene} |")))
            .collect();
        assert_eq!(rows.len(), 4, "{scene}:\n{table}");
        for r in rows {
            let cells: Vec<&str> = r.split('|').map(str::trim).collect();
            for c in &cells[3..6] {
                let v: f64 = c.parse().unwrap_or_else(|_| panic!("{r}"));
                assert!(v > 0.0 && v.is_finite(), "{r}");
            }
        }
    }
}

#[test]
fn bad_count_is_refused() {
    for args in [&["--count", "0"][..], &["--count", "x"], &["--frobnicate"]] {
        let out = xcore_copy().args(args).output().expect("run");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("usage"));
    }
}
