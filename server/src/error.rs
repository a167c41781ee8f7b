//! Every way `plannerd` can fail, one kind per failure, and the one place
//! that maps them to exit codes ([`ServerError::exit_code`]).

use crate::config::ConfigError;
use std::path::PathBuf;

/// A boxed error source (iceoryx2's per-operation error types, client
/// errors) kept with its operation.
pub type Source = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Why a `plannerd` command failed.
#[derive(Debug)]
pub enum ServerError {
    /// The configuration (file, flags) cannot be used. Exit 2.
    Config(ConfigError),
    /// The weights file cannot be read or is not a weights file. Exit 2.
    Weights {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// The engine refused its configuration. Exit 2.
    Engine(rp_planner::ParamsError),
    /// The service already exists with limits or types this configuration
    /// cannot open (a peer or another daemon created it): serve another
    /// service name or stop the other process. Exit 2.
    Conflict(String),
    /// A scene file cannot be read or parsed. Exit 2.
    Scene {
        /// The file (or where the scene came from).
        path: String,
        /// What is wrong with it.
        problem: String,
    },
    /// The engine rejected the scene. Exit 2.
    SceneRejected(rp_proto::Rejection),
    /// A command-line value out of its range. Exit 2.
    Usage(String),
    /// SIGINT/SIGTERM arrived during start-up; nothing was served. Exit 0.
    Interrupted,
    /// An iceoryx2 operation (or a client call through it) failed. Exit 1.
    Ipc {
        /// The operation.
        what: &'static str,
        /// The error iceoryx2 (or the client) returned.
        source: Source,
    },
    /// Writing an output file or stdout failed. Exit 1.
    Output {
        /// The file (`-` for stdout).
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// `plannerd status` found no daemon, or it published nothing in time.
    /// Exit 3.
    NoDaemon {
        /// The service asked for.
        service: String,
        /// What was missing.
        problem: crate::status::StatusError,
    },
    /// Any other failure at run time (a thread that ended early). Exit 1.
    Runtime(String),
}

impl ServerError {
    /// The exit code of `plannerd` for this failure: 2 configuration, bad
    /// input and service conflicts, 0 a signal during start-up, 3 no
    /// daemon (`status`), 1 everything else.
    pub fn exit_code(&self) -> u8 {
        match self {
            ServerError::Config(_)
            | ServerError::Weights { .. }
            | ServerError::Engine(_)
            | ServerError::Conflict(_)
            | ServerError::Scene { .. }
            | ServerError::SceneRejected(_)
            | ServerError::Usage(_) => 2,
            ServerError::Interrupted => 0,
            ServerError::NoDaemon { .. } => 3,
            ServerError::Ipc { .. } | ServerError::Output { .. } | ServerError::Runtime(_) => 1,
        }
    }

    /// An iceoryx2 (or client) failure of operation `what`.
    pub fn ipc(what: &'static str, source: impl Into<Source>) -> ServerError {
        ServerError::Ipc {
            what,
            source: source.into(),
        }
    }
}

impl From<crate::config::WeightsError> for ServerError {
    fn from(e: crate::config::WeightsError) -> ServerError {
        match e {
            crate::config::WeightsError::File { path, problem, .. } => {
                ServerError::Weights { path, problem }
            }
            crate::config::WeightsError::Params(e) => ServerError::Engine(e),
        }
    }
}

impl std::fmt::Display for ServerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServerError::Config(e) => write!(f, "configuration: {e}"),
            ServerError::Weights { path, problem } => {
                write!(f, "weights_file {}: {problem}", path.display())
            }
            ServerError::Engine(e) => write!(f, "engine configuration: {e}"),
            ServerError::Conflict(m) => f.write_str(m),
            ServerError::Scene { path, problem } => write!(f, "scene {path}: {problem}"),
            ServerError::SceneRejected(r) => write!(f, "scene rejected: {r}"),
            ServerError::Usage(m) => f.write_str(m),
            ServerError::Interrupted => f.write_str("stopped by a signal during start-up"),
            ServerError::Ipc { what, source } => write!(f, "{what}: {source}"),
            ServerError::Output { path, source } => write!(f, "{path}: {source}"),
            ServerError::NoDaemon { service, problem } => write!(f, "{service}: {problem}"),
            ServerError::Runtime(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for ServerError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ServerError::Config(e) => Some(e),
            ServerError::Engine(e) => Some(e),
            ServerError::Ipc { source, .. } => Some(source.as_ref()),
            ServerError::Output { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl From<ConfigError> for ServerError {
    fn from(e: ConfigError) -> Self {
        ServerError::Config(e)
    }
}

/// An iceoryx2 error type (they implement `Debug` and `Display`; not all
/// are `std::error::Error`) as an error source.
#[derive(Debug)]
pub struct IpcFailure(pub String);

impl std::fmt::Display for IpcFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for IpcFailure {}

impl IpcFailure {
    /// Keeps `e`'s `Debug` form (iceoryx2's variant names say what failed).
    pub fn of(e: impl std::fmt::Debug) -> IpcFailure {
        IpcFailure(format!("{e:?}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes_by_kind() {
        let cfg = ConfigError::OutOfRange {
            key: "queue_depth",
            message: "x".into(),
        };
        assert_eq!(ServerError::from(cfg).exit_code(), 2);
        assert_eq!(
            ServerError::Weights {
                path: "w.json".into(),
                problem: "missing".into()
            }
            .exit_code(),
            2
        );
        assert_eq!(ServerError::Interrupted.exit_code(), 0);
        assert_eq!(
            ServerError::ipc("server port", IpcFailure("x".into())).exit_code(),
            1
        );
        assert_eq!(
            ServerError::NoDaemon {
                service: "a".into(),
                problem: crate::status::StatusError::NoDaemon
            }
            .exit_code(),
            3
        );
    }
}
