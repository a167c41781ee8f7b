//! The daemon: iceoryx2 ports on one IPC thread, an EDF queue of validated
//! snapshot copies, and the engine (which owns its worker pool).
//!
//! Request path (no allocation in our code after warm-up, no serialisation,
//! one copy of the snapshot):
//!
//! 1. the daemon sleeps on the request event's listener until a client
//!    notifies (or `--spin` polls);
//! 2. every received request is copied once out of shared memory into a
//!    preallocated queue slot and validated there, in the same pass
//!    (`rp_proto::copy_validated`); invalid → `rejected`,
//!    echo → `echo`, past its deadline → `expired`, queue full →
//!    `unavailable`, all answered at once; the rest is queued by deadline;
//! 3. the earliest deadline is planned (for at most `budget_ms` from the
//!    start of planning) straight into a response loaned in shared memory,
//!    sent, and the client's listener is notified; at the engine's
//!    preemption points arrivals are taken in (step 2), and a queued
//!    request with an earlier deadline that would otherwise miss it makes
//!    the current plan stop with its last complete stage;
//! 4. back to 2 before sleeping.

use crate::config::{weights_fingerprint, ConfigError, ServerConfig};
use crate::error::{IpcFailure, ServerError};
use crate::queue::EdfQueue;
use crate::recorder::Recorder;
use crate::status::{DaemonStatus, Stats};
use crate::streams::Streams;
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::builder::request_response::RequestResponseOpenOrCreateError;
use iceoryx2::service::port_factory::server::ServerCreateError;
use iceoryx2::service::port_factory::{event, publish_subscribe, request_response};
use iceoryx2_bb_posix::signal::SignalHandler;
use rp_planner::{Engine, Request};
use rp_proto::names;
use rp_proto::{
    copy_validated, flags, mode, monotonic_ns, status, stop_reason, timing, PlanResponse,
    SceneHeader, SceneSnapshot, StatusText,
};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tracing::{debug, info, warn};

type ActiveReq = ActiveRequest<ipc::Service, SceneSnapshot, (), PlanResponse, ()>;
type RrServer = Server<ipc::Service, SceneSnapshot, (), PlanResponse, ()>;

/// Idle polls between housekeeping rounds in spin mode (a poll is ~0.1 µs,
/// so stop requests and status periods are seen within ~30 µs).
const SPIN_HOUSEKEEPING: u32 = 256;

/// Time a preempted plan is given, beyond its estimated wind-down, to
/// reach its next preemption point and answer: the longest stretch between
/// two points is the sampling pass or set-up and stage 0, ~20 ms on the
/// largest scenes on a loaded 2-core machine (docs/history/engine.md, "Deadlines").
const PREEMPT_SLACK_NS: u64 = 20_000_000;

/// Longest a new engine's warm-up after a weights reload plans (less when
/// `budget_ms` is less; cut as soon as a request waits).
const WARM_UP_MAX: Duration = Duration::from_millis(200);

/// How often the daemon hands its last status sample (the topic's history)
/// to subscribers that connected since: `plannerd status` then reads one
/// within this time, however long `status_period_ms` is.
const STATUS_CONNECT_PERIOD: Duration = Duration::from_millis(100);

fn err<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> ServerError {
    move |e| ServerError::ipc(what, IpcFailure::of(e))
}

fn sname(s: &str) -> Result<ServiceName, ServerError> {
    ServiceName::new(s).map_err(|e| {
        ServerError::Config(ConfigError::ServiceName {
            service: s.to_string(),
            problem: format!("{e:?}"),
        })
    })
}

fn interrupted() -> Result<(), ServerError> {
    if SignalHandler::termination_requested() {
        return Err(ServerError::Interrupted);
    }
    Ok(())
}

/// Maps a failure to open an existing service whose limits or types differ
/// from ours to a [`ServerError::Conflict`] naming both.
fn conflict(
    what: &'static str,
    service: &str,
    error: &dyn std::fmt::Debug,
    existing: Option<String>,
    ours: String,
) -> ServerError {
    let name = format!("{error:?}");
    if !(name.starts_with("DoesNotSupport") || name.starts_with("Incompatible")) {
        return ServerError::ipc(
            what,
            IpcFailure(format!("cannot open the service {service:?}: {name}")),
        );
    }
    ServerError::Conflict(format!(
            "the {what} service {service:?} already exists with settings this daemon cannot use ({error:?}); \
             it has {} but this configuration needs {ours}. Another process created it \
             (a peer, or a plannerd with other limits): stop it, or serve another --service name",
        existing.unwrap_or_else(|| "settings it did not disclose (it could not be read)".into())
    ))
}

/// How long start-up waits for a dead daemon's resources to be removed
/// (by this process or by another node that is already cleaning them).
const CLEANUP_WAIT: Duration = Duration::from_secs(3);

/// Start-up waits in steps this long, checking for SIGINT/SIGTERM between.
const CLEANUP_STEP: Duration = Duration::from_millis(100);

/// Creates the service's single server port. A slot still held by a dead
/// daemon is freed by dead-node cleanup, which may be running in another
/// process; retry for [`CLEANUP_WAIT`] before reporting a live rival.
fn create_server(
    node: &Node<ipc::Service>,
    rr: &request_response::PortFactory<ipc::Service, SceneSnapshot, (), PlanResponse, ()>,
    service: &str,
) -> Result<RrServer, ServerError> {
    let start = std::time::Instant::now();
    loop {
        match rr
            .server_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
        {
            Ok(s) => return Ok(s),
            Err(ServerCreateError::ExceedsMaxSupportedServers)
                if start.elapsed() < CLEANUP_WAIT =>
            {
                interrupted()?;
                node.blocking_cleanup_dead_nodes(CLEANUP_STEP);
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => {
                return Err(ServerError::ipc(
                    "server port",
                    IpcFailure(format!("{e:?}; is another plannerd serving {service:?}?")),
                ))
            }
        }
    }
}

/// The limits of an existing request-response service, for messages.
/// The static settings of an existing event or publish-subscribe service
/// named `name`, for a conflict message (`None` if it cannot be read).
fn describe_existing(name: &str, pattern: MessagingPattern) -> Option<String> {
    use iceoryx2::service::Service as _;
    let name = ServiceName::new(name).ok()?;
    let details = ipc::Service::details(&name, Config::global_config(), pattern).ok()??;
    let c = &details.static_details;
    Some(match pattern {
        MessagingPattern::Event => {
            let e = c.event();
            format!(
                "max_notifiers = {}, max_listeners = {}, max_nodes = {}",
                e.max_notifiers(),
                e.max_listeners(),
                e.max_nodes()
            )
        }
        MessagingPattern::PublishSubscribe => {
            let p = c.publish_subscribe();
            format!(
                "type {}, max_publishers = {}, max_subscribers = {}, history_size = {}, subscriber_max_buffer_size = {}",
                p.message_type_details().payload.type_name(),
                p.max_publishers(),
                p.max_subscribers(),
                p.history_size(),
                p.subscriber_max_buffer_size()
            )
        }
        _ => return None,
    })
}

fn describe_rr(node: &Node<ipc::Service>, service: &str) -> Option<String> {
    let name = ServiceName::new(&names::request_response(service)).ok()?;
    let rr = node
        .service_builder(&name)
        .request_response::<SceneSnapshot, PlanResponse>()
        .open()
        .ok()?;
    let c = rr.static_config();
    Some(format!(
        "max_clients = {}, max_active_requests_per_client = {}, max_nodes = {}, max_servers = {}",
        c.max_clients(),
        c.max_active_requests_per_client(),
        c.max_nodes(),
        c.max_servers()
    ))
}

/// SIGHUP, seen as a flag that its handler sets (signal-hook's: the handler
/// only stores to an atomic, which is async-signal-safe).
///
/// Not iceoryx2's `SignalHandler`: it tracks SIGINT/SIGTERM only (SIGHUP
/// keeps its default action and would end the process), and a callback
/// registered with it runs inside the handler after taking the handler's
/// process-wide mutex, the one `termination_requested` takes on this
/// thread (a SIGHUP landing there would deadlock), and after overwriting
/// the one last signal it keeps (a SIGTERM just before would be lost).
/// Unregistered on drop (SIGHUP is then ignored).
struct HangupFlag {
    raised: Arc<AtomicBool>,
    id: signal_hook::SigId,
}

impl HangupFlag {
    fn register() -> Result<HangupFlag, ServerError> {
        let raised = Arc::new(AtomicBool::new(false));
        let id = signal_hook::flag::register(signal_hook::consts::SIGHUP, raised.clone())
            .map_err(|e| ServerError::Runtime(format!("cannot handle SIGHUP: {e}")))?;
        Ok(HangupFlag { raised, id })
    }

    /// Whether SIGHUP arrived since the last call (it then counts once,
    /// however often it arrived).
    fn take(&self) -> bool {
        self.raised.swap(false, Ordering::Relaxed)
    }
}

impl Drop for HangupFlag {
    fn drop(&mut self) {
        signal_hook::low_level::unregister(self.id);
    }
}

/// Lets another thread stop a running daemon (used by `plannerd demo`).
#[derive(Clone)]
pub struct StopHandle {
    flag: Arc<AtomicBool>,
    service: String,
}

impl StopHandle {
    /// Asks the daemon to shut down as on SIGTERM and wakes it.
    pub fn stop(&self) {
        self.flag.store(true, Ordering::SeqCst);
        if let Ok(node) = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
        {
            if let Ok(name) = ServiceName::new(&names::request_event(&self.service)) {
                if let Ok(ev) = node.service_builder(&name).event().open() {
                    if let Ok(n) = ev.notifier_builder().create() {
                        let _ = n.notify();
                    }
                }
            }
        }
    }
}

/// A client's response event service and our notifier on it.
type ClientEvent = (event::PortFactory<ipc::Service>, Notifier<ipc::Service>);

/// Per-client response notifiers, opened on a client's first response.
struct ClientNotifiers {
    service: String,
    cap: usize,
    map: HashMap<u128, Option<ClientEvent>>,
}

impl ClientNotifiers {
    /// Wakes the client `origin`. `connected` says whether its request port
    /// is still connected: a connected client without a listener is a
    /// spinning one (it creates none, so this notify costs no syscall) and
    /// keeps its entry; a gone client's entry is dropped.
    fn notify(&mut self, node: &Node<ipc::Service>, origin: UniqueClientId, connected: bool) {
        let key = origin.value();
        if !self.map.contains_key(&key) {
            if self.map.len() >= self.cap {
                // Entries of clients that left are only found by notifying;
                // rebuilding lazily keeps the map bounded.
                self.map.clear();
            }
            let opened = ServiceName::new(&names::client_event(&self.service, key))
                .ok()
                .and_then(|n| node.service_builder(&n).event().open().ok())
                .and_then(|ev| ev.notifier_builder().create().ok().map(|n| (ev, n)));
            self.map.insert(key, opened);
        }
        if let Some(Some((_, n))) = self.map.get(&key) {
            match n.notify() {
                Ok(0) if connected => {}
                Ok(0) | Err(_) => {
                    self.map.remove(&key);
                }
                Ok(_) => {}
            }
        }
    }
}

/// Per-process share of the EDF queue: requests of one process (all its
/// client ports together) beyond `share` queued at once are answered
/// `unavailable` at once, so no peer can occupy the whole queue.
struct ProcessShare {
    share: usize,
    /// Client port id → owner key (pid of the port's node, or the port id
    /// when unknown).
    owner_of: HashMap<u128, u128>,
    /// Owner key → requests queued now.
    queued: HashMap<u128, usize>,
    cap: usize,
}

impl ProcessShare {
    fn owner(&mut self, client: UniqueClientId, rr: &RrFactory) -> u128 {
        let key = client.value();
        if let Some(&o) = self.owner_of.get(&key) {
            return o;
        }
        if self.owner_of.len() + rr.static_config().max_clients() > self.cap {
            self.owner_of.clear();
        }
        let map = &mut self.owner_of;
        rr.dynamic_config().list_clients(|c| {
            let owner = c
                .node_id
                .pid::<ipc::Service>()
                .map(|p| p.value() as u128)
                .unwrap_or(c.client_id.value());
            map.insert(c.client_id.value(), owner);
            CallbackProgression::Continue
        });
        *self.owner_of.entry(key).or_insert(key)
    }

    /// Takes a queue place for `owner`, or `false` when its share is used.
    fn admit(&mut self, owner: u128) -> bool {
        if self.queued.len() >= self.cap {
            self.queued.retain(|_, n| *n > 0);
        }
        let n = self.queued.entry(owner).or_insert(0);
        if *n >= self.share {
            return false;
        }
        *n += 1;
        true
    }

    fn leave(&mut self, owner: u128) {
        if let Some(n) = self.queued.get_mut(&owner) {
            *n = n.saturating_sub(1);
        }
    }
}

type RrFactory = request_response::PortFactory<ipc::Service, SceneSnapshot, (), PlanResponse, ()>;

/// The running daemon.
pub struct Daemon {
    cfg: ServerConfig,
    /// The engine; out of its place while it plans (the preemption hook
    /// then has the rest of the daemon).
    engine: Option<Engine>,
    /// The snapshot being planned, swapped out of its queue slot so that
    /// the slot is free for arrivals during the plan.
    current: Option<Box<SceneSnapshot>>,
    margin_ns: u64,
    queue: EdfQueue<ActiveReq>,
    stats: Stats,
    notifiers: ClientNotifiers,
    shares: ProcessShare,
    recorder: Option<Recorder>,
    /// Per-client online calibration; out of its place while a plan uses it.
    streams: Streams,
    // Ports before their services, services before the node.
    status_pub: Publisher<ipc::Service, DaemonStatus, ()>,
    server: RrServer,
    listener: Option<Listener<ipc::Service>>,
    _status_svc: publish_subscribe::PortFactory<ipc::Service, DaemonStatus, ()>,
    _req_event: event::PortFactory<ipc::Service>,
    _rr: request_response::PortFactory<ipc::Service, SceneSnapshot, (), PlanResponse, ()>,
    node: Node<ipc::Service>,
    stop: Arc<AtomicBool>,
    shutdown: bool,
    budget_ns: u64,
    /// SIGHUP: reload the weights file.
    hangup: HangupFlag,
    /// `current` holds the last request planned (a new engine's warm-up).
    warm_snapshot: bool,
    /// Stage skips of the engines replaced by reloads (less their
    /// replacements' warm-up skips), added to the engine's own counts.
    skips_base: (u64, u64),
}

/// What to answer without planning.
#[derive(Clone, Copy)]
enum Quick {
    Rejected(rp_proto::Rejection),
    Expired,
    Echo,
    Unavailable,
}

impl Daemon {
    /// Cleans up resources of dead nodes, creates (or reopens) the services
    /// and ports, and builds the engine.
    pub fn new(cfg: ServerConfig) -> Result<Daemon, ServerError> {
        // Register iceoryx2's SIGINT/SIGTERM handler before anything can
        // block, and ours for SIGHUP (a reload asked for during start-up is
        // done once serving).
        let _ = SignalHandler::termination_requested();
        let hangup = HangupFlag::register()?;
        cfg.check()?;
        let engine = cfg.build_engine()?;
        let recorder = match &cfg.record_dir {
            Some(dir) => Some(Recorder::start(dir).map_err(|message| {
                ServerError::Config(crate::config::ConfigError::OutOfRange {
                    key: "record_dir",
                    message,
                })
            })?),
            None => None,
        };
        interrupted()?;

        let node = NodeBuilder::new()
            .name(&"plannerd".try_into().map_err(err("node name"))?)
            .create::<ipc::Service>()
            .map_err(err("iceoryx2 node"))?;
        // Blocking: a dead daemon's resources may be being removed by another
        // process right now (every node cleans up), and its server port holds
        // the service's only server slot until that finishes. In steps, so
        // SIGTERM is honoured.
        let t0 = std::time::Instant::now();
        let mut cleanups = 0;
        let failed = loop {
            interrupted()?;
            let c = node.blocking_cleanup_dead_nodes(CLEANUP_STEP);
            cleanups += c.cleanups;
            if c.failed_cleanups == 0 || t0.elapsed() >= CLEANUP_WAIT {
                break c.failed_cleanups;
            }
        };
        if cleanups > 0 || failed > 0 {
            info!(
                cleaned = cleanups,
                failed, "removed stale iceoryx2 resources of dead nodes"
            );
        }
        interrupted()?;

        let clients = cfg.max_clients;
        let nodes = clients + 4;
        // The request event service exists before the request-response
        // service does: a client that sees the daemon's server can therefore
        // always open it (clients only open it; were they to create it, its
        // default notifier limit could race ahead of the daemon's).
        let req_event = node
            .service_builder(&sname(&names::request_event(&cfg.service))?)
            .event()
            .max_notifiers(clients + 4)
            .max_listeners(2)
            .max_nodes(nodes)
            .open_or_create()
            .map_err(|e| match e {
                EventOpenOrCreateError::EventOpenError(o) => conflict(
                    "request event",
                    &cfg.service,
                    &o,
                    describe_existing(&names::request_event(&cfg.service), MessagingPattern::Event),
                    format!(
                        "max_notifiers >= {}, max_listeners >= 2, max_nodes >= {nodes}",
                        clients + 4
                    ),
                ),
                e => err("request event service")(e),
            })?;
        let rr = node
            .service_builder(&sname(&names::request_response(&cfg.service))?)
            .request_response::<SceneSnapshot, PlanResponse>()
            .max_servers(1)
            .max_clients(clients)
            .max_nodes(nodes)
            .max_active_requests_per_client(cfg.max_requests_per_client)
            .max_response_buffer_size(1)
            .max_borrowed_responses_per_pending_response(1)
            // A client that never takes its responses must not stall the
            // daemon: its oldest response is overwritten instead. Set
            // explicitly so an incompatible pre-existing service is refused.
            .enable_safe_overflow_for_responses(true)
            .enable_safe_overflow_for_requests(true)
            .open_or_create()
            .map_err(|e| match e {
                RequestResponseOpenOrCreateError::RequestResponseOpenError(o) => conflict(
                    "request-response",
                    &cfg.service,
                    &o,
                    describe_rr(&node, &cfg.service),
                    format!(
                        "max_clients >= {clients}, max_active_requests_per_client >= {}, max_nodes >= {nodes}, safe overflow, types {} -> {}",
                        cfg.max_requests_per_client,
                        rp_proto::SCENE_TYPE_NAME,
                        rp_proto::PLAN_TYPE_NAME,
                    ),
                ),
                e => err("request-response service")(e),
            })?;
        let server = create_server(&node, &rr, &cfg.service)?;
        let listener = req_event
            .listener_builder()
            .create()
            .map_err(err("request listener"))?;
        let status_svc = node
            .service_builder(&sname(&names::status(&cfg.service))?)
            .publish_subscribe::<DaemonStatus>()
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .max_publishers(1)
            .max_subscribers(8)
            .open_or_create()
            .map_err(|e| match e {
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(o) => conflict(
                    "status",
                    &cfg.service,
                    &o,
                    describe_existing(
                        &names::status(&cfg.service),
                        MessagingPattern::PublishSubscribe,
                    ),
                    format!(
                        "type {}, max_publishers >= 1, max_subscribers >= 8, history_size >= 1, subscriber_max_buffer_size >= 1",
                        rp_proto::STATUS_TYPE_NAME
                    ),
                ),
                e => err("status service")(e),
            })?;
        let status_pub = status_svc
            .publisher_builder()
            .create()
            .map_err(err("status publisher"))?;
        let queue_depth = cfg.queue_depth;
        if queue_depth < clients * cfg.max_requests_per_client {
            debug!(
                queue_depth,
                admitted = clients * cfg.max_requests_per_client,
                "queue smaller than the requests clients may have in flight; overflow answers unavailable"
            );
        }
        let mut stats = Stats::new(cfg.spin, cfg.echo);
        stats.status.weights_from_file = cfg.weights_file.is_some() as u8;
        stats.status.weights_fingerprint = weights_fingerprint(&engine.config().weights);
        stats.status.weights_loaded_ns = monotonic_ns();
        info!(
            weights = %weights_source(&cfg),
            fingerprint = %format_args!("{:016x}", stats.status.weights_fingerprint),
            "weights loaded"
        );
        Ok(Daemon {
            budget_ns: cfg.budget_ns(),
            margin_ns: cfg.margin_us * 1000,
            engine: Some(engine),
            current: Some(SceneSnapshot::new_boxed()),
            queue: EdfQueue::new(queue_depth),
            stats,
            notifiers: ClientNotifiers {
                service: cfg.service.clone(),
                cap: clients * 2,
                map: HashMap::with_capacity(clients * 2 + 1),
            },
            shares: ProcessShare {
                share: queue_share(&cfg),
                owner_of: HashMap::with_capacity(clients * 4 + 1),
                queued: HashMap::with_capacity(clients * 2 + 1),
                cap: clients * 4,
            },
            recorder,
            streams: Streams::new(clients),
            status_pub,
            server,
            listener: Some(listener),
            _status_svc: status_svc,
            _req_event: req_event,
            _rr: rr,
            node,
            stop: Arc::new(AtomicBool::new(false)),
            shutdown: false,
            hangup,
            warm_snapshot: false,
            skips_base: (0, 0),
            cfg,
        })
    }

    /// A handle to stop the daemon from another thread.
    pub fn stop_handle(&self) -> StopHandle {
        StopHandle {
            flag: self.stop.clone(),
            service: self.cfg.service.clone(),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &ServerConfig {
        &self.cfg
    }

    /// Between requests: reloads the weights if SIGHUP arrived.
    fn check_hangup(&mut self) {
        if !self.shutdown && self.hangup.take() {
            self.reload_weights();
        }
    }

    /// Rebuilds the engine from the weights file, read, parsed and checked
    /// as at start-up ([`ServerConfig::build_engine`], γ / w_s / λ_c of the
    /// file under the same `[params]` precedence). Runs on the daemon's
    /// thread between two requests, never while one is planned: queued
    /// requests stay queued and are planned with the new weights. A file
    /// that cannot be used leaves the engine as it was, logs a warning
    /// naming the file and the problem, and is counted with its reason in
    /// the status. Allocates (a new engine and worker pool); not on the
    /// request path.
    fn reload_weights(&mut self) {
        self.stats.status.weights_signals += 1;
        let Some(path) = self.cfg.weights_file.clone() else {
            warn!("SIGHUP: serving the built-in weights (no weights_file): nothing to reload");
            return;
        };
        let t0 = monotonic_ns();
        match self.cfg.build_engine() {
            Ok(mut engine) => {
                self.warm_up(&mut engine);
                let fingerprint = weights_fingerprint(&engine.config().weights);
                let previous = self.stats.status.weights_fingerprint;
                // The status counts skipped stages since start, over every
                // engine; the warm-up's own are not requests'.
                let warm = engine.cost_estimates();
                // The old engine (and its worker pool) goes here.
                if let Some(old) = self.engine.replace(engine) {
                    let c = old.cost_estimates();
                    let b = &mut self.skips_base;
                    b.0 =
                        b.0.wrapping_add(c.stage1_skips)
                            .wrapping_sub(warm.stage1_skips);
                    b.1 =
                        b.1.wrapping_add(c.stage2_skips)
                            .wrapping_sub(warm.stage2_skips);
                }
                let st = &mut self.stats.status;
                st.weights_reloads += 1;
                st.weights_fingerprint = fingerprint;
                st.weights_loaded_ns = monotonic_ns();
                info!(
                    file = %path.display(),
                    fingerprint = %format_args!("{fingerprint:016x}"),
                    changed = fingerprint != previous,
                    reload_ms = st.weights_loaded_ns.saturating_sub(t0) / 1_000_000,
                    "SIGHUP: weights reloaded"
                );
            }
            Err(e) => {
                let st = &mut self.stats.status;
                st.weights_rejects += 1;
                st.weights_error_kind = e.kind();
                st.weights_error = StatusText::new(&e.problem());
                warn!(
                    kind = rp_proto::weights_error::name(e.kind()),
                    "SIGHUP: weights reload rejected, the weights in use are kept: {e}"
                );
            }
        }
    }

    /// Plans the last request planned once more with a new `engine`, the
    /// answer thrown away, so that its buffers grow to this traffic's
    /// sizes now rather than on the request path (and its stage-cost
    /// estimates start from a measurement). Bounded by the budget (at most
    /// [`WARM_UP_MAX`]) and cut at the first preemption point at which a
    /// request is queued or a shutdown was asked for, so an arrival waits
    /// for it one preemption interval at most (a few ms, ~20 ms around
    /// sampling). No stream state: the calibration sees each snapshot once.
    fn warm_up(&mut self, engine: &mut Engine) {
        if !self.warm_snapshot {
            return;
        }
        let Some(mut snap) = self.current.take() else {
            return;
        };
        let mut out = PlanResponse::new_boxed();
        let now = monotonic_ns();
        snap.header.deadline_ns = now
            .saturating_add(self.budget_ns.min(WARM_UP_MAX.as_nanos() as u64))
            .saturating_add(self.margin_ns);
        engine.plan_validated_preemptible(&snap, &mut out, &mut |_, _| {
            self.intake();
            self.check_stop();
            if self.shutdown || !self.queue.is_empty() {
                0
            } else {
                u64::MAX
            }
        });
        debug!(
            stage = out.stage,
            ms = monotonic_ns().saturating_sub(now) / 1_000_000,
            "new engine warmed up"
        );
        self.current = Some(snap);
    }

    fn check_stop(&mut self) {
        if !self.shutdown
            && (self.stop.load(Ordering::Relaxed) || SignalHandler::termination_requested())
        {
            self.shutdown = true;
        }
    }

    /// Serves until SIGINT/SIGTERM (or [`StopHandle::stop`]), then answers
    /// what is in flight and returns.
    pub fn run(&mut self) -> Result<(), ServerError> {
        let period = Duration::from_millis(self.cfg.status_period_ms);
        let listener = self
            .listener
            .take()
            .ok_or_else(|| ServerError::Runtime("daemon already ran".into()))?;
        info!(
            service = %self.cfg.service,
            spin = self.cfg.spin,
            echo = self.cfg.echo,
            threads = self.cfg.threads,
            queue_depth = self.cfg.queue_depth,
            "plannerd serving"
        );
        // Spinning, nobody waits on the request event: without a listener a
        // client's notify after each send finds none and costs no syscall.
        let listener = if self.cfg.spin {
            drop(listener);
            None
        } else {
            Some(listener)
        };
        let period_ns = period.as_nanos() as u64;
        let summary_ns = self.cfg.summary_secs * 1_000_000_000;
        let connect_ns = STATUS_CONNECT_PERIOD.as_nanos() as u64;
        let mut next_status = monotonic_ns();
        let mut next_connect = next_status + connect_ns;
        let mut next_summary = monotonic_ns() + summary_ns;
        let mut polls = 0u32;
        loop {
            self.intake();
            if let Some(i) = self.pop() {
                self.answer_queued(i, u64::MAX);
                self.check_stop();
                self.check_hangup();
                if !self.shutdown {
                    continue;
                }
            }
            // Spinning, an idle poll is only `intake`: the clock, the
            // status period and the stop check (a global lock in iceoryx2's
            // signal handler) come every SPIN_HOUSEKEEPING polls, so a
            // request arriving is seen sooner.
            if self.cfg.spin && !self.shutdown {
                polls = polls.wrapping_add(1);
                if !polls.is_multiple_of(SPIN_HOUSEKEEPING) {
                    std::hint::spin_loop();
                    continue;
                }
            }
            let now = monotonic_ns();
            if now >= next_status {
                self.publish_status();
                next_status = now + period_ns;
            }
            if now >= next_connect {
                // A subscriber that connected since the last sample gets it
                // now (the topic's history), not at the next period.
                if let Err(e) = self.status_pub.update_connections() {
                    debug!(error = ?e, "status connections");
                }
                next_connect = now + connect_ns;
            }
            if summary_ns > 0 && now >= next_summary {
                self.log_summary();
                // Dead clients leave ports and event services behind.
                self.node.try_cleanup_dead_nodes();
                next_summary = now + summary_ns;
            }
            self.check_stop();
            if self.shutdown {
                break;
            }
            self.check_hangup();
            if self.cfg.spin {
                std::hint::spin_loop();
                continue;
            }
            // In whole µs, at least 1: iceoryx2 hands the timeout to the
            // socket as a timeval (µs, truncated), and a zero timeval means
            // no timeout at all. A wake-up a little before the period's end
            // (the socket timeout's own rounding) leaves less than 1 µs to
            // wait, which would otherwise sleep until the next request:
            // no status, no SIGHUP seen meanwhile.
            let wait_ns = next_status.min(next_connect).saturating_sub(now);
            let timeout = Duration::from_micros(wait_ns.div_ceil(1000).max(1));
            // Sleep on the request event. The notifications only wake us: the
            // requests themselves are drained by `intake`. (A WaitSet would
            // do the same over epoll but allocates a Vec per wake-up in
            // iceoryx2 0.10; with one event to wait on the listener suffices.)
            // SIGINT/SIGTERM interrupt the wait; `check_stop` sees them.
            // So may SIGHUP (when this thread takes it): `check_hangup`
            // sees it after the wait, within the timeout (<= 0.1 s) at most.
            let Some(listener) = &listener else {
                continue;
            };
            if let Err(e) = listener.timed_wait(|_| {}, timeout) {
                if e != ListenerWaitError::InterruptSignal {
                    warn!(error = ?e, "listener wait failed");
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
        drop(listener);
        self.drain_for_shutdown();
        Ok(())
    }

    /// On shutdown: answer everything queued or still arriving, planning
    /// with deadlines clamped to now + grace; then publish a final status.
    fn drain_for_shutdown(&mut self) {
        self.stats.status.shutting_down = 1;
        let grace_end = monotonic_ns() + self.cfg.shutdown_grace_ms * 1_000_000;
        info!(
            queued = self.queue.len(),
            "shutting down: answering in-flight requests"
        );
        loop {
            self.intake();
            match self.pop() {
                Some(i) if monotonic_ns() < grace_end => self.answer_queued(i, grace_end),
                Some(i) => {
                    let active = self.queue.slot_mut(i).handle.take();
                    let header = self.queue.slot(i).snap.header;
                    if let Some(a) = active {
                        self.quick(&a, &header, self.queue.slot(i).recv_ns, Quick::Unavailable);
                    }
                    self.queue.release(i);
                }
                None => break,
            }
        }
        self.publish_status();
        self.log_summary();
        if let Some(r) = &mut self.recorder {
            r.finish();
            info!(
                written = r.written(),
                dropped = r.dropped(),
                write_errors = r.write_errors(),
                "recording closed"
            );
        }
        // Leave no resources of clients that died while we served.
        self.node.try_cleanup_dead_nodes();
    }

    /// The earliest deadline out of the queue (its owner's share freed).
    fn pop(&mut self) -> Option<usize> {
        let i = self.queue.pop()?;
        self.shares.leave(self.queue.slot(i).owner);
        Some(i)
    }

    /// Receives everything available: copy once, validate, answer or queue.
    fn intake(&mut self) {
        loop {
            let active = match self.server.receive() {
                Ok(Some(a)) => a,
                Ok(None) => return,
                Err(e) => {
                    warn!(error = ?e, "receive failed");
                    return;
                }
            };
            let recv_ns = monotonic_ns();
            self.stats.status.received += 1;
            let Some(i) = self.queue.reserve() else {
                // Queue full: echo the header only (copied, never re-read).
                let header: SceneHeader = active.payload().header;
                self.quick(&active, &header, recv_ns, Quick::Unavailable);
                continue;
            };
            let slot = self.queue.slot_mut(i);
            // The one copy of the request; everything after works on it,
            // never on shared memory.
            let verdict = copy_validated(active.payload(), &mut slot.snap);
            let validated_ns = monotonic_ns();
            slot.recv_ns = recv_ns;
            slot.validated_ns = validated_ns;
            let header = slot.snap.header;
            let quick = match verdict {
                Err(r) => Some(Quick::Rejected(r)),
                Ok(()) => match rp_proto::check_stamp_near(header.stamp_ns, validated_ns) {
                    Err(r) => Some(Quick::Rejected(r)),
                    Ok(()) if self.cfg.echo || header.flags & flags::ECHO != 0 => Some(Quick::Echo),
                    Ok(()) => {
                        // Accepted traffic (also when it expired in
                        // flight): a copy goes to the recorder, if any.
                        if let Some(r) = &mut self.recorder {
                            r.offer(&slot.snap);
                        }
                        // Expired only when the deadline had passed when
                        // the request was taken in; one that passes during
                        // the copy or in the queue is still owed a plan.
                        (header.deadline_ns <= recv_ns).then_some(Quick::Expired)
                    }
                },
            };
            match quick {
                Some(q) => {
                    self.quick(&active, &header, recv_ns, q);
                    self.queue.release(i);
                }
                None => {
                    let owner = self.shares.owner(active.origin(), &self._rr);
                    if !self.shares.admit(owner) {
                        // This process already holds its share of the queue.
                        self.quick(&active, &header, recv_ns, Quick::Unavailable);
                        self.queue.release(i);
                        continue;
                    }
                    let slot = self.queue.slot_mut(i);
                    slot.deadline_ns = header.deadline_ns;
                    slot.handle = Some(active);
                    slot.owner = owner;
                    self.queue.push(i);
                }
            }
        }
    }

    /// Answers without planning.
    fn quick(&mut self, active: &ActiveReq, header: &SceneHeader, recv_ns: u64, q: Quick) {
        let st = &mut self.stats.status;
        match q {
            Quick::Rejected(_) => st.rejected += 1,
            Quick::Expired => st.expired += 1,
            Quick::Echo => st.echoed += 1,
            Quick::Unavailable => st.unavailable += 1,
        }
        let now = monotonic_ns();
        let sent = self.respond(active, |out| {
            out.reset_for(header);
            out.recv_ns = recv_ns;
            out.dequeue_ns = now;
            out.stage_ns[timing::VALIDATE] = now.saturating_sub(recv_ns);
            match q {
                Quick::Rejected(r) => {
                    out.status = status::REJECTED;
                    out.reject_reason = r.reason;
                    out.reject_field = r.field;
                    out.reject_index = r.index;
                }
                Quick::Expired => out.status = status::EXPIRED,
                Quick::Echo => out.status = status::ECHO,
                Quick::Unavailable => out.status = status::UNAVAILABLE,
            }
        });
        if let Some(send_ns) = sent {
            self.stats.record_latency(send_ns.saturating_sub(recv_ns));
        }
        if let Quick::Rejected(r) = q {
            debug!(
                seq = header.seq,
                client_id = header.client_id,
                reason = rp_proto::reason::name(r.reason),
                field = rp_proto::field::name(r.field),
                index = r.index,
                "rejected"
            );
        } else {
            debug!(
                seq = header.seq,
                client_id = header.client_id,
                status = status::name(match q {
                    Quick::Expired => status::EXPIRED,
                    Quick::Echo => status::ECHO,
                    _ => status::UNAVAILABLE,
                }),
                "answered without planning"
            );
        }
    }

    /// Plans queued slot `i` (deadline clamped to `clamp_ns`) and answers.
    fn answer_queued(&mut self, i: usize, clamp_ns: u64) {
        let Some(active) = self.queue.slot_mut(i).handle.take() else {
            self.queue.release(i);
            return;
        };
        let dequeue_ns = monotonic_ns();
        let (header, recv_ns) = {
            let s = self.queue.slot(i);
            (s.snap.header, s.recv_ns)
        };
        if !active.is_connected() {
            self.stats.status.dropped += 1;
            debug!(seq = header.seq, "client gone before planning; dropped");
            self.queue.release(i);
            return;
        }
        // Planning time is capped by the budget (and, on shutdown, by the
        // grace period); the request's own deadline still bounds it. The
        // cap ends after the intake, so a cap that runs out gets the
        // cheapest safe plan, never `expired`.
        let limit = clamp_ns.min(dequeue_ns.saturating_add(self.budget_ns));
        if limit < header.deadline_ns {
            self.queue.slot_mut(i).snap.header.deadline_ns = limit;
        }
        let (Some(mut engine), Some(mut snap)) = (self.engine.take(), self.current.take()) else {
            self.queue.release(i);
            return;
        };
        // The slot is freed before planning: arrivals during the plan
        // (taken in at its preemption points) may use it.
        std::mem::swap(&mut snap, &mut self.queue.slot_mut(i).snap);
        let validated_ns = self.queue.slot(i).validated_ns;
        self.queue.release(i);
        let mut result = (status::OK, 0u8, stop_reason::NOT_RUN, mode::REACTIVE);
        let mut verdict = rp_proto::validator::NOT_RUN;
        let deadline = header.deadline_ns;
        let sent = match active.loan_uninit() {
            Ok(mut uninit) => {
                // SAFETY: as in `respond_with`: shared memory written only
                // as whole PlanResponses, valid for any bit pattern.
                let out = unsafe { uninit.payload_mut().assume_init_mut() };
                out.clear_counted_entries();
                let mut streams = std::mem::replace(&mut self.streams, Streams::empty());
                // Only a calibration that is on takes (or resets) a state.
                let stream =
                    streams.for_request(active.origin().value(), &engine.config().params.online);
                // Taken in before its deadline (else it was answered
                // `expired` at intake): if the deadline has passed since,
                // the engine still answers with the cheapest safe plan.
                let request = Request {
                    snap: &snap,
                    received_ns: recv_ns,
                    stream,
                };
                engine.plan_request(request, out, &mut |est, now| {
                    self.preemption_point(est, now, deadline)
                });
                self.streams = streams;
                out.recv_ns = recv_ns;
                out.dequeue_ns = dequeue_ns;
                out.stage_ns[timing::VALIDATE] = validated_ns.saturating_sub(recv_ns);
                out.stage_ns[timing::QUEUE] = dequeue_ns.saturating_sub(validated_ns);
                result = (out.status, out.stage, out.stop_reason, out.mode);
                verdict = out.validator;
                let send_ns = monotonic_ns();
                out.send_ns = send_ns;
                // SAFETY: as above, the payload is initialised.
                let resp = unsafe { uninit.assume_init() };
                match resp.send() {
                    Ok(_) => {
                        self.notifiers
                            .notify(&self.node, active.origin(), active.is_connected());
                        Some(send_ns)
                    }
                    Err(e) => {
                        debug!(error = ?e, "response send failed");
                        None
                    }
                }
            }
            Err(e) => {
                debug!(error = ?e, "response loan failed");
                None
            }
        };
        self.engine = Some(engine);
        self.current = Some(snap);
        self.warm_snapshot = true;
        let st = &mut self.stats.status;
        match result.0 {
            status::OK => {
                st.served += 1;
                // Mode `rule` answers with stage 0 by request.
                if (result.1 < 2 && result.3 != mode::RULE) || result.2 == stop_reason::DEADLINE {
                    st.degraded += 1;
                }
                match verdict {
                    rp_proto::validator::REPLACED => st.validator_replacements += 1,
                    rp_proto::validator::NO_SAFE_PLAN => st.validator_no_safe_plan += 1,
                    _ => {}
                }
            }
            status::REJECTED => st.rejected += 1,
            status::EXPIRED => st.expired += 1,
            _ => st.unavailable += 1,
        }
        match sent {
            Some(send_ns) => {
                self.stats.record_latency(send_ns.saturating_sub(recv_ns));
                debug!(
                    seq = header.seq,
                    client_id = header.client_id,
                    status = status::name(result.0),
                    stage = result.1,
                    stop = stop_reason::name(result.2),
                    latency_us = send_ns.saturating_sub(recv_ns) / 1000,
                    queue_us = dequeue_ns.saturating_sub(validated_ns) / 1000,
                    "planned"
                );
            }
            None => self.stats.status.send_failures += 1,
        }
    }

    /// The engine's preemption hook while a request with `deadline` is
    /// planned: takes in what arrived (so new requests are answered or
    /// queued within one preemption interval), and returns when the plan
    /// must end so that the earliest queued request, if its deadline is
    /// earlier (EDF), still gets its estimated full plan (at most its whole
    /// window) before its deadline minus the margin. Ending early never
    /// makes the current request late: it is answered at once with its
    /// last complete stage. A later deadline never preempts: two clients
    /// that keep each other's requests queued would otherwise cut each
    /// other down to stage 0.
    fn preemption_point(&mut self, est: &rp_planner::Estimator, now: u64, deadline: u64) -> u64 {
        if !self.shutdown {
            self.intake();
        }
        let Some(j) = self.queue.peek() else {
            return u64::MAX;
        };
        let s = self.queue.slot(j);
        if s.deadline_ns >= deadline {
            return u64::MAX;
        }
        let window = s.deadline_ns.saturating_sub(s.recv_ns);
        let need = est.full_plan_ns(&s.snap, now).min(window);
        // The current plan, once cut, still finishes its batch and writes
        // its answer.
        let tail = est.wind_down_ns(now) + PREEMPT_SLACK_NS;
        s.deadline_ns
            .saturating_sub(self.margin_ns)
            .saturating_sub(need)
            .saturating_sub(tail)
    }

    fn respond(&mut self, active: &ActiveReq, fill: impl FnOnce(&mut PlanResponse)) -> Option<u64> {
        let r = respond_with(&self.node, &mut self.notifiers, active, fill);
        if r.is_none() {
            self.stats.status.send_failures += 1;
        }
        r
    }

    fn publish_status(&mut self) {
        let mut s = self.stats.close_window(self.queue.len(), self.queue.peak());
        let c = self
            .engine
            .as_ref()
            .map(|e| e.cost_estimates())
            .unwrap_or_default();
        s.est_stage1_unit_ns = c.stage1_unit_ns;
        s.est_pair_unit_ns = c.pair_unit_ns;
        s.est_finish_ns = c.finish_ns;
        s.stage1_skips = self.skips_base.0.wrapping_add(c.stage1_skips);
        s.stage2_skips = self.skips_base.1.wrapping_add(c.stage2_skips);
        if let Some(e) = &self.engine {
            self.streams.summarise(&e.config().params.online, &mut s);
        }
        if let Err(e) = self.status_pub.send_copy(s) {
            debug!(error = ?e, "status publish failed");
        }
    }

    fn log_summary(&self) {
        let s = &self.stats.status;
        info!(
            received = s.received,
            served = s.served,
            echoed = s.echoed,
            rejected = s.rejected,
            expired = s.expired,
            unavailable = s.unavailable,
            degraded = s.degraded,
            dropped = s.dropped,
            p50_us = s.p50_ns / 1000,
            p99_us = s.p99_ns / 1000,
            "summary"
        );
        if let Some(r) = &self.recorder {
            info!(
                written = r.written(),
                dropped = r.dropped(),
                write_errors = r.write_errors(),
                "recording"
            );
        }
    }
}

/// Where the weights come from, for logs.
fn weights_source(cfg: &ServerConfig) -> String {
    match &cfg.weights_file {
        Some(p) => p.display().to_string(),
        None => "built-in".into(),
    }
}

/// Most requests one process may have queued at once:
/// max(`max_requests_per_client`, `queue_depth` / 2).
pub fn queue_share(cfg: &ServerConfig) -> usize {
    cfg.max_requests_per_client.max(cfg.queue_depth / 2)
}

/// Loans a response for `active`, lets `fill` write it in place, stamps
/// `send_ns`, sends it and notifies the client's listener. Returns the send
/// time, or `None` when loaning or sending failed (client gone).
fn respond_with(
    node: &Node<ipc::Service>,
    notifiers: &mut ClientNotifiers,
    active: &ActiveReq,
    fill: impl FnOnce(&mut PlanResponse),
) -> Option<u64> {
    let mut uninit = match active.loan_uninit() {
        Ok(u) => u,
        Err(e) => {
            debug!(error = ?e, "response loan failed");
            return None;
        }
    };
    // SAFETY: the chunk is shared memory mapped by iceoryx2: zero-filled by
    // the kernel when created and afterwards only written as whole
    // PlanResponses, so every byte is initialised; PlanResponse is plain
    // numbers, valid for any bit pattern. `fill` writes the header and every
    // counted entry.
    let out = unsafe { uninit.payload_mut().assume_init_mut() };
    // The chunk may have carried another client's answer: clear what its
    // counts covered, so nothing of it survives past this answer's counts.
    out.clear_counted_entries();
    fill(out);
    let send_ns = monotonic_ns();
    out.send_ns = send_ns;
    // SAFETY: as above, the payload is initialised.
    let resp = unsafe { uninit.assume_init() };
    if let Err(e) = resp.send() {
        debug!(error = ?e, "response send failed");
        return None;
    }
    notifiers.notify(node, active.origin(), active.is_connected());
    Some(send_ns)
}
