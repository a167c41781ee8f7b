//! Comparing the simulator's `episodes.csv` between runs.

/// The rows of an `episodes.csv` text without its wall-clock column
/// (`planner_ms`), the only one that differs between two identical runs.
pub fn episodes_without_timing(csv: &str) -> Vec<Vec<String>> {
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let timing = head.iter().position(|c| *c == "planner_ms");
    lines
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| Some(*i) != timing)
                .map(|(_, c)| c.to_string())
                .collect()
        })
        .collect()
}
