//! A tiny progress bar on stderr, shared between worker threads.

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Counts finished jobs and redraws a bar on stderr: in place on a
/// terminal, one line per 10 % otherwise. Silent when `total` is 0 or the
/// bar is disabled.
pub struct Progress {
    label: String,
    total: usize,
    done: AtomicUsize,
    start: Instant,
    tty: bool,
    enabled: bool,
    last: Mutex<usize>,
}

impl Progress {
    /// A bar for `total` jobs.
    pub fn new(label: &str, total: usize, enabled: bool) -> Progress {
        Progress {
            label: label.to_string(),
            total,
            done: AtomicUsize::new(0),
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            enabled: enabled && total > 0,
            last: Mutex::new(usize::MAX),
        }
    }

    /// Marks one job finished.
    pub fn inc(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if !self.enabled {
            return;
        }
        let pct = done * 100 / self.total;
        let step = if self.tty { pct } else { pct / 10 * 10 };
        let Ok(mut last) = self.last.lock() else {
            return;
        };
        if *last == step && done != self.total {
            return;
        }
        *last = step;
        let width = 30;
        let fill = done * width / self.total;
        let secs = self.start.elapsed().as_secs_f64();
        let line = format!(
            "{} [{}{}] {}/{} {:.0}s",
            self.label,
            "#".repeat(fill),
            ".".repeat(width - fill),
            done,
            self.total,
            secs
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r{line}");
            if done == self.total {
                let _ = writeln!(err);
            }
        } else {
            let _ = writeln!(err, "{line}");
        }
    }
}
