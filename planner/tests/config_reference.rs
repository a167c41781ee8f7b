//! docs/guide/configuration.md documents every model parameter: the key
//! column of its parameter table names each field of `ModelParams` by its
//! dotted path (`model.gamma`), and the `rule`, `safety` and `online`
//! groups by a `group.*` row.

use std::collections::BTreeSet;

/// Dotted key paths of a JSON object (nested objects flattened).
fn key_paths(v: &serde_json::Value, prefix: &str, out: &mut BTreeSet<String>) {
    if let serde_json::Value::Object(m) = v {
        for (k, x) in m {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            if x.is_object() {
                key_paths(x, &path, out);
            } else {
                out.insert(path);
            }
        }
    }
}

#[test]
fn the_configuration_guide_names_every_model_parameter() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/guide/configuration.md"
    ))
    .unwrap();
    let table = text
        .split("| key | unit | default | meaning |")
        .nth(1)
        .expect("the parameter table");
    let mut documented = BTreeSet::new();
    for line in table.lines().skip(2) {
        let Some(cell) = line.strip_prefix("| ").and_then(|l| l.split(" | ").next()) else {
            break;
        };
        for key in cell.split(", ") {
            documented.insert(key.trim_matches('`').to_string());
        }
    }
    let params = serde_json::to_value(rp_planner::ModelParams::default()).unwrap();
    let mut fields = BTreeSet::new();
    key_paths(&params, "", &mut fields);
    let grouped = ["rule", "safety", "online"];
    for f in &fields {
        let group = f.split('.').next().unwrap();
        let covered = if grouped.contains(&group) {
            documented.contains(&format!("{group}.*"))
        } else {
            documented.contains(f)
        };
        assert!(covered, "docs/guide/configuration.md has no row for `{f}`");
    }
    for d in &documented {
        let known = match d.strip_suffix(".*") {
            Some(g) => grouped.contains(&g),
            None => fields.contains(d),
        };
        assert!(
            known,
            "docs/guide/configuration.md documents `{d}`, which ModelParams does not have"
        );
    }
}
