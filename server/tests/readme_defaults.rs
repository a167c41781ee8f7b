//! server/README.md's configuration table against `ServerConfig::default()`
//! and the range constants: every key of the configuration is in the table,
//! every row is a key, and each default cell says the default.

use rp_server::config::{self, ServerConfig};
use std::collections::BTreeMap;

/// `key → (default, range)` cells of the README's configuration table.
fn readme_table() -> BTreeMap<String, (String, String)> {
    let text = include_str!("../README.md");
    let mut rows = BTreeMap::new();
    let mut in_table = false;
    for line in text.lines() {
        if line.starts_with("| key | unit | default | range | meaning |") {
            in_table = true;
            continue;
        }
        if !in_table || line.starts_with("|---") {
            continue;
        }
        if !line.starts_with('|') {
            break;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // ["", key, unit, default, range, meaning, ""]
        assert!(cells.len() >= 6, "row {line:?}");
        let key = cells[1].trim_matches('`').to_string();
        rows.insert(key, (cells[3].to_string(), cells[4].to_string()));
    }
    assert!(
        !rows.is_empty(),
        "no configuration table in server/README.md"
    );
    rows
}

/// A README number: digits with thin spaces / spaces as thousands marks.
fn number(cell: &str) -> f64 {
    cell.replace([' ', '\u{202f}', '\u{2009}'], "")
        .parse()
        .unwrap_or_else(|_| panic!("{cell:?} is not a number"))
}

#[test]
fn readme_defaults_are_server_config_default() {
    let rows = readme_table();
    let d = ServerConfig::default();
    let defaults = toml::Table::try_from(&d).unwrap();
    // Every key of the configuration (None-valued ones included) has a row.
    let mut keys: Vec<String> = defaults.keys().cloned().collect();
    if d.weights_file.is_none() {
        keys.push("weights_file".into());
    }
    if d.record_dir.is_none() {
        keys.push("record_dir".into());
    }
    for k in &keys {
        let row = if k == "params" {
            "[params]"
        } else {
            k.as_str()
        };
        assert!(
            rows.contains_key(row),
            "server/README.md has no row for {row}"
        );
    }
    for (key, (default, _)) in &rows {
        let k = if key == "[params]" { "params" } else { key };
        assert!(
            keys.iter().any(|x| x == k),
            "README row {key} is no ServerConfig key"
        );
        match k {
            "threads" => {
                assert_eq!(
                    default,
                    &format!("available cores, at most {}", config::DEFAULT_THREADS_CAP)
                );
                assert_eq!(
                    d.threads,
                    config::available_cores().min(config::DEFAULT_THREADS_CAP)
                );
            }
            "weights_file" => {
                assert_eq!(d.weights_file, None);
                assert_eq!(default, "built-in");
            }
            "record_dir" => {
                assert_eq!(d.record_dir, None);
                assert_eq!(default, "off");
            }
            "params" => {
                assert_eq!(d.params, rp_planner::ModelParams::default());
                assert_eq!(default, "engine defaults");
            }
            _ => match &defaults[k] {
                toml::Value::String(s) => assert_eq!(default, &format!("`{s}`"), "{k}"),
                toml::Value::Boolean(b) => assert_eq!(default, &b.to_string(), "{k}"),
                toml::Value::Integer(i) => assert_eq!(number(default), *i as f64, "{k}"),
                toml::Value::Float(f) => assert_eq!(number(default), *f, "{k}"),
                v => panic!("{k}: unexpected default {v}"),
            },
        }
    }
}

#[test]
fn readme_ranges_are_the_checked_ones() {
    let rows = readme_table();
    let range = |k: &str| rows[k].1.replace([' ', '\u{202f}'], "");
    let n = |v: u64| v.to_string();
    assert_eq!(
        range("queue_depth"),
        format!("1..={}", n(config::MAX_QUEUE_DEPTH as u64))
    );
    assert_eq!(
        range("max_clients"),
        format!("1..={}", n(config::MAX_CLIENTS as u64))
    );
    assert!(range("max_requests_per_client").starts_with(&format!(
        "1..={};clients×requests≤{}",
        config::MAX_REQUESTS_PER_CLIENT,
        config::MAX_IN_FLIGHT
    )));
    assert_eq!(
        range("budget_ms"),
        format!("(0,{}]", config::MAX_BUDGET_MS as u64)
    );
    assert_eq!(
        range("status_period_ms"),
        format!(
            "{}..={}",
            config::MIN_STATUS_PERIOD_MS,
            config::MAX_STATUS_PERIOD_MS
        )
    );
    assert_eq!(
        range("summary_secs"),
        format!("0..={}", config::MAX_SUMMARY_SECS)
    );
    assert_eq!(
        range("shutdown_grace_ms"),
        format!("0..={}", config::MAX_SHUTDOWN_GRACE_MS)
    );
    assert_eq!(
        range("margin_us"),
        format!("0..=min({},budget/2)", config::MAX_MARGIN_US)
    );
}
