//! Daemon configuration: a TOML file (`--config`) overridden by flags.
//!
//! The keys, their units, defaults and ranges are in `server/README.md`
//! (a test compares that table with [`ServerConfig::default`] and these
//! constants). The shared memory iceoryx2 preallocates grows with
//! `max_clients × max_requests_per_client` (about 0.6 MB per in-flight
//! slot, so the ceiling of 512 is ≈ 330 MB); the ranges keep every
//! accepted configuration within what one machine can honour. Any value
//! outside its range is a [`ConfigError`] (`plannerd` exits with code 2).

use rp_planner::{Engine, EngineConfig, ExplicitParams, ModelParams, Weights};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest `budget_ms`.
pub const MAX_BUDGET_MS: f64 = 60_000.0;
/// Largest `margin_us` (it is also capped at half the budget): 10 ms.
/// The margin is the time the engine keeps before each request's deadline
/// to send the answer, which takes microseconds; every request whose
/// deadline is nearer than the margin gets only the cheapest fallback plan
/// (a hard stop), so a margin of tens of milliseconds would degrade the
/// usual 50–100 ms requests.
pub const MAX_MARGIN_US: u64 = 10_000;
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

/// The cores this process may use (`std::thread::available_parallelism`,
/// which honours CPU affinity and cgroup quotas; 1 when unknown).
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Largest `threads`: max(4, 2 × the cores this process may use).
pub fn max_threads() -> usize {
    (2 * available_cores()).max(4)
}

/// Most threads the `threads` default takes, however many cores there are:
/// one plan's parallel parts (sampling, edge energies, LBP blocks) stop
/// gaining beyond a few workers, and a daemon should not claim a large
/// machine by default.
pub const DEFAULT_THREADS_CAP: usize = 8;

/// Default `threads`: the available cores, at most [`DEFAULT_THREADS_CAP`].
pub fn default_threads() -> usize {
    available_cores().clamp(1, DEFAULT_THREADS_CAP)
}

/// Default `budget_ms`. Large enough that a request's own deadline decides
/// how far planning goes for deadlines up to a second: the bench scene
/// with N = 32 actors and K = 100 samples reaches stage 2 within a 500 ms
/// deadline on two cores (server/README.md has the command).
pub const DEFAULT_BUDGET_MS: f64 = 1000.0;

/// `v` for a message: as written when it is short, else in scientific
/// notation with 6 significant digits (`1e300`, not 301 digits).
pub fn short_number(v: f64) -> String {
    let plain = format!("{v}");
    if plain.len() <= 16 {
        return plain;
    }
    let sci = format!("{v:.5e}");
    match sci.split_once('e') {
        Some((mantissa, exp)) if mantissa.contains('.') => {
            format!(
                "{}e{exp}",
                mantissa.trim_end_matches('0').trim_end_matches('.')
            )
        }
        _ => sci,
    }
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
            return Err(ConfigError::ServiceName {
                service: service.to_string(),
                problem: format!("{n:?}: {e:?}"),
            });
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
    /// Default model parameters. γ, w_s and λ_c that the weights file
    /// carries replace these (they are part of that model), except those
    /// the TOML file's `[params]` sets, which win over the weights' (see
    /// [`ServerConfig::params_explicit`]).
    pub params: ModelParams,
    /// Which of γ, w_s and λ_c the parsed TOML's `[params]` set itself:
    /// those are the daemon's defaults even when the weights carry their
    /// own. Not a key (filled by [`ServerConfig::from_toml`]).
    #[serde(skip)]
    pub params_explicit: ExplicitParams,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            service: rp_proto::names::DEFAULT_SERVICE.to_string(),
            threads: default_threads(),
            weights_file: None,
            budget_ms: DEFAULT_BUDGET_MS,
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
            params_explicit: ExplicitParams::default(),
        }
    }
}

/// A configuration that cannot be used; every kind names the key.
#[derive(Debug)]
pub enum ConfigError {
    /// The configuration file cannot be read.
    Read {
        /// The file.
        path: PathBuf,
        /// The error reading it.
        source: std::io::Error,
    },
    /// The TOML is malformed, has an unknown key or a value of the wrong type.
    Parse(toml::de::Error),
    /// A setting is outside its range.
    OutOfRange {
        /// The key (or keys, for a product of two).
        key: &'static str,
        /// Its value and the range it must be in.
        message: String,
    },
    /// `service` (or a name derived from it) is not a valid iceoryx2
    /// service name.
    ServiceName {
        /// The configured base name.
        service: String,
        /// The derived name and iceoryx2's reason.
        problem: String,
    },
    /// A `[params]` value is invalid.
    Params(rp_planner::ParamsError),
}

impl ConfigError {
    /// The key the error is about (`params.<field>` for model parameters).
    pub fn key(&self) -> String {
        match self {
            ConfigError::Read { .. } | ConfigError::Parse(_) => "config".into(),
            ConfigError::OutOfRange { key, .. } => (*key).into(),
            ConfigError::ServiceName { .. } => "service".into(),
            ConfigError::Params(e) => format!("params.{}", e.field),
        }
    }
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConfigError::Read { path, source } => write!(f, "{}: {source}", path.display()),
            ConfigError::Parse(e) => write!(f, "config: {e}"),
            ConfigError::OutOfRange { message, .. } => f.write_str(message),
            ConfigError::ServiceName { service, problem } => write!(
                f,
                "service = {service:?} is not a valid iceoryx2 service name ({problem})"
            ),
            ConfigError::Params(e) => write!(f, "params.{e}"),
        }
    }
}

impl std::error::Error for ConfigError {}

impl ServerConfig {
    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<ServerConfig, ConfigError> {
        let mut c: ServerConfig = toml::from_str(text).map_err(ConfigError::Parse)?;
        let table: toml::Table = toml::from_str(text).map_err(ConfigError::Parse)?;
        if let Some(p) = table.get("params") {
            // A TOML table is a JSON object of the same keys.
            let p = serde_json::to_value(p).unwrap_or_default();
            c.params_explicit = ExplicitParams::of_params(&p);
        }
        Ok(c)
    }

    /// Reads and parses a TOML file.
    pub fn from_file(path: &Path) -> Result<ServerConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text)
    }

    /// Checks every setting against its documented range (module docs)
    /// and the service name against iceoryx2's rules. Does not read files;
    /// [`ServerConfig::engine_config`] loads the weights.
    pub fn check(&self) -> Result<(), ConfigError> {
        fn range<T: PartialOrd + std::fmt::Display>(
            key: &'static str,
            v: T,
            lo: T,
            hi: T,
        ) -> Result<(), ConfigError> {
            if v < lo || v > hi {
                return Err(ConfigError::OutOfRange {
                    key,
                    message: format!("{key} = {v} is out of range: must be {lo} ..= {hi}"),
                });
            }
            Ok(())
        }
        range("threads", self.threads, 1, max_threads())?;
        if !(self.budget_ms.is_finite() && self.budget_ms > 0.0 && self.budget_ms <= MAX_BUDGET_MS)
        {
            return Err(ConfigError::OutOfRange {
                key: "budget_ms",
                message: format!(
                    "budget_ms = {} is out of range: must be > 0 and <= {MAX_BUDGET_MS}",
                    short_number(self.budget_ms)
                ),
            });
        }
        let margin_cap = ((self.budget_ms * 500.0) as u64).min(MAX_MARGIN_US);
        if self.margin_us > margin_cap {
            return Err(ConfigError::OutOfRange {
                key: "margin_us",
                message: format!(
                    "margin_us = {} is out of range: must be <= {margin_cap} (at most {MAX_MARGIN_US}, and half of budget_ms = {}); every request with a deadline nearer than the margin is answered expired",
                    self.margin_us, short_number(self.budget_ms)
                ),
            });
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
            return Err(ConfigError::OutOfRange {
                key: "max_clients × max_requests_per_client",
                message: format!(
                    "max_clients × max_requests_per_client = {} × {} = {slots} is out of range: must be <= {MAX_IN_FLIGHT} (each in-flight slot preallocates shared memory)",
                    self.max_clients, self.max_requests_per_client
                ),
            });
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
        self.params.check().map_err(ConfigError::Params)?;
        Ok(())
    }

    /// The budget cap in ns.
    pub fn budget_ns(&self) -> u64 {
        (self.budget_ms * 1e6) as u64
    }

    /// Loads the weights file (if any) and builds the engine configuration.
    /// A weights file that cannot be read or parsed is
    /// [`ServerError::Weights`](crate::ServerError::Weights).
    pub fn engine_config(&self) -> Result<EngineConfig, crate::ServerError> {
        self.try_engine_config().map_err(Into::into)
    }

    fn try_engine_config(&self) -> Result<EngineConfig, WeightsError> {
        let weights = match &self.weights_file {
            None => Weights::default(),
            Some(p) => load_weights(p)?,
        };
        Ok(EngineConfig {
            params: self.params,
            explicit: self.params_explicit,
            weights,
            threads: self.threads,
            margin_ns: self.margin_us * 1000,
        })
    }

    /// The engine as `plannerd serve` builds it at start-up: the weights
    /// file (if any) read, parsed and checked ([`load_weights`]), γ / w_s /
    /// λ_c it carries put in where `[params]` did not set them, and the
    /// resulting model parameters checked (`rp_planner::Engine::new`). A
    /// reload on SIGHUP builds its engine here too, so a file is accepted
    /// then exactly when it would be at start-up.
    pub fn build_engine(&self) -> Result<Engine, WeightsError> {
        let c = self.try_engine_config()?;
        Engine::new(c).map_err(|e| match &self.weights_file {
            // With a file, the model it makes is what failed its check
            // (`[params]` itself passed `check`); a worker pool that could
            // not be started is no fault of the file.
            Some(p) if e.field != "threads" => WeightsError::File {
                path: p.clone(),
                kind: rp_proto::weights_error::INVALID,
                problem: format!("params.{e} (with the file's gamma / w_s / lambda_c)"),
            },
            _ => WeightsError::Params(e),
        })
    }
}

/// Why the engine's weights cannot be used.
#[derive(Debug)]
pub enum WeightsError {
    /// The weights file cannot be used.
    File {
        /// The file.
        path: PathBuf,
        /// What kind of problem (`rp_proto::weights_error`).
        kind: u8,
        /// What is wrong with it.
        problem: String,
    },
    /// The model parameters fail their check with the built-in weights,
    /// or the engine's worker pool cannot be started.
    Params(rp_planner::ParamsError),
}

impl WeightsError {
    /// What is wrong, without the file's name.
    pub fn problem(&self) -> String {
        match self {
            WeightsError::File { problem, .. } => problem.clone(),
            WeightsError::Params(e) => e.to_string(),
        }
    }

    /// The kind of problem (`rp_proto::weights_error`; a failed parameter
    /// check is `INVALID`).
    pub fn kind(&self) -> u8 {
        match self {
            WeightsError::File { kind, .. } => *kind,
            WeightsError::Params(_) => rp_proto::weights_error::INVALID,
        }
    }
}

impl std::fmt::Display for WeightsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WeightsError::File { path, problem, .. } => {
                write!(f, "weights_file {}: {problem}", path.display())
            }
            WeightsError::Params(e) => write!(f, "engine configuration: {e}"),
        }
    }
}

impl std::error::Error for WeightsError {}

/// Reads, parses and checks a weights file (`rp_planner::Weights::from_json`).
pub fn load_weights(path: &Path) -> Result<Weights, WeightsError> {
    use rp_proto::weights_error::{INVALID, UNPARSABLE, UNREADABLE};
    let bad = |kind: u8, problem: String| WeightsError::File {
        path: path.to_path_buf(),
        kind,
        problem,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(UNREADABLE, e.to_string()))?;
    Weights::from_json(&text).map_err(|e| {
        // `from_json` names the JSON as a whole ("weights") or the version
        // when the file is not one it reads, and the section of a value
        // out of range otherwise.
        let kind = match e.field {
            "weights" | "version" => UNPARSABLE,
            _ => INVALID,
        };
        bad(kind, e.to_string())
    })
}

/// Fingerprint of a set of weights: FNV-1a (64 bit) of their canonical
/// JSON, so equal values give equal fingerprints however a file spells
/// them (`DaemonStatus::weights_fingerprint`).
pub fn weights_fingerprint(w: &Weights) -> u64 {
    let text = serde_json::to_string(w).expect("weights serialise");
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_check_and_roundtrip() {
        let c = ServerConfig::default();
        c.check().unwrap();
        let text = toml::to_string(&c).unwrap();
        // The text spells out every key, `[params.model] gamma`, `w_s` and `[params.objective]`
        // `lambda_c` included, so read back it pins them over the weights'.
        let back = ServerConfig::from_toml(&text).unwrap();
        let all = ExplicitParams {
            gamma: true,
            w_s: true,
            lambda_c: true,
        };
        assert_eq!(back.params_explicit, all);
        assert_eq!(
            back,
            ServerConfig {
                params_explicit: all,
                ..c
            }
        );
    }

    /// The daemon plans with the weights' λ_c unless `[params]` sets one.
    #[test]
    fn lambda_c_follows_the_weights_unless_the_file_sets_it() {
        let weights = rp_planner::Weights::default();
        let carried = weights.lambda_c.expect("the built-in weights carry λ_c");
        assert_ne!(carried, ModelParams::default().objective.lambda_c);
        let engine_lambda_c = |c: &ServerConfig| {
            let e = rp_planner::Engine::new(c.engine_config().unwrap()).unwrap();
            e.config().params.objective.lambda_c
        };
        let c = ServerConfig::from_toml("[params.model]\nnum_samples = 50\n").unwrap();
        assert_eq!(c.params_explicit, ExplicitParams::default());
        assert_eq!(engine_lambda_c(&c), carried);
        assert_eq!(engine_lambda_c(&ServerConfig::default()), carried);
        let c = ServerConfig::from_toml("[params.objective]\nlambda_c = 3.5\n").unwrap();
        assert!(c.params_explicit.lambda_c);
        assert_eq!(engine_lambda_c(&c), 3.5);
        // Given at the engine's own default value it still wins.
        let c = ServerConfig::from_toml("[params.objective]\nlambda_c = 1.0\n").unwrap();
        assert_eq!(engine_lambda_c(&c), 1.0);
    }

    /// The same rule for γ: the learned weights carry their fitted γ, and a
    /// `[params.model] gamma` the file writes is the one the daemon plans with.
    #[test]
    fn gamma_follows_the_weights_unless_the_file_sets_it() {
        let carried = rp_planner::Weights::default()
            .interaction
            .gamma
            .expect("the built-in weights carry γ");
        let engine_gamma = |c: &ServerConfig| {
            let e = rp_planner::Engine::new(c.engine_config().unwrap()).unwrap();
            e.config().params.model.gamma
        };
        assert_eq!(engine_gamma(&ServerConfig::default()), carried);
        let c = ServerConfig::from_toml("[params.objective]\nlambda_c = 2.0\n").unwrap();
        assert_eq!(engine_gamma(&c), carried);
        let c = ServerConfig::from_toml("[params.model]\ngamma = 50.0\n").unwrap();
        assert_eq!(engine_gamma(&c), 50.0);
        assert_ne!(carried, 50.0);
    }

    /// What a SIGHUP reload builds is what start-up builds: the file's
    /// γ and λ_c are the model's unless `[params]` sets them, and a file
    /// that cannot be used says which kind of problem it has.
    #[test]
    fn build_engine_reads_the_weights_file_by_the_start_up_rules() {
        use rp_proto::weights_error::{INVALID, UNPARSABLE, UNREADABLE};
        let dir = std::env::temp_dir().join(format!("rp-build-engine-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("w.json");
        let mut w = Weights {
            lambda_c: Some(40.0),
            ..Weights::default()
        };
        w.interaction.gamma = Some(33.0);
        std::fs::write(&file, serde_json::to_string(&w).unwrap()).unwrap();
        let params = |c: &ServerConfig| {
            let p = c.build_engine().unwrap().config().params;
            (p.objective.lambda_c, p.model.gamma)
        };
        let c = ServerConfig {
            weights_file: Some(file.clone()),
            ..ServerConfig::default()
        };
        assert_eq!(params(&c), (40.0, 33.0));
        let c = ServerConfig::from_toml(&format!(
            "weights_file = {:?}\n[params.objective]\nlambda_c = 3.5\n",
            file.display().to_string()
        ))
        .unwrap();
        assert_eq!(params(&c), (3.5, 33.0));
        let kind = |text: Option<&str>| {
            match text {
                Some(t) => std::fs::write(&file, t).unwrap(),
                None => {
                    let _ = std::fs::remove_file(&file);
                }
            }
            let e = c.build_engine().map(|_| ()).unwrap_err();
            assert!(e.to_string().contains(&file.display().to_string()), "{e}");
            assert!(!e.problem().contains("w.json"), "{}", e.problem());
            e.kind()
        };
        let mut negative = serde_json::to_value(w).unwrap();
        negative["pedestrian"]["jerk"] = serde_json::json!(-0.5);
        assert_eq!(kind(Some(&negative.to_string())), INVALID);
        assert_eq!(kind(Some("{\"version\": 2")), UNPARSABLE);
        assert_eq!(kind(Some("{\"version\": 7}")), UNPARSABLE);
        assert_eq!(kind(None), UNREADABLE);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_fingerprint_follows_the_values_not_the_spelling() {
        let w = Weights::default();
        let pretty = Weights::from_json(&serde_json::to_string_pretty(&w).unwrap()).unwrap();
        assert_eq!(weights_fingerprint(&w), weights_fingerprint(&pretty));
        let mut other = w;
        other.ego.accel *= 2.0;
        assert_ne!(weights_fingerprint(&w), weights_fingerprint(&other));
    }

    /// `lambda_d` was removed (the objective has no actor–actor term): a
    /// file that still sets it is refused by a message naming it.
    #[test]
    fn removed_lambda_d_is_refused_by_name() {
        let e = ServerConfig::from_toml("[params]\nlambda_d = 0.5\n").unwrap_err();
        assert!(matches!(e, ConfigError::Parse(_)), "{e:?}");
        assert!(e.to_string().contains("lambda_d"), "{e}");
    }

    /// Model parameters live in their groups (`[params.model]`,
    /// `[params.objective]`, `[params.map]`, `[params.lbp]`, ...): a key
    /// written directly under `[params]` is refused by name.
    #[test]
    fn ungrouped_params_are_refused_by_name() {
        let e = ServerConfig::from_toml("[params]\ngamma = 50.0\n").unwrap_err();
        assert!(matches!(e, ConfigError::Parse(_)), "{e:?}");
        assert!(e.to_string().contains("gamma"), "{e}");
        let c = ServerConfig::from_toml("[params]\nmode = 1\n[params.lbp]\ndamping = 0.3\n");
        assert_eq!(c.unwrap().params.lbp.damping, 0.3);
    }

    #[test]
    fn partial_file_and_params() {
        let c = ServerConfig::from_toml(
            "service = \"x/y\"\nqueue_depth = 8\n[params.model]\nnum_samples = 50\n",
        )
        .unwrap();
        assert_eq!(c.service, "x/y");
        assert_eq!(c.queue_depth, 8);
        assert_eq!(c.params.model.num_samples, 50);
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

    /// Every value known to be harmful (docs/reliability.md, F7), and each
    /// range's edges.
    #[test]
    fn every_setting_is_bounded() {
        let ok = |c: ServerConfig| c.check().map(|_| ()).map_err(|e| e.to_string());
        let bad = |c: ServerConfig, key: &str| {
            let e = c.check().expect_err(key);
            assert_eq!(e.key(), key, "{e}");
            assert!(e.to_string().contains(key), "{e} does not name {key}");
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
        // A huge budget is echoed briefly, not as 301 digits.
        let e = ServerConfig {
            budget_ms: 1e300,
            ..d()
        }
        .check()
        .unwrap_err()
        .to_string();
        assert!(e.contains("budget_ms = 1e300 is out of range"), "{e}");
        assert!(e.len() < 120, "{e}");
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
            margin_us: MAX_MARGIN_US,
            budget_ms: 100.0,
            ..d()
        })
        .unwrap();
        // A margin that expires every request of 100 ms or less.
        bad(
            ServerConfig {
                margin_us: 100_000,
                ..d()
            },
            "margin_us",
        );
        bad(
            ServerConfig {
                margin_us: MAX_MARGIN_US + 1,
                ..d()
            },
            "margin_us",
        );
        bad(
            ServerConfig {
                margin_us: 5_001,
                budget_ms: 10.0,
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
