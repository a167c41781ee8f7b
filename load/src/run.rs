//! The load loops: ping-pong and open-loop rate.
//!
//! Both are bounded by a request count and a wall-clock duration, each
//! capped by [`HARD_MAX_COUNT`] / [`HARD_MAX_DURATION`] whatever the caller
//! asks, and they only ever talk to a daemon on this host (iceoryx2 shared
//! memory has no remote transport).

use crate::cpu::{own_cpu_ns, proc_cpu_ns};
use crate::scene::Template;
use crate::stats::RunStats;
use rp_client::{ClientOptions, ConnectError, PlanError, PlannerClient};
use rp_proto::monotonic_ns;
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Most requests one run (per client in rate mode) may send.
pub const HARD_MAX_COUNT: u64 = 10_000_000;
/// Longest a run may last.
pub const HARD_MAX_DURATION: Duration = Duration::from_secs(3600);
/// Progress is shown only for runs expected to last longer than this.
const PROGRESS_AFTER: Duration = Duration::from_secs(3);

/// When a run stops: after `count` requests or `duration`, whichever is
/// first (both already clamped to the hard caps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Requests (per client in rate mode).
    pub count: u64,
    /// Wall-clock time of the run.
    pub duration: Duration,
}

impl Limits {
    /// Limits from optional user values: a missing count means "until the
    /// duration", a missing duration means "until the count" (but at most
    /// the hard cap); both missing gives `default_count`.
    pub fn new(count: Option<u64>, duration: Option<Duration>, default_count: u64) -> Limits {
        let (c, d) = match (count, duration) {
            (None, None) => (default_count, HARD_MAX_DURATION),
            (Some(c), None) => (c, HARD_MAX_DURATION),
            (None, Some(d)) => (HARD_MAX_COUNT, d),
            (Some(c), Some(d)) => (c, d),
        };
        Limits {
            count: c.min(HARD_MAX_COUNT),
            duration: d.min(HARD_MAX_DURATION),
        }
    }
}

/// What a run sends and how long it waits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunConfig {
    /// Deadline of every request: its stamp + `budget`.
    pub budget: Duration,
    /// How long to wait for each response before counting it lost.
    pub timeout: Duration,
    /// Stop conditions.
    pub limits: Limits,
    /// Requests sent (per client) before measuring; not counted.
    pub warmup: u64,
    /// The daemon's pid, for its CPU time (`None`: not measured).
    pub daemon_pid: Option<u32>,
    /// Draw a progress line on stderr (only if stderr is a terminal and
    /// the run is expected to last more than a few seconds).
    pub progress: bool,
}

/// Live counters for the progress line (shared by rate-mode threads).
#[derive(Debug, Default)]
struct Live {
    sent: AtomicU64,
    answered: AtomicU64,
}

/// A one-line stderr progress display (no dependencies).
struct Progress {
    on: bool,
    start: u64,
    next: u64,
    total_ns: u64,
}

impl Progress {
    fn new(cfg: &RunConfig, expected: Duration) -> Progress {
        let start = monotonic_ns();
        Progress {
            on: cfg.progress && expected > PROGRESS_AFTER && std::io::stderr().is_terminal(),
            start,
            next: start + 500_000_000,
            total_ns: cfg.limits.duration.as_nanos() as u64,
        }
    }

    fn tick(&mut self, live: &Live) {
        if !self.on {
            return;
        }
        let now = monotonic_ns();
        if now < self.next {
            return;
        }
        self.next = now + 500_000_000;
        let el = (now - self.start) as f64 / 1e9;
        let total = self.total_ns as f64 / 1e9;
        let width = 30usize;
        let fill = if total > 0.0 && total < HARD_MAX_DURATION.as_secs_f64() {
            ((el / total).min(1.0) * width as f64) as usize
        } else {
            0
        };
        let _ = write!(
            std::io::stderr(),
            "\r[{}{}] {:7.1} s  sent {:>9}  answered {:>9}",
            "#".repeat(fill),
            " ".repeat(width - fill),
            el,
            live.sent.load(Ordering::Relaxed),
            live.answered.load(Ordering::Relaxed)
        );
    }

    fn finish(&self) {
        if self.on {
            let _ = writeln!(std::io::stderr());
        }
    }
}

/// Wall clock and CPU times at the start of a measured part.
struct Clock {
    wall: u64,
    own: u64,
    daemon: Option<u64>,
}

impl Clock {
    fn now(daemon_pid: Option<u32>) -> Clock {
        Clock {
            wall: monotonic_ns(),
            own: own_cpu_ns(),
            daemon: daemon_pid.and_then(proc_cpu_ns),
        }
    }

    /// Stores the elapsed wall, own CPU and daemon CPU time into `st`.
    fn stop(&self, daemon_pid: Option<u32>, st: &mut RunStats) {
        st.wall_ns = monotonic_ns().saturating_sub(self.wall);
        st.client_cpu_ns = own_cpu_ns().saturating_sub(self.own);
        st.daemon_cpu_ns = match (self.daemon, daemon_pid.and_then(proc_cpu_ns)) {
            (Some(a), Some(b)) => Some(b.saturating_sub(a)),
            _ => None,
        };
    }
}

/// Sends one request from `t` and waits for its answer, accounting
/// everything into `stats`; `due_ns` is the request's scheduled send time
/// in rate mode (its answer also goes into `stats.from_schedule`).
/// Allocates nothing.
fn one_request(
    client: &PlannerClient,
    t: &Template,
    cfg: &RunConfig,
    stats: &mut RunStats,
    due_ns: Option<u64>,
) {
    let mut loan = match client.loan() {
        Ok(l) => l,
        Err(_) => {
            stats.errors += 1;
            // Do not spin on a missing daemon; the run is bounded anyway.
            std::thread::sleep(Duration::from_millis(1));
            return;
        }
    };
    let now = monotonic_ns();
    t.fill(
        &mut loan,
        now,
        now.saturating_add(cfg.budget.as_nanos() as u64),
    );
    let mismatched_before = client.mismatched_responses();
    let t0 = monotonic_ns();
    let pending = match loan.send() {
        Ok(p) => p,
        Err(_) => {
            stats.errors += 1;
            std::thread::sleep(Duration::from_millis(1));
            return;
        }
    };
    stats.sent += 1;
    let (seq, client_id) = (pending.seq(), pending.client_id());
    match pending.wait_raw(cfg.timeout) {
        Ok(r) => {
            let now = monotonic_ns();
            stats.record_response(&r, seq, client_id, now.saturating_sub(t0));
            if let Some(due) = due_ns {
                stats.from_schedule.record(now.saturating_sub(due));
            }
        }
        Err(PlanError::Timeout) | Err(PlanError::DaemonGone) | Err(_) => stats.lost += 1,
    }
    stats.mismatched += client
        .mismatched_responses()
        .saturating_sub(mismatched_before);
}

/// Ping-pong: one request outstanding at a time, back to back, until the
/// limits. The latency benchmark. Returns the measured counters (warm-up
/// requests excluded).
pub fn ping_pong(client: &PlannerClient, t: &Template, cfg: &RunConfig) -> RunStats {
    let mut scratch = RunStats::new();
    for _ in 0..cfg.warmup.min(HARD_MAX_COUNT) {
        one_request(client, t, cfg, &mut scratch, None);
    }
    let mut stats = RunStats::new();
    let live = Live::default();
    let mut progress = Progress::new(cfg, cfg.limits.duration);
    let clock = Clock::now(cfg.daemon_pid);
    let end = monotonic_ns().saturating_add(cfg.limits.duration.as_nanos() as u64);
    let mut attempts = 0u64;
    while attempts < cfg.limits.count && monotonic_ns() < end {
        attempts += 1;
        one_request(client, t, cfg, &mut stats, None);
        if progress.on {
            live.sent.store(stats.sent, Ordering::Relaxed);
            live.answered.store(stats.answered, Ordering::Relaxed);
            progress.tick(&live);
        }
    }
    clock.stop(cfg.daemon_pid, &mut stats);
    progress.finish();
    stats
}

/// Result of a rate run.
#[derive(Debug)]
pub struct RateResult {
    /// Counters of all clients merged.
    pub stats: RunStats,
    /// Per-client counters, in client order.
    pub per_client: Vec<RunStats>,
    /// The daemon's pid, as seen by the first client.
    pub daemon_pid: Option<u32>,
}

/// Rate: `clients` threads, each with its own [`PlannerClient`] on
/// `service`, each sending at `hz` open loop (request k of a client is due
/// at start + k / hz, client i starts i / (clients · hz) later so the load
/// is spread). A client waits for each response before its next request;
/// one due while the previous was still outstanding is sent as soon as that
/// answer arrives and counted in `late_sends` (the schedule is not reset).
/// Answers are timed from the send (`rtt`) and from the schedule
/// (`from_schedule`, which includes that wait: the latency an open-loop
/// caller sees, free of coordinated omission).
pub fn rate(
    service: &str,
    options: ClientOptions,
    t: &Template,
    clients: usize,
    hz: f64,
    cfg: &RunConfig,
) -> Result<RateResult, ConnectError> {
    let clients = clients.max(1);
    let period_ns = (1e9 / hz.max(1e-3)) as u64;
    let live = Live::default();
    let expected =
        Duration::from_nanos(period_ns.saturating_mul(cfg.limits.count)).min(cfg.limits.duration);
    let mut progress = Progress::new(cfg, expected);
    // iceoryx2 `ipc` ports are not Send: every thread connects its own
    // client, then all start together.
    let barrier = std::sync::Barrier::new(clients);
    let warmed = std::sync::Barrier::new(clients + 1);
    let start_at = std::sync::OnceLock::new();
    type ThreadResult = Result<(RunStats, Option<u32>), ConnectError>;
    let results: (Vec<ThreadResult>, Clock) = std::thread::scope(|s| {
        let handles: Vec<_> = (0..clients)
            .map(|i| {
                let (live, barrier, warmed, start_at) = (&live, &barrier, &warmed, &start_at);
                s.spawn(move || {
                    let conn = PlannerClient::connect_with(service, options);
                    barrier.wait();
                    if let Ok(client) = &conn {
                        let mut scratch = RunStats::new();
                        for _ in 0..cfg.warmup.min(HARD_MAX_COUNT) {
                            one_request(client, t, cfg, &mut scratch, None);
                        }
                    }
                    warmed.wait();
                    let client = conn?;
                    let start = *start_at.get_or_init(|| monotonic_ns() + 1_000_000);
                    let end = start.saturating_add(cfg.limits.duration.as_nanos() as u64);
                    let mut st = RunStats::new();
                    let offset = period_ns / clients as u64 * i as u64;
                    let mut k = 0u64;
                    while k < cfg.limits.count {
                        let due = start + offset + k.saturating_mul(period_ns);
                        if due >= end {
                            break;
                        }
                        let now = monotonic_ns();
                        if now < due {
                            std::thread::sleep(Duration::from_nanos(due - now));
                        } else if now > due + 1_000_000 {
                            st.late_sends += 1;
                        }
                        let (s0, a0) = (st.sent, st.answered);
                        one_request(&client, t, cfg, &mut st, Some(due));
                        live.sent.fetch_add(st.sent - s0, Ordering::Relaxed);
                        live.answered.fetch_add(st.answered - a0, Ordering::Relaxed);
                        k += 1;
                    }
                    Ok((st, client.daemon_pid()))
                })
            })
            .collect();
        warmed.wait();
        let clock = Clock::now(cfg.daemon_pid);
        while handles.iter().any(|h| !h.is_finished()) {
            progress.tick(&live);
            std::thread::sleep(Duration::from_millis(5));
        }
        let r: Vec<_> = handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(ConnectError::Resources)))
            .collect();
        (r, clock)
    });
    let (results, clock) = results;
    let mut per_client = Vec::with_capacity(clients);
    let mut daemon_pid = None;
    for r in results {
        let (st, pid) = r?;
        daemon_pid = daemon_pid.or(pid);
        per_client.push(st);
    }
    progress.finish();
    let mut stats = RunStats::new();
    for c in &per_client {
        stats.merge(c);
    }
    clock.stop(cfg.daemon_pid.or(daemon_pid), &mut stats);
    Ok(RateResult {
        stats,
        per_client,
        daemon_pid,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_are_capped() {
        let l = Limits::new(Some(u64::MAX), Some(Duration::from_secs(1 << 40)), 5);
        assert_eq!(l.count, HARD_MAX_COUNT);
        assert_eq!(l.duration, HARD_MAX_DURATION);
        assert_eq!(Limits::new(None, None, 5).count, 5);
        let d = Limits::new(None, Some(Duration::from_secs(2)), 5);
        assert_eq!(
            (d.count, d.duration),
            (HARD_MAX_COUNT, Duration::from_secs(2))
        );
    }
}
