//! The latency report: one markdown table (ratios to the raw iceoryx2
//! floor in a column), the latency targets evaluated from the
//! rows, and an SVG plot of the latency distributions.

use rp_load::{LatencyHist, RunStats};
use std::fmt::Write;
use std::path::Path;

/// Which transport / code path a row measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathKind {
    /// Raw iceoryx2 request-response, no daemon logic (the floor).
    RawIox,
    /// `plannerd` answering `flags::ECHO` (copy + validate, no planning).
    DaemonEcho,
    /// Unix domain socket with serde + bincode framing.
    Uds,
    /// `plannerd` planning the scene (end to end).
    DaemonPlan,
    /// `rp_planner::Engine` called in process (no IPC).
    Engine,
}

impl PathKind {
    /// Label in the table.
    pub fn label(self) -> &'static str {
        match self {
            PathKind::RawIox => "iceoryx2 raw (floor)",
            PathKind::DaemonEcho => "plannerd echo",
            PathKind::Uds => "UDS + bincode",
            PathKind::DaemonPlan => "plannerd plan",
            PathKind::Engine => "engine in process",
        }
    }
}

/// One measured configuration.
#[derive(Debug, Clone)]
pub struct Row {
    /// `split` (server on core 0, client on core 1) or `shared` (both on 0,1).
    pub pinning: &'static str,
    /// `event`, `spin`, or `-` (engine rows).
    pub wait: &'static str,
    /// Scene label (`empty`, `N8 K50`, ...).
    pub scene: String,
    /// What was measured.
    pub path: PathKind,
    /// Round trips (or plan times for the engine), ns.
    pub hist: LatencyHist,
    /// Failed round trips (not in the histogram).
    pub errors: u64,
    /// Request bytes on the wire (shared-memory payload or UDS frame).
    pub req_bytes: usize,
    /// Response bytes on the wire.
    pub resp_bytes: usize,
}

/// A rate-mode measurement (clients × Hz through the real daemon).
#[derive(Debug, Clone)]
pub struct RateRow {
    /// Description (`1 client × 20 Hz`, ...).
    pub label: String,
    /// Clients.
    pub clients: usize,
    /// Counters and histograms.
    pub stats: RunStats,
}

/// Everything the report is made of.
#[derive(Debug, Clone, Default)]
pub struct Measurements {
    /// Machine / run description lines (markdown).
    pub preamble: Vec<String>,
    /// The latency rows.
    pub rows: Vec<Row>,
    /// Rate runs.
    pub rate: Vec<RateRow>,
    /// Scene label used for the rate runs.
    pub rate_scene: String,
}

/// A labelled line of (x, y) points.
type Curve = (String, Vec<(f64, f64)>);

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

fn p(h: &LatencyHist, q: f64) -> u64 {
    h.quantile_ns(q)
}

impl Measurements {
    /// The row of `path` for the same pinning / wait / scene, if it has
    /// samples.
    pub fn find(&self, pinning: &str, wait: &str, scene: &str, path: PathKind) -> Option<&Row> {
        self.rows.iter().find(|r| {
            r.pinning == pinning
                && r.wait == wait
                && r.scene == scene
                && r.path == path
                && !r.hist.is_empty()
        })
    }

    fn floor(&self, r: &Row) -> Option<&Row> {
        self.find(r.pinning, r.wait, &r.scene, PathKind::RawIox)
    }

    /// The markdown report (table, targets, rate runs).
    pub fn markdown(&self) -> String {
        let mut o = String::new();
        let _ = writeln!(o, "# IPC and end-to-end latency\n");
        for l in &self.preamble {
            let _ = writeln!(o, "{l}");
        }
        let _ = writeln!(o);
        let _ = writeln!(
            o,
            "| pinning | wait | scene | path | n | req/resp B | p50 µs | p90 µs | p99 µs | p99.9 µs | max µs | ×floor p50 / p99 | note |"
        );
        let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for r in &self.rows {
            let h = &r.hist;
            let ratio = match self.floor(r) {
                _ if r.path == PathKind::Engine => "–".to_string(),
                Some(f) if r.path != PathKind::RawIox && !f.hist.is_empty() => format!(
                    "{:.2} / {:.2}",
                    p(h, 0.5) as f64 / p(&f.hist, 0.5).max(1) as f64,
                    p(h, 0.99) as f64 / p(&f.hist, 0.99).max(1) as f64
                ),
                Some(_) => "1 / 1".to_string(),
                None => "–".to_string(),
            };
            let mut note = String::new();
            if r.path == PathKind::DaemonPlan {
                if let Some(e) = self.find(r.pinning, r.wait, &r.scene, PathKind::Engine) {
                    let _ = write!(
                        note,
                        "p99 − engine p99 = {:.0} µs",
                        us(p(h, 0.99)) - us(p(&e.hist, 0.99))
                    );
                }
            }
            if r.errors > 0 {
                let _ = write!(note, " {} errors", r.errors);
            }
            let _ = writeln!(
                o,
                "| {} | {} | {} | {} | {} | {}/{} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} |",
                r.pinning,
                r.wait,
                r.scene,
                r.path.label(),
                h.len(),
                r.req_bytes,
                r.resp_bytes,
                us(p(h, 0.5)),
                us(p(h, 0.9)),
                us(p(h, 0.99)),
                us(p(h, 0.999)),
                us(h.max_ns()),
                ratio,
                note.trim()
            );
        }
        let _ = writeln!(o, "\n## Targets\n");
        let _ = writeln!(o, "| target | measured | met |");
        let _ = writeln!(o, "|---|---|---|");
        for (t, m, ok) in self.targets() {
            let _ = writeln!(
                o,
                "| {t} | {m} | {} |",
                match ok {
                    Some(true) => "yes",
                    Some(false) => "**no**",
                    None => "n/a",
                }
            );
        }
        if !self.rate.is_empty() {
            let _ = writeln!(
                o,
                "\n## Rate runs (scene {}, through plannerd)\n",
                self.rate_scene
            );
            let _ = writeln!(o, "Round trip from the send; the last column times each answer from the request's scheduled send time (open loop, so a backlog shows).\n");
            let _ = writeln!(o, "| run | sent | answered | lost | mismatched | expired | degraded | late sends | p50 µs | p99 µs | max µs | from schedule p99 µs |");
            let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|---|---|---|");
            for r in &self.rate {
                let s = &r.stats;
                let _ = writeln!(
                    o,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
                    r.label,
                    s.sent,
                    s.answered,
                    s.lost,
                    s.mismatched,
                    s.expired,
                    s.degraded,
                    s.late_sends,
                    us(p(&s.rtt, 0.5)),
                    us(p(&s.rtt, 0.99)),
                    us(s.rtt.max_ns()),
                    us(p(&s.from_schedule, 0.99))
                );
            }
        }
        o
    }

    /// The latency targets: (target, measured, met?). `None` = not measured.
    pub fn targets(&self) -> Vec<(String, String, Option<bool>)> {
        let mut out = Vec::new();
        let scenes: Vec<String> = {
            let mut v: Vec<String> = Vec::new();
            for r in &self.rows {
                if !v.contains(&r.scene) {
                    v.push(r.scene.clone());
                }
            }
            v
        };
        for pin in ["split", "shared"] {
            // Spin echo p99 within 2× the floor, worst scene.
            let mut worst: Option<(f64, String)> = None;
            let mut worst_event: Option<(f64, String)> = None;
            for sc in &scenes {
                if let (Some(e), Some(f)) = (
                    self.find(pin, "spin", sc, PathKind::DaemonEcho),
                    self.find(pin, "spin", sc, PathKind::RawIox),
                ) {
                    let x = p(&e.hist, 0.99) as f64 / p(&f.hist, 0.99).max(1) as f64;
                    if worst.as_ref().is_none_or(|w| x > w.0) {
                        worst = Some((x, sc.clone()));
                    }
                }
                if let Some(e) = self.find(pin, "event", sc, PathKind::DaemonEcho) {
                    let x = us(p(&e.hist, 0.99));
                    if worst_event.as_ref().is_none_or(|w| x > w.0) {
                        worst_event = Some((x, sc.clone()));
                    }
                }
            }
            if let Some((x, sc)) = worst {
                out.push((
                    format!("{pin}: spin echo p99 ≤ 2× raw iceoryx2 p99"),
                    format!("{x:.2}× (worst scene: {sc})"),
                    Some(x <= 2.0),
                ));
            }
            if let Some((x, sc)) = worst_event {
                out.push((
                    format!("{pin}: event echo p99 ≤ 50 µs"),
                    format!("{x:.1} µs (worst scene: {sc})"),
                    Some(x <= 50.0),
                ));
            }
            for wait in ["spin", "event"] {
                let mut least: Option<(f64, String)> = None;
                for sc in &scenes {
                    if let (Some(u), Some(e)) = (
                        self.find(pin, wait, sc, PathKind::Uds),
                        self.find(pin, wait, sc, PathKind::DaemonEcho),
                    ) {
                        let x = p(&u.hist, 0.5) as f64 / p(&e.hist, 0.5).max(1) as f64;
                        if least.as_ref().is_none_or(|w| x < w.0) {
                            least = Some((x, sc.clone()));
                        }
                    }
                }
                if let Some((x, sc)) = least {
                    out.push((
                        format!("{pin}: UDS+bincode p50 ≥ 5× plannerd echo p50 ({wait})"),
                        format!("{x:.1}× (smallest: {sc})"),
                        if wait == "spin" { Some(x >= 5.0) } else { None },
                    ));
                }
            }
            for wait in ["event", "spin"] {
                if let (Some(d), Some(e)) = (
                    self.find(pin, wait, "N32 K100", PathKind::DaemonPlan),
                    self.find(pin, wait, "N32 K100", PathKind::Engine),
                ) {
                    let dp = us(p(&d.hist, 0.99));
                    let ep = us(p(&e.hist, 0.99));
                    let limit = 1.2 * ep + 50.0;
                    out.push((
                        format!("{pin}/{wait}: N32 K100 plan p99 ≤ 1.2× engine p99 + 50 µs"),
                        format!(
                            "{dp:.0} µs vs limit {limit:.0} µs (engine p99 {ep:.0} µs; n = {} / {})",
                            d.hist.len(),
                            e.hist.len()
                        ),
                        Some(dp <= limit),
                    ));
                }
            }
        }
        let single = self.rate.iter().find(|r| r.clients == 1);
        let multi = self.rate.iter().find(|r| r.clients > 1);
        if let (Some(s), Some(m)) = (single, multi) {
            let clean = m.stats.lost == 0 && m.stats.mismatched == 0 && m.stats.expired == 0;
            let x = p(&m.stats.rtt, 0.99) as f64 / p(&s.stats.rtt, 0.99).max(1) as f64;
            out.push((
                format!("{}: zero lost / mismatched / expired", m.label),
                format!(
                    "lost {}, mismatched {}, expired {}",
                    m.stats.lost, m.stats.mismatched, m.stats.expired
                ),
                Some(clean),
            ));
            out.push((
                format!("{}: p99 ≤ 1.5× single-client p99", m.label),
                format!(
                    "{:.2}× ({:.0} µs vs {:.0} µs)",
                    x,
                    us(p(&m.stats.rtt, 0.99)),
                    us(p(&s.stats.rtt, 0.99))
                ),
                Some(x <= 1.5),
            ));
        }
        out
    }

    /// Writes the SVG plot of the latency distributions: left, the IPC
    /// paths (floor, daemon echo, UDS) for `ipc_scene`; right, end-to-end
    /// plans against the in-process engine for `plan_scenes`; both for the
    /// split pinning.
    pub fn write_svg(
        &self,
        path: &Path,
        ipc_scene: &str,
        plan_scenes: &[&str],
    ) -> Result<(), String> {
        use plotters::prelude::*;
        let err = |e: &dyn std::fmt::Display| format!("svg: {e}");
        let root = SVGBackend::new(path, (1280, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let (left, right) = root.split_horizontally(640);
        let mut panels: Vec<(String, Vec<Curve>)> = Vec::new();
        let curve = |r: &Row| -> Vec<(f64, f64)> {
            r.hist
                .quantile_curve()
                .into_iter()
                .map(|(q, v)| (-(1.0 - q).log10(), v.max(0.1)))
                .collect()
        };
        let mut ipc = Vec::new();
        for path in [PathKind::RawIox, PathKind::DaemonEcho, PathKind::Uds] {
            for wait in ["spin", "event"] {
                if let Some(r) = self.find("split", wait, ipc_scene, path) {
                    ipc.push((format!("{} ({wait})", path.label()), curve(r)));
                }
            }
        }
        panels.push((format!("IPC round trip, {ipc_scene}, split cores"), ipc));
        let mut plan = Vec::new();
        for sc in plan_scenes {
            for wait in ["spin", "event"] {
                if let Some(r) = self.find("split", wait, sc, PathKind::DaemonPlan) {
                    plan.push((format!("plannerd plan {sc} ({wait})"), curve(r)));
                }
            }
            // The engine samples taken alternately with the event plans.
            if let Some(r) = self.find("split", "event", sc, PathKind::Engine) {
                plan.push((format!("engine in process {sc}"), curve(r)));
            }
        }
        panels.push(("End to end vs in-process engine, split cores".into(), plan));
        for (area, (title, series)) in [left, right].into_iter().zip(panels) {
            let (mut lo, mut hi) = (f64::MAX, 0.0f64);
            for (_, pts) in &series {
                for &(_, v) in pts {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            if series.iter().all(|s| s.1.is_empty()) {
                (lo, hi) = (1.0, 10.0);
            }
            let mut chart = ChartBuilder::on(&area)
                .caption(title, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..4.05f64, (lo * 0.8..hi * 1.25).log_scale())
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .x_desc("quantile in nines (1 = p90, 2 = p99, 3 = p99.9)")
                .y_desc("latency µs (log)")
                .draw()
                .map_err(|e| err(&e))?;
            for (i, (label, pts)) in series.iter().enumerate() {
                let color = Palette99::pick(i).to_rgba();
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                    .map_err(|e| err(&e))?
                    .label(label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
        Ok(())
    }
}
