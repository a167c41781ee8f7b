//! Typed failures of connecting and planning.

use rp_proto::{field, reason, Rejection};

/// Why [`crate::PlannerClient::connect`] failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ConnectError {
    /// The service name is not a valid iceoryx2 service name. Fix the name.
    InvalidServiceName,
    /// No daemon serves this name (service missing or no server port).
    /// Start `plannerd serve --service NAME`, then connect again.
    DaemonAbsent,
    /// A service of that name exists with other wire types or another
    /// messaging pattern (version mismatch between client and daemon).
    Incompatible,
    /// iceoryx2 could not create the node, ports or event services
    /// (permissions, shared memory exhausted, ...).
    Resources,
    /// The service admits no more clients: `max_clients` client ports (or
    /// its node limit) are in use. Ports of dead processes are reclaimed
    /// before this is reported; live ones are held by their processes.
    /// Close a connection, raise the daemon's `max_clients`, or give the
    /// peer its own service.
    TooManyClients,
}

impl std::fmt::Display for ConnectError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            ConnectError::InvalidServiceName => "invalid service name",
            ConnectError::DaemonAbsent => "no plannerd serves this service",
            ConnectError::Incompatible => {
                "service exists with incompatible wire types (version mismatch?)"
            }
            ConnectError::Resources => "iceoryx2 could not create the client ports",
            ConnectError::TooManyClients => {
                "the service admits no more clients (max_clients ports in use by live processes)"
            }
        };
        f.write_str(s)
    }
}

impl std::error::Error for ConnectError {}

/// Why a plan request failed.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PlanError {
    /// No daemon is connected right now (not started, stopped, or dead and
    /// cleaned up). Retry later; the client reconnects by itself.
    DaemonAbsent,
    /// The daemon died (or disconnected) while the request was in flight.
    /// The request is lost; the next call reconnects.
    DaemonGone,
    /// No response within the timeout. The request may still be answered
    /// later; that late answer is discarded.
    Timeout,
    /// The daemon rejected the request; codes from `rp_proto::reason` and
    /// `rp_proto::field`.
    Rejected {
        /// Reason code (`rp_proto::reason`).
        reason: u16,
        /// Field code (`rp_proto::field`).
        field: u16,
        /// Element index of the field.
        index: u16,
    },
    /// The deadline had passed before the daemon could plan.
    Expired,
    /// The daemon could not plan (queue full, shutting down).
    Unavailable,
    /// The scene could not be written into a snapshot (checked locally,
    /// nothing was sent).
    InvalidScene(Rejection),
    /// Too many requests of this client are in flight (the service's
    /// `max_active_requests_per_client`); wait for one first.
    Busy,
    /// An unexpected iceoryx2 failure; the client reconnects on the next call.
    Ipc,
    /// Reconnecting failed: the service admits no more clients (see
    /// [`ConnectError::TooManyClients`]).
    TooManyClients,
    /// This client holds as many replies as iceoryx2 lets it borrow; drop
    /// one before receiving another. The connection stays up.
    TooManyHeldReplies,
}

impl PlanError {
    /// A `Rejected` error from a local [`Rejection`] (same codes).
    pub fn from_rejection(r: &Rejection) -> Self {
        PlanError::Rejected {
            reason: r.reason,
            field: r.field,
            index: r.index,
        }
    }
}

impl std::fmt::Display for PlanError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlanError::DaemonAbsent => f.write_str("no plannerd is connected"),
            PlanError::DaemonGone => f.write_str("plannerd died while the request was in flight"),
            PlanError::Timeout => f.write_str("no response within the timeout"),
            PlanError::Rejected {
                reason: r,
                field: fl,
                index,
            } => write!(
                f,
                "rejected: {} in {} (index {})",
                reason::name(*r),
                field::name(*fl),
                index
            ),
            PlanError::Expired => f.write_str("expired: the deadline passed before planning"),
            PlanError::Unavailable => f.write_str("plannerd could not plan (overload or shutdown)"),
            PlanError::InvalidScene(r) => write!(f, "invalid scene: {r}"),
            PlanError::Busy => f.write_str("too many requests in flight on this client"),
            PlanError::Ipc => f.write_str("iceoryx2 failure"),
            PlanError::TooManyClients => f.write_str(
                "cannot reconnect: the service admits no more clients (max_clients ports in use)",
            ),
            PlanError::TooManyHeldReplies => {
                f.write_str("too many replies held; drop one before receiving another")
            }
        }
    }
}

impl std::error::Error for PlanError {}
