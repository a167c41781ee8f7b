//! Daemon configuration: a TOML file (`--config`) overridden by flags.
//!
//! Keys (units and defaults):
//!
//! | key | unit | default | range | meaning |
//! |---|---|---|---|---|
//! | `service` | – | `rp/plan` | a valid iceoryx2 service name (with its suffixes) | base iceoryx2 service name |
//! | `threads` | – | 1 | 1 ..= max(4, 2 × available cores) | engine worker threads for one plan |
//! | `weights_file` | path | none (built-in) | a readable weights JSON | unary weights JSON |
//! | `budget_ms` | ms | 100 | (0, 60 000] | longest a request may be planned: deadline given to the engine = min(request deadline, start of planning + budget) |
//! | `margin_us` | µs | 200 | 0 ..= min(100 000, budget / 2) | safety margin the engine keeps before every deadline |
//! | `max_clients` | – | 16 | 1 ..= 128 | client ports the service admits |
//! | `max_requests_per_client` | – | 4 | 1 ..= 16, and clients × requests ≤ 512 | requests one client may have in flight |
//! | `queue_depth` | – | 64 | 1 ..= 1024 | EDF queue slots (preallocated snapshots, 20 KB each); a full queue answers `unavailable` |
//! | `spin` | bool | false | | busy-poll instead of sleeping on the WaitSet (costs a core) |
//! | `echo` | bool | false | | answer every request `echo` without planning |
//! | `status_period_ms` | ms | 500 | 10 ..= 60 000 | status topic publish period |
//! | `summary_secs` | s | 10 | 0 ..= 86 400 | info-level summary log period (0 = never) |
//! | `shutdown_grace_ms` | ms | 500 | 0 ..= 10 000 | on SIGTERM/SIGINT, in-flight requests are planned with their deadline clamped to now + grace |
//! | `record_dir` | path | none (off) | a writable directory (created if missing) | record every accepted snapshot there as a snapshot stream (`plannerd serve --record DIR`, see `recorder`) |
//! | `[params]` | – | engine defaults | `rp_planner::ModelParams::check` | default model parameters (`rp_planner::ModelParams` keys) |
//!
//! The shared memory iceoryx2 preallocates grows with `max_clients ×
//! max_requests_per_client` (about 0.6 MB per in-flight slot, so the
//! ceiling of 512 is ≈ 330 MB); the ranges keep every accepted
//! configuration within what one machine can honour. Any value outside its
//! range is a configuration error (`plannerd` exits with code 2).

use rp_planner::{EngineConfig, ModelParams, Weights};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest `budget_ms`.
pub const MAX_BUDGET_MS: f64 = 60_000.0;
/// Largest `margin_us` (it is also capped at half the budget).
pub const MAX_MARGIN_US: u64 = 100_000;
/// Largest `max_clients`.
pub const MAX_CLIENTS: usize = 128;
/// Largest `max_requests_per_client`.
pub const MAX_REQUESTS_PER_CLIENT: usize = 16;
/// Largest `max_clients × max_requests_per_client`.
pub const MAX_IN_FLIGHT: usize = 512;
/// Largest `queue_depth`.
pub const MAX_QUEUE_DEPTH: usize = 1024;
/// Smallest `status_period_ms`.
pub const MIN_STATUS_PERIOD_MS: u64 = 10;
/// Largest `status_period_ms`.
pub const MAX_STATUS_PERIOD_MS: u64 = 60_000;
/// Largest `summary_secs`.
pub const MAX_SUMMARY_SECS: u64 = 86_400;
/// Largest `shutdown_grace_ms`.
pub const MAX_SHUTDOWN_GRACE_MS: u64 = 10_000;

/// Largest `threads`: max(4, 2 × the cores this process may use).
pub fn max_threads() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (2 * cores).max(4)
}

/// Checks that `service` and every name derived from it are valid iceoryx2
/// service names.
pub fn check_service_name(service: &str) -> Result<(), ConfigError> {
    use rp_proto::names;
    for n in [
        names::request_response(service),
        names::request_event(service),
        names::status(service),
        names::client_event(service, u128::MAX),
    ] {
        if let Err(e) = iceoryx2::prelude::ServiceName::new(&n) {
            return Err(ConfigError(format!(
                "service = {service:?} is not a valid iceoryx2 service name ({n:?}: {e:?})"
            )));
        }
    }
    Ok(())
}

/// Everything `plannerd serve` is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// Base service name.
    pub service: String,
    /// Engine worker threads for one plan.
    pub threads: usize,
    /// Unary weights file (JSON); `None` = built-in defaults.
    pub weights_file: Option<PathBuf>,
    /// Cap on planning time per request (from the start of planning), ms.
    pub budget_ms: f64,
    /// Engine deadline safety margin, µs.
    pub margin_us: u64,
    /// Maximum client ports.
    pub max_clients: usize,
    /// Maximum in-flight requests per client.
    pub max_requests_per_client: usize,
    /// EDF queue capacity.
    pub queue_depth: usize,
    /// Busy-poll instead of sleeping.
    pub spin: bool,
    /// Answer everything as echo.
    pub echo: bool,
    /// Status publish period, ms.
    pub status_period_ms: u64,
    /// Summary log period, s (0 = off).
    pub summary_secs: u64,
    /// Shutdown grace, ms.
    pub shutdown_grace_ms: u64,
    /// Directory to record accepted snapshots in; `None` = no recording.
    pub record_dir: Option<PathBuf>,
    /// Default model parameters.
    pub params: ModelParams,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            service: rp_proto::names::DEFAULT_SERVICE.to_string(),
            threads: 1,
            weights_file: None,
            budget_ms: 100.0,
            margin_us: 200,
            max_clients: 16,
            max_requests_per_client: 4,
            queue_depth: 64,
            spin: false,
            echo: false,
            status_period_ms: 500,
            summary_secs: 10,
            shutdown_grace_ms: 500,
            record_dir: None,
            params: ModelParams::default(),
        }
    }
}

/// A configuration that cannot be used.
#[derive(Debug)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

impl ServerConfig {
    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<ServerConfig, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError(format!("config: {e}")))
    }

    /// Reads and parses a TOML file.
    pub fn from_file(path: &Path) -> Result<ServerConfig, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("{}: {e}", path.display())))?;
        Self::from_toml(&text)
    }

    /// Checks every setting against its documented range (module docs)
    /// and the service name against iceoryx2's rules. Does not read files;
    /// [`ServerConfig::engine_config`] loads the weights.
    pub fn check(&self) -> Result<(), ConfigError> {
        fn range<T: PartialOrd + std::fmt::Display>(
            key: &str,
            v: T,
            lo: T,
            hi: T,
        ) -> Result<(), ConfigError> {
            if v < lo || v > hi {
                return Err(ConfigError(format!(
                    "{key} = {v} is out of range: must be {lo} ..= {hi}"
                )));
            }
            Ok(())
        }
        range("threads", self.threads, 1, max_threads())?;
        if !(self.budget_ms.is_finite() && self.budget_ms > 0.0 && self.budget_ms <= MAX_BUDGET_MS)
        {
            return Err(ConfigError(format!(
                "budget_ms = {} is out of range: must be > 0 and <= {MAX_BUDGET_MS}",
                self.budget_ms
            )));
        }
        let margin_cap = ((self.budget_ms * 500.0) as u64).min(MAX_MARGIN_US);
        if self.margin_us > margin_cap {
            return Err(ConfigError(format!(
                "margin_us = {} is out of range: must be <= {margin_cap} (half of budget_ms = {}, at most {MAX_MARGIN_US}); a larger margin answers every request expired",
                self.margin_us, self.budget_ms
            )));
        }
        range("max_clients", self.max_clients, 1, MAX_CLIENTS)?;
        range(
            "max_requests_per_client",
            self.max_requests_per_client,
            1,
            MAX_REQUESTS_PER_CLIENT,
        )?;
        let slots = self.max_clients * self.max_requests_per_client;
        if slots > MAX_IN_FLIGHT {
            return Err(ConfigError(format!(
                "max_clients × max_requests_per_client = {} × {} = {slots} is out of range: must be <= {MAX_IN_FLIGHT} (each in-flight slot preallocates shared memory)",
                self.max_clients, self.max_requests_per_client
            )));
        }
        range("queue_depth", self.queue_depth, 1, MAX_QUEUE_DEPTH)?;
        range(
            "status_period_ms",
            self.status_period_ms,
            MIN_STATUS_PERIOD_MS,
            MAX_STATUS_PERIOD_MS,
        )?;
        range("summary_secs", self.summary_secs, 0, MAX_SUMMARY_SECS)?;
        range(
            "shutdown_grace_ms",
            self.shutdown_grace_ms,
            0,
            MAX_SHUTDOWN_GRACE_MS,
        )?;
        check_service_name(&self.service)?;
        self.params
            .check()
            .map_err(|e| ConfigError(format!("params.{e}")))?;
        Ok(())
    }

    /// The budget cap in ns.
    pub fn budget_ns(&self) -> u64 {
        (self.budget_ms * 1e6) as u64
    }

    /// Loads the weights file (if any) and builds the engine configuration.
    pub fn engine_config(&self) -> Result<EngineConfig, ConfigError> {
        let weights = match &self.weights_file {
            None => Weights::default(),
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| ConfigError(format!("weights_file {}: {e}", p.display())))?;
                Weights::from_json(&text)
                    .map_err(|e| ConfigError(format!("weights_file {}: {e}", p.display())))?
            }
        };
        Ok(EngineConfig {
            params: self.params,
            weights,
            threads: self.threads,
            margin_ns: self.margin_us * 1000,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_check_and_roundtrip() {
        let c = ServerConfig::default();
        c.check().unwrap();
        let text = toml::to_string(&c).unwrap();
        assert_eq!(ServerConfig::from_toml(&text).unwrap(), c);
    }

    #[test]
    fn partial_file_and_params() {
        let c = ServerConfig::from_toml(
            "service = \"x/y\"\nqueue_depth = 8\n[params]\nnum_samples = 50\n",
        )
        .unwrap();
        assert_eq!(c.service, "x/y");
        assert_eq!(c.queue_depth, 8);
        assert_eq!(c.params.num_samples, 50);
        assert_eq!(c.max_clients, 16);
    }

    #[test]
    fn unknown_keys_and_bad_values_fail() {
        assert!(ServerConfig::from_toml("nope = 1").is_err());
        let c = ServerConfig {
            queue_depth: 0,
            ..Default::default()
        };
        assert!(c.check().is_err());
        let c = ServerConfig {
            budget_ms: f64::NAN,
            ..Default::default()
        };
        assert!(c.check().is_err());
    }

    /// Every value the issue found harmful, and each range's edges.
    #[test]
    fn every_setting_is_bounded() {
        let ok = |c: ServerConfig| c.check().map(|_| ()).map_err(|e| e.0);
        let bad = |c: ServerConfig, key: &str| {
            let e = c.check().expect_err(key).0;
            assert!(e.contains(key), "{e:?} does not name {key}");
        };
        let d = ServerConfig::default;
        bad(
            ServerConfig {
                queue_depth: 100_000_000_000,
                ..d()
            },
            "queue_depth",
        );
        bad(
            ServerConfig {
                max_clients: 100_000_000,
                ..d()
            },
            "max_clients",
        );
        bad(
            ServerConfig {
                threads: 100_000_000,
                ..d()
            },
            "threads",
        );
        bad(
            ServerConfig {
                threads: 1000,
                ..d()
            },
            "threads",
        );
        bad(
            ServerConfig {
                margin_us: 1_000_000,
                ..d()
            },
            "margin_us",
        );
        bad(
            ServerConfig {
                status_period_ms: i64::MAX as u64,
                ..d()
            },
            "status_period_ms",
        );
        bad(
            ServerConfig {
                status_period_ms: 1,
                ..d()
            },
            "status_period_ms",
        );
        bad(
            ServerConfig {
                budget_ms: 1e9,
                ..d()
            },
            "budget_ms",
        );
        bad(
            ServerConfig {
                summary_secs: u64::MAX,
                ..d()
            },
            "summary_secs",
        );
        bad(
            ServerConfig {
                shutdown_grace_ms: u64::MAX,
                ..d()
            },
            "shutdown_grace_ms",
        );
        bad(
            ServerConfig {
                max_requests_per_client: 17,
                ..d()
            },
            "max_requests_per_client",
        );
        bad(
            ServerConfig {
                max_clients: 128,
                max_requests_per_client: 16,
                ..d()
            },
            "max_clients × max_requests_per_client",
        );
        bad(
            ServerConfig {
                service: String::new(),
                ..d()
            },
            "service",
        );
        bad(
            ServerConfig {
                service: "a".repeat(300),
                ..d()
            },
            "service",
        );
        // The edges themselves are accepted.
        ok(ServerConfig {
            threads: max_threads(),
            ..d()
        })
        .unwrap();
        ok(ServerConfig {
            max_clients: 128,
            max_requests_per_client: 4,
            ..d()
        })
        .unwrap();
        ok(ServerConfig {
            queue_depth: MAX_QUEUE_DEPTH,
            ..d()
        })
        .unwrap();
        ok(ServerConfig {
            margin_us: 50_000,
            ..d()
        })
        .unwrap();
        bad(
            ServerConfig {
                margin_us: 50_001,
                ..d()
            },
            "margin_us",
        );
        ok(ServerConfig {
            status_period_ms: 10,
            budget_ms: 60_000.0,
            ..d()
        })
        .unwrap();
    }
}
