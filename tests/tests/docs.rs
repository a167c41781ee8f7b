//! The documentation's equation-to-code table names functions that exist.

use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every row of docs/design.md's "Where each piece lives" table names a
/// source file and functions; each must be defined (`fn NAME`) in it.
#[test]
fn docs_table_names_real_functions() {
    let design = std::fs::read_to_string(root().join("docs/design.md")).expect("docs/design.md");
    let table = design
        .split("## Where each piece lives")
        .nth(1)
        .expect("the table's section")
        .split("\n## ")
        .next()
        .unwrap();
    let mut checked = 0;
    for row in table.lines().filter(|l| l.starts_with('|')) {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let Some(code) = cells.get(2) else { continue };
        let names: Vec<&str> = code
            .split('`')
            .enumerate()
            .filter(|(i, _)| i % 2 == 1)
            .map(|(_, s)| s)
            .collect();
        let Some((file, fns)) = names.split_first() else {
            continue;
        };
        if !file.ends_with(".rs") {
            continue;
        }
        let src = std::fs::read_to_string(root().join(file))
            .unwrap_or_else(|e| panic!("{file} (row {row:?}): {e}"));
        for f in fns {
            let defined = src.contains(&format!("fn {f}(")) || src.contains(&format!("fn {f}<"));
            assert!(defined, "{file} defines no fn {f} (row {row:?})");
            checked += 1;
        }
    }
    assert!(
        checked >= 20,
        "only {checked} functions checked: table not parsed"
    );
}
