//! Counters and latency histograms of a load run.

use hdrhistogram::Histogram;
use rp_proto::{status, stop_reason, PlanResponse};

/// Highest latency a histogram records exactly, ns (larger values are
/// clamped to it): 120 s, far above any request timeout.
pub const MAX_TRACKABLE_NS: u64 = 120_000_000_000;

/// Latency percentiles of one histogram, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Percentiles {
    /// Samples recorded.
    pub count: u64,
    /// Median.
    pub p50_us: f64,
    /// 90th percentile.
    pub p90_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest sample.
    pub max_us: f64,
    /// Arithmetic mean.
    pub mean_us: f64,
}

/// An HDR latency histogram in nanoseconds (3 significant digits, 1 ns to
/// [`MAX_TRACKABLE_NS`]); recording never allocates.
#[derive(Debug, Clone)]
pub struct LatencyHist {
    h: Histogram<u64>,
}

impl Default for LatencyHist {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHist {
    /// An empty histogram (allocates its buckets once, here).
    pub fn new() -> Self {
        LatencyHist {
            // Fixed, valid bounds: new_with_bounds cannot fail for them.
            h: Histogram::new_with_bounds(1, MAX_TRACKABLE_NS, 3)
                .unwrap_or_else(|_| unreachable!("constant histogram bounds are valid")),
        }
    }

    /// Records one latency, ns (0 is recorded as 1 ns, too large values as
    /// the maximum).
    pub fn record(&mut self, ns: u64) {
        self.h.saturating_record(ns.max(1));
    }

    /// Samples recorded.
    pub fn len(&self) -> u64 {
        self.h.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }

    /// Latency at quantile `q` in [0, 1], ns (0 when empty).
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.h.is_empty() {
            return 0;
        }
        self.h.value_at_quantile(q)
    }

    /// Largest sample, ns (0 when empty).
    pub fn max_ns(&self) -> u64 {
        if self.h.is_empty() {
            0
        } else {
            self.h.max()
        }
    }

    /// Adds every sample of `other`.
    pub fn merge(&mut self, other: &LatencyHist) {
        // Same bounds on both sides, so adding cannot fail.
        let _ = self.h.add(&other.h);
    }

    /// Clears all samples (keeps the buckets).
    pub fn reset(&mut self) {
        self.h.reset();
    }

    /// The usual percentiles in µs.
    pub fn percentiles(&self) -> Percentiles {
        let us = |ns: u64| ns as f64 / 1000.0;
        Percentiles {
            count: self.h.len(),
            p50_us: us(self.quantile_ns(0.5)),
            p90_us: us(self.quantile_ns(0.9)),
            p99_us: us(self.quantile_ns(0.99)),
            p999_us: us(self.quantile_ns(0.999)),
            max_us: us(self.max_ns()),
            mean_us: if self.h.is_empty() {
                0.0
            } else {
                self.h.mean() / 1000.0
            },
        }
    }

    /// `(quantile, latency µs)` points of the distribution for plotting:
    /// quantiles 0, 0.5, 0.75, 0.875, ... up to 1 − 1e-4 and the maximum.
    pub fn quantile_curve(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        if self.h.is_empty() {
            return out;
        }
        let mut q = 0.0f64;
        while q < 0.9999 {
            out.push((q, self.quantile_ns(q) as f64 / 1000.0));
            // Eight points per halving of the tail.
            q = 1.0 - (1.0 - q) * 0.917;
        }
        out.push((0.9999, self.quantile_ns(0.9999) as f64 / 1000.0));
        out
    }
}

/// Counters and histograms of one run (or one client thread of it).
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    /// Requests sent.
    pub sent: u64,
    /// Responses received for them (any status).
    pub answered: u64,
    /// Sent requests that got no response within the timeout (or whose
    /// daemon died).
    pub lost: u64,
    /// Responses whose seq or client id did not match the request.
    pub mismatched: u64,
    /// Answered `rejected`.
    pub rejected: u64,
    /// Answered `expired`.
    pub expired: u64,
    /// Answered `unavailable`.
    pub unavailable: u64,
    /// Answered `echo`.
    pub echoed: u64,
    /// Answered `ok`.
    pub ok: u64,
    /// `ok` answers with stage < 2 or LBP stopped by the deadline.
    pub degraded: u64,
    /// Loans or sends that failed (busy, daemon absent, IPC error).
    pub errors: u64,
    /// Rate mode: sends that happened after their scheduled time because the
    /// previous response was still outstanding (more than 1 ms late).
    pub late_sends: u64,
    /// Client-measured round trip (just before send → response in hand).
    pub rtt: LatencyHist,
    /// Daemon queue time: `dequeue_ns − recv_ns`.
    pub queue: LatencyHist,
    /// Daemon compute time: `send_ns − dequeue_ns`.
    pub compute: LatencyHist,
    /// Rate mode: scheduled send time → response in hand. Unlike `rtt` it
    /// counts the wait of a request due while the previous one was still
    /// outstanding, so a slow daemon cannot hide its backlog (coordinated
    /// omission). Empty in ping-pong.
    pub from_schedule: LatencyHist,
    /// Wall-clock time of the measured part, ns.
    pub wall_ns: u64,
    /// CPU time of this process during the measured part, ns.
    pub client_cpu_ns: u64,
    /// CPU time of the daemon during the measured part, ns (when its pid
    /// was known and `/proc` readable).
    pub daemon_cpu_ns: Option<u64>,
}

impl RunStats {
    /// Empty counters and histograms.
    pub fn new() -> Self {
        Self::default()
    }

    /// Accounts one response to the request `(seq, client_id)` that took
    /// `rtt_ns` on the client side.
    pub fn record_response(&mut self, r: &PlanResponse, seq: u64, client_id: u64, rtt_ns: u64) {
        self.answered += 1;
        if r.seq != seq || r.client_id != client_id {
            self.mismatched += 1;
        }
        match r.status {
            status::OK => {
                self.ok += 1;
                if r.stage < 2 || r.stop_reason == stop_reason::DEADLINE {
                    self.degraded += 1;
                }
            }
            status::ECHO => self.echoed += 1,
            status::REJECTED => self.rejected += 1,
            status::EXPIRED => self.expired += 1,
            _ => self.unavailable += 1,
        }
        self.rtt.record(rtt_ns);
        self.queue.record(r.dequeue_ns.saturating_sub(r.recv_ns));
        self.compute.record(r.send_ns.saturating_sub(r.dequeue_ns));
    }

    /// Adds the counters and samples of `o`.
    pub fn merge(&mut self, o: &RunStats) {
        self.sent += o.sent;
        self.answered += o.answered;
        self.lost += o.lost;
        self.mismatched += o.mismatched;
        self.rejected += o.rejected;
        self.expired += o.expired;
        self.unavailable += o.unavailable;
        self.echoed += o.echoed;
        self.ok += o.ok;
        self.degraded += o.degraded;
        self.errors += o.errors;
        self.late_sends += o.late_sends;
        self.wall_ns = self.wall_ns.max(o.wall_ns);
        self.client_cpu_ns += o.client_cpu_ns;
        self.daemon_cpu_ns = match (self.daemon_cpu_ns, o.daemon_cpu_ns) {
            (Some(a), Some(b)) => Some(a + b),
            (a, b) => a.or(b),
        };
        self.rtt.merge(&o.rtt);
        self.queue.merge(&o.queue);
        self.compute.merge(&o.compute);
        self.from_schedule.merge(&o.from_schedule);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_ordered_and_close() {
        let mut h = LatencyHist::new();
        for i in 1..=10_000u64 {
            h.record(i * 1000);
        }
        let p = h.percentiles();
        assert_eq!(p.count, 10_000);
        assert!((p.p50_us - 5000.0).abs() < 10.0, "{p:?}");
        assert!(p.p50_us <= p.p90_us && p.p90_us <= p.p99_us);
        assert!(p.p99_us <= p.p999_us && p.p999_us <= p.max_us);
        assert!((p.max_us - 10_000.0).abs() < 10.0);
        let c = h.quantile_curve();
        assert!(c.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 <= w[1].1));
    }

    #[test]
    fn empty_and_extreme_values_do_not_panic() {
        let mut h = LatencyHist::new();
        assert_eq!(h.percentiles(), Percentiles::default());
        h.record(0);
        h.record(u64::MAX);
        assert_eq!(h.len(), 2);
    }

    #[test]
    fn response_accounting() {
        let mut s = RunStats::new();
        let mut r = PlanResponse::new_boxed();
        r.seq = 3;
        r.client_id = 9;
        r.status = status::OK;
        r.stage = 1;
        r.recv_ns = 100;
        r.dequeue_ns = 250;
        r.send_ns = 1250;
        s.record_response(&r, 3, 9, 5000);
        s.record_response(&r, 4, 9, 5000);
        assert_eq!((s.answered, s.mismatched, s.ok, s.degraded), (2, 1, 2, 2));
        assert_eq!(s.queue.quantile_ns(0.5), 150);
        assert_eq!(s.compute.max_ns(), 1000);
    }
}
