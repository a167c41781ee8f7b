//! Daemon configuration: a TOML file (`--config`) overridden by flags.
//!
//! Keys (units and defaults):
//!
//! | key | unit | default | meaning |
//! |---|---|---|---|
//! | `service` | – | `rp/plan` | base iceoryx2 service name |
//! | `threads` | – | 1 | engine worker threads for one plan |
//! | `weights_file` | path | none (built-in) | unary weights JSON |
//! | `budget_ms` | ms | 100 | longest a request may be planned: deadline given to the engine = min(request deadline, start of planning + budget) |
//! | `margin_us` | µs | 200 | safety margin the engine keeps before every deadline |
//! | `max_clients` | – | 16 | client ports the service admits |
//! | `max_requests_per_client` | – | 4 | requests one client may have in flight |
//! | `queue_depth` | – | 64 | EDF queue slots (preallocated snapshots); a full queue answers `unavailable` |
//! | `spin` | bool | false | busy-poll instead of sleeping on the WaitSet (costs a core) |
//! | `echo` | bool | false | answer every request `echo` without planning |
//! | `status_period_ms` | ms | 500 | status topic publish period |
//! | `summary_secs` | s | 10 | info-level summary log period (0 = never) |
//! | `shutdown_grace_ms` | ms | 500 | on SIGTERM/SIGINT, in-flight requests are planned with their deadline clamped to now + grace |
//! | `[params]` | – | engine defaults | default model parameters (`rp_planner::ModelParams` keys) |

use rp_planner::{EngineConfig, ModelParams, Weights};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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

    /// Checks ranges (every limit ≥ 1, finite budget, ...).
    pub fn check(&self) -> Result<(), ConfigError> {
        let bad = |m: &str| Err(ConfigError(m.to_string()));
        if self.threads == 0 {
            return bad("threads must be >= 1");
        }
        if !(self.budget_ms.is_finite() && self.budget_ms > 0.0) {
            return bad("budget_ms must be finite and > 0");
        }
        if self.max_clients == 0 || self.max_requests_per_client == 0 || self.queue_depth == 0 {
            return bad("max_clients, max_requests_per_client and queue_depth must be >= 1");
        }
        if self.status_period_ms == 0 {
            return bad("status_period_ms must be >= 1");
        }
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
                    .map_err(|e| ConfigError(format!("{}: {e}", p.display())))?;
                Weights::from_json(&text)
                    .map_err(|e| ConfigError(format!("{}: {e}", p.display())))?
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
}
