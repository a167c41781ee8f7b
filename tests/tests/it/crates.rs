//! Crate boundaries: a client user compiles the client, not the load tool.

use rp_tests::workspace_root;
use std::process::Command;

/// The normal (non-dev, non-build) dependency tree of `package`.
fn tree(package: &str) -> String {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .current_dir(workspace_root())
        .output()
        .expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn rp_client_pulls_neither_clap_nor_hdrhistogram() {
    for package in ["rp-client", "rp-client-c"] {
        let t = tree(package);
        for banned in ["clap ", "hdrhistogram ", "rp-load ", "rp-planner "] {
            assert!(
                !t.lines().any(|l| l.starts_with(banned)),
                "{package} depends on {banned}:\n{t}"
            );
        }
        assert!(t.lines().any(|l| l.starts_with("iceoryx2 ")), "{t}");
    }
    // The daemon's demo uses the client, not the load tool.
    let t = tree("rp-server");
    for banned in ["hdrhistogram ", "rp-load "] {
        assert!(
            !t.lines().any(|l| l.starts_with(banned)),
            "rp-server: {banned}\n{t}"
        );
    }
    // The load tool itself still has them (the check is not vacuous).
    let t = tree("rp-load");
    assert!(t.lines().any(|l| l.starts_with("hdrhistogram ")), "{t}");
}
