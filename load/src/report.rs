//! What a load run reports: a human table or one JSON object.

use crate::stats::{LatencyHist, Percentiles, RunStats};
use serde_json::{json, Value};
use std::fmt::Write;

/// Everything printed about one run.
#[derive(Debug, Clone)]
pub struct Report {
    /// `ping-pong` or `rate`.
    pub mode: &'static str,
    /// Base service name.
    pub service: String,
    /// Where the scene came from (file name or generator parameters).
    pub scene: String,
    /// Actors in the scene.
    pub actors: usize,
    /// Requests carried `flags::ECHO`.
    pub echo: bool,
    /// The client busy-polled for responses.
    pub spin: bool,
    /// Client threads.
    pub clients: usize,
    /// Rate per client, Hz (rate mode).
    pub hz: Option<f64>,
    /// Deadline budget of each request, ms.
    pub budget_ms: f64,
    /// Counters and histograms.
    pub stats: RunStats,
    /// The daemon's pid, if known.
    pub daemon_pid: Option<u32>,
}

fn pct_json(p: &Percentiles) -> Value {
    json!({
        "count": p.count,
        "p50_us": p.p50_us,
        "p90_us": p.p90_us,
        "p99_us": p.p99_us,
        "p999_us": p.p999_us,
        "max_us": p.max_us,
        "mean_us": p.mean_us,
    })
}

impl Report {
    /// Answers per second of wall time.
    pub fn throughput(&self) -> f64 {
        if self.stats.wall_ns == 0 {
            return 0.0;
        }
        self.stats.answered as f64 / (self.stats.wall_ns as f64 / 1e9)
    }

    fn share(&self, cpu_ns: u64) -> f64 {
        if self.stats.wall_ns == 0 {
            0.0
        } else {
            100.0 * cpu_ns as f64 / self.stats.wall_ns as f64
        }
    }

    /// The JSON object of `--json` (field names in `client/README.md`).
    pub fn to_json(&self) -> Value {
        let s = &self.stats;
        json!({
            "mode": self.mode,
            "service": self.service,
            "scene": self.scene,
            "actors": self.actors,
            "echo": self.echo,
            "spin": self.spin,
            "clients": self.clients,
            "hz": self.hz,
            "budget_ms": self.budget_ms,
            "sent": s.sent,
            "answered": s.answered,
            "lost": s.lost,
            "mismatched": s.mismatched,
            "rejected": s.rejected,
            "expired": s.expired,
            "unavailable": s.unavailable,
            "degraded": s.degraded,
            "ok": s.ok,
            "echoed": s.echoed,
            "errors": s.errors,
            "late_sends": s.late_sends,
            "wall_s": self.stats.wall_ns as f64 / 1e9,
            "throughput_hz": self.throughput(),
            "rtt": pct_json(&s.rtt.percentiles()),
            "queue": pct_json(&s.queue.percentiles()),
            "compute": pct_json(&s.compute.percentiles()),
            // Rate mode only (null in ping-pong): scheduled send → answer.
            "from_schedule": self.hz.map(|_| pct_json(&s.from_schedule.percentiles())),
            "cpu": {
                "client_ms": self.stats.client_cpu_ns as f64 / 1e6,
                "client_pct": self.share(self.stats.client_cpu_ns),
                "daemon_ms": self.stats.daemon_cpu_ns.map(|n| n as f64 / 1e6),
                "daemon_pct": self.stats.daemon_cpu_ns.map(|n| self.share(n)),
                "daemon_pid": self.daemon_pid,
            },
        })
    }

    /// The human-readable table.
    pub fn to_table(&self) -> String {
        let s = &self.stats;
        let mut o = String::new();
        let rate = self
            .hz
            .map(|h| format!(", {} clients × {h} Hz", self.clients))
            .unwrap_or_default();
        let _ = writeln!(
            o,
            "planner-load {}{rate} on {:?}: scene {} ({} actors){}{}, budget {} ms",
            self.mode,
            self.service,
            self.scene,
            self.actors,
            if self.echo { ", echo" } else { "" },
            if self.spin { ", spin" } else { "" },
            self.budget_ms
        );
        let _ = writeln!(
            o,
            "sent {}  answered {}  lost {}  mismatched {}  rejected {}  expired {}  unavailable {}  degraded {}  errors {}  late sends {}",
            s.sent, s.answered, s.lost, s.mismatched, s.rejected, s.expired, s.unavailable,
            s.degraded, s.errors, s.late_sends
        );
        let _ = writeln!(
            o,
            "wall {:.3} s  throughput {:.1} answers/s",
            self.stats.wall_ns as f64 / 1e9,
            self.throughput()
        );
        let _ = writeln!(
            o,
            "{:<16} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
            "latency µs", "p50", "p90", "p99", "p99.9", "max", "mean"
        );
        let row = |o: &mut String, name: &str, h: &LatencyHist| {
            let p = h.percentiles();
            let _ = writeln!(
                o,
                "{:<16} {:>10.2} {:>10.2} {:>10.2} {:>10.2} {:>10.2} {:>10.2}",
                name, p.p50_us, p.p90_us, p.p99_us, p.p999_us, p.max_us, p.mean_us
            );
        };
        row(&mut o, "round trip", &s.rtt);
        row(&mut o, "daemon queue", &s.queue);
        row(&mut o, "daemon compute", &s.compute);
        if self.hz.is_some() {
            row(&mut o, "from schedule", &s.from_schedule);
        }
        let daemon = match (self.stats.daemon_cpu_ns, self.daemon_pid) {
            (Some(ns), Some(pid)) => format!(
                "daemon (pid {pid}) {:.1} ms ({:.1} % of wall)",
                ns as f64 / 1e6,
                self.share(ns)
            ),
            _ => "daemon unknown (pass --daemon-pid)".to_string(),
        };
        let _ = writeln!(
            o,
            "cpu: client {:.1} ms ({:.1} % of wall), {daemon}",
            self.stats.client_cpu_ns as f64 / 1e6,
            self.share(self.stats.client_cpu_ns)
        );
        o
    }
}
