//! The daemon's status topic: counters and latency percentiles of the last
//! window, published on `<service>/status` (see [`rp_proto::names::status`])
//! as [`DaemonStatus`] (a wire type, in `rp-proto`).

use iceoryx2::prelude::*;
use rp_proto::monotonic_ns;
pub use rp_proto::{DaemonStatus, STATUS_TYPE_NAME};
use std::time::Duration;

/// Latency samples kept per window (older ones of a window are overwritten).
pub const WINDOW_CAPACITY: usize = 4096;

/// Running counters plus a fixed latency ring (no allocation per request).
pub struct Stats {
    /// The counters (latency fields are filled by [`Stats::close_window`]).
    pub status: DaemonStatus,
    ring: Box<[u64; WINDOW_CAPACITY]>,
    scratch: Box<[u64; WINDOW_CAPACITY]>,
    ring_len: usize,
    ring_next: usize,
    window_start_ns: u64,
}

impl Stats {
    /// Fresh counters.
    pub fn new(spin: bool, echo: bool) -> Self {
        let now = monotonic_ns();
        Stats {
            status: DaemonStatus {
                pid: std::process::id(),
                spin: spin as u8,
                echo: echo as u8,
                started_ns: now,
                ..Default::default()
            },
            ring: Box::new([0; WINDOW_CAPACITY]),
            scratch: Box::new([0; WINDOW_CAPACITY]),
            ring_len: 0,
            ring_next: 0,
            window_start_ns: now,
        }
    }

    /// Records one answered request's receive → send latency.
    pub fn record_latency(&mut self, ns: u64) {
        self.ring[self.ring_next] = ns;
        self.ring_next = (self.ring_next + 1) % WINDOW_CAPACITY;
        self.ring_len = (self.ring_len + 1).min(WINDOW_CAPACITY);
        self.status.window_count += 1;
    }

    /// Computes the window's percentiles into `status`, returns the sample
    /// and starts a new window.
    pub fn close_window(&mut self, queue_len: usize, queue_peak: usize) -> DaemonStatus {
        let now = monotonic_ns();
        let n = self.ring_len;
        let s = &mut self.scratch[..n];
        s.copy_from_slice(&self.ring[..n]);
        let mut pct = |q: f64| -> u64 {
            if n == 0 {
                return 0;
            }
            let k = ((q * n as f64).ceil() as usize).clamp(1, n) - 1;
            *s.select_nth_unstable(k).1
        };
        let (p50, p90, p99, max) = (pct(0.50), pct(0.90), pct(0.99), pct(1.0));
        let st = &mut self.status;
        st.now_ns = now;
        st.window_ns = now.saturating_sub(self.window_start_ns);
        st.p50_ns = p50;
        st.p90_ns = p90;
        st.p99_ns = p99;
        st.max_ns = max;
        st.queue_len = queue_len as u32;
        st.queue_peak = queue_peak as u32;
        let out = *st;
        st.window_count = 0;
        self.ring_len = 0;
        self.ring_next = 0;
        self.window_start_ns = now;
        out
    }
}

/// Why `plannerd status` could not read a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusError {
    /// The service name is invalid.
    InvalidName,
    /// No status service of that name (no daemon).
    NoDaemon,
    /// The service exists but no sample arrived in time.
    NoSample,
    /// iceoryx2 failure.
    Ipc,
}

impl std::fmt::Display for StatusError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StatusError::InvalidName => "invalid service name",
            StatusError::NoDaemon => "no plannerd status service under this name",
            StatusError::NoSample => "the status service published nothing in time",
            StatusError::Ipc => "iceoryx2 failure",
        })
    }
}

impl std::error::Error for StatusError {}

/// Subscribes to `<service>/status` and returns the latest sample, waiting
/// up to `timeout` for one.
pub fn read_status(service: &str, timeout: Duration) -> Result<DaemonStatus, StatusError> {
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|_| StatusError::Ipc)?;
    let name = ServiceName::new(&rp_proto::names::status(service))
        .map_err(|_| StatusError::InvalidName)?;
    let svc = node
        .service_builder(&name)
        .publish_subscribe::<DaemonStatus>()
        .open()
        .map_err(|_| StatusError::NoDaemon)?;
    let sub = svc
        .subscriber_builder()
        .create()
        .map_err(|_| StatusError::Ipc)?;
    let end = monotonic_ns() + timeout.as_nanos() as u64;
    let mut latest = None;
    loop {
        while let Some(s) = sub.receive().map_err(|_| StatusError::Ipc)? {
            latest = Some(*s);
        }
        if let Some(s) = latest {
            return Ok(s);
        }
        if monotonic_ns() >= end {
            return Err(StatusError::NoSample);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Human-readable multi-line rendering of a sample.
pub fn render(s: &DaemonStatus) -> String {
    let us = |ns: u64| ns as f64 / 1e3;
    format!(
        "plannerd pid {} up {:.1} s{}{}{}\n\
         received {}  served {}  echoed {}  rejected {}  expired {}  unavailable {}\n\
         degraded {}  dropped {}  send failures {}  queue {} (peak {})\n\
         validator: replaced {}  no safe plan {}\n\
         last window {:.2} s: {} answered, latency p50 {:.1} us  p90 {:.1} us  p99 {:.1} us  max {:.1} us\n\
         stage estimates: stage 1 {:.2} ns/unit  pairs {:.3} ns/unit  finish {:.1} us  \
         skipped: stage 1 {}  stage 2 {}\n\
         online calibration: {} streams  {} tracks  {} calibrated (mean responds {})  \
         {} checks  {} resets\n\
         weights: {} (fingerprint {:016x}, loaded {:.1} s ago)  \
         SIGHUP {}: reloaded {}  rejected {}{}",
        s.pid,
        s.now_ns.saturating_sub(s.started_ns) as f64 / 1e9,
        if s.spin != 0 { "  [spin]" } else { "" },
        if s.echo != 0 { "  [echo]" } else { "" },
        if s.shutting_down != 0 { "  [shutting down]" } else { "" },
        s.received,
        s.served,
        s.echoed,
        s.rejected,
        s.expired,
        s.unavailable,
        s.degraded,
        s.dropped,
        s.send_failures,
        s.queue_len,
        s.queue_peak,
        s.validator_replacements,
        s.validator_no_safe_plan,
        s.window_ns as f64 / 1e9,
        s.window_count,
        us(s.p50_ns),
        us(s.p90_ns),
        us(s.p99_ns),
        us(s.max_ns),
        s.est_stage1_unit_ns,
        s.est_pair_unit_ns,
        s.est_finish_ns / 1e3,
        s.stage1_skips,
        s.stage2_skips,
        s.online_streams,
        s.online_tracks,
        s.online_calibrated,
        if s.online_mean_responds.is_finite() {
            format!("{:.2}", s.online_mean_responds)
        } else {
            "-".to_string()
        },
        s.online_updates,
        s.online_resets,
        if s.weights_from_file != 0 {
            "file"
        } else {
            "built-in"
        },
        s.weights_fingerprint,
        s.now_ns.saturating_sub(s.weights_loaded_ns) as f64 / 1e9,
        s.weights_signals,
        s.weights_reloads,
        s.weights_rejects,
        if s.weights_rejects > 0 {
            format!(
                "\nlast rejected reload ({}): {}",
                rp_proto::weights_error::name(s.weights_error_kind),
                s.weights_error.as_str()
            )
        } else {
            String::new()
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_window() {
        let mut st = Stats::new(false, false);
        for v in 1..=100u64 {
            st.record_latency(v * 1000);
        }
        let s = st.close_window(2, 5);
        assert_eq!(s.window_count, 100);
        assert_eq!(s.p50_ns, 50_000);
        assert_eq!(s.p90_ns, 90_000);
        assert_eq!(s.p99_ns, 99_000);
        assert_eq!(s.max_ns, 100_000);
        assert_eq!((s.queue_len, s.queue_peak), (2, 5));
        let s = st.close_window(0, 5);
        assert_eq!((s.window_count, s.p50_ns, s.max_ns), (0, 0, 0));
    }

    #[test]
    fn ring_keeps_the_newest() {
        let mut st = Stats::new(false, false);
        for _ in 0..WINDOW_CAPACITY {
            st.record_latency(1);
        }
        for _ in 0..10 {
            st.record_latency(1_000_000);
        }
        let s = st.close_window(0, 0);
        assert_eq!(s.max_ns, 1_000_000);
        assert_eq!(s.window_count, WINDOW_CAPACITY as u64 + 10);
    }
}
