//! The latency harness in `--quick` mode writes latency.md with every row
//! and latency.svg with the plotted distributions (real processes: the
//! real plannerd, the raw iceoryx2 and UDS servers). Speed is not asserted.

use std::process::Command;

#[test]
fn quick_run_writes_the_report() {
    let exe = std::path::PathBuf::from(env!("CARGO_BIN_EXE_latency"));
    let plannerd = exe.parent().unwrap().join("plannerd");
    assert!(
        plannerd.exists(),
        "{} not found: run `cargo build --release -p rp-server` (or `cargo test --workspace --release`)",
        plannerd.display()
    );
    let out = std::env::temp_dir().join(format!("rp-latency-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let st = Command::new(&exe)
        .arg("--quick")
        .arg("--out")
        .arg(&out)
        .env("PLANNERD_BIN", &plannerd)
        .env("RAW_IOX_SERVER_BIN", env!("CARGO_BIN_EXE_raw_iox_server"))
        .env("UDS_SERVER_BIN", env!("CARGO_BIN_EXE_uds_server"))
        .env(
            "IOX2_LOG_LEVEL",
            std::env::var("IOX2_LOG_LEVEL").unwrap_or("Error".into()),
        )
        .output()
        .expect("run latency");
    assert!(
        st.status.success(),
        "latency --quick failed:\n{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let md = std::fs::read_to_string(out.join("latency.md")).expect("latency.md");
    let cpus = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let pinnings: &[&str] = if cpus >= 2 {
        &["split", "shared"]
    } else {
        &["shared"]
    };
    let scenes = ["empty", "N8 K50", "N32 K100", "N64 K100"];
    for pin in pinnings {
        for sc in scenes {
            for wait in ["event", "spin"] {
                for path in [
                    "iceoryx2 raw (floor)",
                    "plannerd echo",
                    "UDS + bincode",
                    "plannerd plan",
                ] {
                    let key = format!("| {pin} | {wait} | {sc} | {path} |");
                    let line = md
                        .lines()
                        .find(|l| l.starts_with(&key))
                        .unwrap_or_else(|| panic!("row {key} missing in\n{md}"));
                    // n > 0 and no failed round trips.
                    let n: u64 = line[key.len()..]
                        .split('|')
                        .next()
                        .and_then(|s| s.trim().parse().ok())
                        .unwrap_or(0);
                    assert!(n > 0, "no samples: {line}");
                    assert!(!line.contains("errors"), "failures: {line}");
                }
            }
            for wait in ["event", "spin"] {
                let key = format!("| {pin} | {wait} | {sc} | engine in process |");
                assert!(md.contains(&key), "row {key} missing");
            }
        }
    }
    assert!(md.contains("## Targets"), "targets section");
    assert!(md.contains("| 4 clients × 20 Hz |"), "rate runs");
    let svg = std::fs::read_to_string(out.join("latency.svg")).expect("latency.svg");
    assert!(
        svg.starts_with("<svg") || svg.contains("<svg"),
        "not an svg"
    );
    assert!(svg.matches("<polyline").count() >= 6, "too few curves");
    assert!(svg.contains("plannerd echo"), "legend");
    let _ = std::fs::remove_dir_all(&out);
}
