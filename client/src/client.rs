//! The Rust planner client: connect, loan, send, wait.

use crate::error::{ConnectError, PlanError};
use crate::names;
use iceoryx2::node::NodeState;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::{Client, RequestSendError};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::{LoanError, ReceiveError};
use iceoryx2::prelude::*;
use iceoryx2::request_mut_uninit::RequestMutUninit;
use iceoryx2::response::Response;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use iceoryx2::service::port_factory::{event, request_response};
use rp_proto::{monotonic_ns, status, Plan, PlanResponse, Scene, SceneSnapshot};
use std::cell::{Cell, RefCell};
use std::mem::MaybeUninit;
use std::ops::{Deref, DerefMut};
use std::time::Duration;

type Rr = request_response::PortFactory<ipc::Service, SceneSnapshot, (), PlanResponse, ()>;
type RrClient = Client<ipc::Service, SceneSnapshot, (), PlanResponse, ()>;
type Pending = PendingResponse<ipc::Service, SceneSnapshot, (), PlanResponse, ()>;
type Uninit = RequestMutUninit<ipc::Service, MaybeUninit<SceneSnapshot>, (), PlanResponse, ()>;
type Resp = Response<ipc::Service, PlanResponse, ()>;

/// How a [`PlannerClient`] waits and how long it tolerates silence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClientOptions {
    /// Busy-poll for responses instead of sleeping on the event listener
    /// (lowest latency, costs a core while waiting). Default false.
    pub spin: bool,
    /// While waiting, check this often whether the daemon process is still
    /// alive, so a dead daemon is reported as [`PlanError::DaemonGone`]
    /// before the timeout. Default 50 ms.
    pub liveness_interval: Duration,
    /// [`PlannerClient::plan`] waits `budget + response_slack` before
    /// giving up with [`PlanError::Timeout`]. Default 1 s.
    pub response_slack: Duration,
    /// Value stamped into `header.client_id`; `None` = the low 64 bits of
    /// the iceoryx2 client port id. Default `None`.
    pub client_id: Option<u64>,
}

impl Default for ClientOptions {
    fn default() -> Self {
        ClientOptions {
            spin: false,
            liveness_interval: Duration::from_millis(50),
            response_slack: Duration::from_secs(1),
            client_id: None,
        }
    }
}

/// One connection to the daemon's services (dropped and rebuilt on reconnect).
struct Conn {
    // Ports first: they are dropped before the service factories.
    client: RrClient,
    notifier: Notifier<ipc::Service>,
    /// `None` in spin mode: nobody listens, so the daemon's notify after
    /// each response finds no listener and costs no syscall.
    listener: Option<Listener<ipc::Service>>,
    rr: Rr,
    _req_event: event::PortFactory<ipc::Service>,
    _own_event: event::PortFactory<ipc::Service>,
    client_id: u64,
}

/// A connection to `plannerd`. Create one per thread (not `Sync`).
pub struct PlannerClient {
    service: String,
    options: ClientOptions,
    node: Node<ipc::Service>,
    conn: RefCell<Option<Conn>>,
    seq: Cell<u64>,
    mismatched: Cell<u64>,
}

impl std::fmt::Debug for PlannerClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerClient")
            .field("service", &self.service)
            .field("options", &self.options)
            .field("connected", &self.conn.borrow().is_some())
            .finish()
    }
}

fn service_name(s: &str) -> Result<ServiceName, ConnectError> {
    ServiceName::new(s).map_err(|_| ConnectError::InvalidServiceName)
}

impl PlannerClient {
    /// Connects to the daemon serving `service` with default options.
    pub fn connect(service: &str) -> Result<PlannerClient, ConnectError> {
        Self::connect_with(service, ClientOptions::default())
    }

    /// Connects with explicit [`ClientOptions`].
    pub fn connect_with(
        service: &str,
        options: ClientOptions,
    ) -> Result<PlannerClient, ConnectError> {
        service_name(service)?;
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|_| ConnectError::Resources)?;
        let c = PlannerClient {
            service: service.to_string(),
            options,
            node,
            conn: RefCell::new(None),
            seq: Cell::new(0),
            mismatched: Cell::new(0),
        };
        let conn = match c.open_conn() {
            // Ports of dead processes count until cleaned up: clean, retry once.
            Err(ConnectError::TooManyClients) => {
                c.node.try_cleanup_dead_nodes();
                c.open_conn()?
            }
            r => r?,
        };
        *c.conn.borrow_mut() = Some(conn);
        Ok(c)
    }

    /// The base service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// The options in use.
    pub fn options(&self) -> &ClientOptions {
        &self.options
    }

    fn open_conn(&self) -> Result<Conn, ConnectError> {
        let rr = self
            .node
            .service_builder(&service_name(&names::request_response(&self.service))?)
            .request_response::<SceneSnapshot, PlanResponse>()
            .open()
            .map_err(|e| match e {
                RequestResponseOpenError::DoesNotExist => ConnectError::DaemonAbsent,
                RequestResponseOpenError::IncompatibleRequestOrResponseType
                | RequestResponseOpenError::IncompatibleMessagingPattern
                | RequestResponseOpenError::IncompatibleAttributes
                | RequestResponseOpenError::VersionMismatch => ConnectError::Incompatible,
                RequestResponseOpenError::ExceedsMaxNumberOfNodes => ConnectError::TooManyClients,
                _ => ConnectError::Resources,
            })?;
        if rr.dynamic_config().number_of_servers() == 0 {
            return Err(ConnectError::DaemonAbsent);
        }
        let req_event = self
            .node
            .service_builder(&service_name(&names::request_event(&self.service))?)
            .event()
            .open()
            .map_err(|e| match e {
                // The daemon creates it before its server port; not there
                // means the daemon is gone or still starting.
                EventOpenError::DoesNotExist => ConnectError::DaemonAbsent,
                _ => ConnectError::Resources,
            })?;
        let notifier = req_event.notifier_builder().create().map_err(|e| match e {
            NotifierCreateError::ExceedsMaxSupportedNotifiers => ConnectError::TooManyClients,
            _ => ConnectError::Resources,
        })?;
        let client = rr.client_builder().create().map_err(|e| match e {
            ClientCreateError::ExceedsMaxSupportedClients => ConnectError::TooManyClients,
            _ => ConnectError::Resources,
        })?;
        let port_id = client.id().value();
        let own_event = self
            .node
            .service_builder(&service_name(&names::client_event(&self.service, port_id))?)
            .event()
            .create()
            .map_err(|_| ConnectError::Resources)?;
        let listener = if self.options.spin {
            None
        } else {
            Some(
                own_event
                    .listener_builder()
                    .create()
                    .map_err(|_| ConnectError::Resources)?,
            )
        };
        let client_id = self.options.client_id.unwrap_or(port_id as u64);
        Ok(Conn {
            client,
            notifier,
            listener,
            rr,
            _req_event: req_event,
            _own_event: own_event,
            client_id,
        })
    }

    /// Reconnects if the previous connection was dropped after a failure.
    fn ensure_connected(&self) -> Result<(), PlanError> {
        if self.conn.borrow().is_some() {
            return Ok(());
        }
        // Resources of a daemon that died are removed by whoever cleans up
        // first (the restarted daemon does it on start); helping is harmless.
        self.node.try_cleanup_dead_nodes();
        match self.open_conn() {
            Ok(c) => {
                *self.conn.borrow_mut() = Some(c);
                Ok(())
            }
            Err(ConnectError::DaemonAbsent) => Err(PlanError::DaemonAbsent),
            Err(ConnectError::TooManyClients) => Err(PlanError::TooManyClients),
            Err(_) => Err(PlanError::Ipc),
        }
    }

    /// Drops the connection; the next call reconnects.
    fn disconnect(&self) {
        *self.conn.borrow_mut() = None;
    }

    /// True while a daemon server port is registered for the service.
    pub fn daemon_present(&self) -> bool {
        match &*self.conn.borrow() {
            Some(c) => c.rr.dynamic_config().number_of_servers() > 0,
            None => false,
        }
    }

    /// Responses this client received and discarded because their `seq` or
    /// `client_id` did not match the request waited for (a correct daemon
    /// never sends one; the load client reports the count).
    pub fn mismatched_responses(&self) -> u64 {
        self.mismatched.get()
    }

    /// Process id of the daemon serving the service (from the iceoryx2
    /// node id of its server port), for CPU accounting by load tools.
    /// `None` when not connected or no server is registered.
    pub fn daemon_pid(&self) -> Option<u32> {
        let conn = self.conn.borrow();
        let c = conn.as_ref()?;
        let mut pid = None;
        c.rr.dynamic_config().list_servers(|s| {
            pid = s
                .node_id
                .pid::<ipc::Service>()
                .ok()
                .map(|p| p.value() as u32);
            CallbackProgression::Stop
        });
        pid
    }

    /// True if at least one registered daemon node is alive.
    fn daemon_alive(&self) -> bool {
        let conn = self.conn.borrow();
        let Some(c) = &*conn else { return false };
        let mut ids = [None; 4];
        let mut n = 0;
        c.rr.dynamic_config().list_servers(|s| {
            if n < ids.len() {
                ids[n] = Some(s.node_id);
                n += 1;
            }
            CallbackProgression::Continue
        });
        let cfg = self.node.config();
        ids[..n].iter().flatten().any(|id| {
            matches!(
                Node::<ipc::Service>::state_of(cfg, *id),
                Ok(Some(NodeState::Alive(_)))
            )
        })
    }

    /// Loans a request in shared memory. Fill the snapshot (e.g. with
    /// [`Scene::write_snapshot`]), then [`Loan::send`] it. The memory holds
    /// whatever an earlier request left there: write every field you count.
    pub fn loan(&self) -> Result<Loan<'_>, PlanError> {
        self.ensure_connected()?;
        let conn = self.conn.borrow();
        let Some(c) = &*conn else {
            return Err(PlanError::DaemonAbsent);
        };
        if c.rr.dynamic_config().number_of_servers() == 0 {
            drop(conn);
            self.disconnect();
            return Err(PlanError::DaemonAbsent);
        }
        match c.client.loan_uninit() {
            Ok(req) => Ok(Loan {
                client: self,
                req,
                client_id: c.client_id,
            }),
            Err(LoanError::ExceedsMaxLoans) | Err(LoanError::OutOfMemory) => Err(PlanError::Busy),
            Err(_) => {
                drop(conn);
                self.disconnect();
                Err(PlanError::Ipc)
            }
        }
    }

    /// Plans an owned scene stamped now with `budget` until the deadline,
    /// waiting at most `budget + options.response_slack`.
    pub fn plan(&self, scene: &Scene, budget: Duration) -> Result<Plan, PlanError> {
        let mut loan = self.loan()?;
        let now = monotonic_ns();
        let deadline = now.saturating_add(budget.as_nanos() as u64);
        scene
            .write_snapshot(now, deadline, &mut loan)
            .map_err(PlanError::InvalidScene)?;
        let pending = loan.send()?;
        let reply = pending.wait(budget + self.options.response_slack)?;
        Ok(reply.to_plan())
    }

    /// Sends an echo request (a minimal valid snapshot with `flags::ECHO`;
    /// the daemon copies and validates it, then answers without planning)
    /// and waits for it. Measures the pure IPC round trip.
    pub fn echo(&self, timeout: Duration) -> Result<Reply<'_>, PlanError> {
        let mut loan = self.loan()?;
        let now = monotonic_ns();
        write_minimal(
            &mut loan,
            now,
            now.saturating_add(timeout.as_nanos() as u64),
        );
        loan.header.flags = rp_proto::flags::ECHO;
        loan.send()?.wait(timeout)
    }
}

/// Writes the smallest valid snapshot (an ego standing at the origin, no
/// actors) into `s` without allocating.
pub fn write_minimal(s: &mut SceneSnapshot, stamp_ns: u64, deadline_ns: u64) {
    s.header = rp_proto::SceneHeader {
        magic: rp_proto::SCENE_MAGIC,
        version: rp_proto::WIRE_VERSION,
        stamp_ns,
        deadline_ns,
        ..Default::default()
    };
    s.params = rp_proto::PlanParams::default();
    s.ego.id = 0;
    s.ego.class = rp_proto::class::VEHICLE;
    s.ego.history_len = 1;
    s.ego._pad = [0; 2];
    s.ego.length = 4.5;
    s.ego.width = 2.0;
    s.ego.history[0] = rp_proto::Pose {
        stamp_ns,
        ..Default::default()
    };
    s.goal.kind = rp_proto::goal_kind::NONE;
    s.goal._pad = 0;
    s.goal.num_points = 0;
    s.route = rp_proto::Route::default();
    s.prev_plan.stamp_ns = 0;
    s.prev_plan.num_waypoints = 0;
    s.prev_plan._pad = [0; 6];
}

/// A request loaned in shared memory; dereferences to the snapshot.
pub struct Loan<'c> {
    client: &'c PlannerClient,
    req: Uninit,
    client_id: u64,
}

impl Deref for Loan<'_> {
    type Target = SceneSnapshot;
    fn deref(&self) -> &SceneSnapshot {
        // SAFETY: the chunk lives in shared memory mapped by iceoryx2; the
        // kernel zero-fills fresh mappings and chunks are only ever written as
        // whole SceneSnapshots, so every byte is initialised, and
        // SceneSnapshot (integers and floats only) is valid for any bytes.
        unsafe { self.req.payload().assume_init_ref() }
    }
}

impl DerefMut for Loan<'_> {
    fn deref_mut(&mut self) -> &mut SceneSnapshot {
        // SAFETY: as in `deref`.
        unsafe { self.req.payload_mut().assume_init_mut() }
    }
}

impl<'c> Loan<'c> {
    /// Stamps `seq` and `client_id`, sends the request, notifies the daemon
    /// and returns the pending plan.
    pub fn send(mut self) -> Result<PendingPlan<'c>, PlanError> {
        let client = self.client;
        let seq = client.seq.get().wrapping_add(1);
        client.seq.set(seq);
        let client_id = self.client_id;
        let deadline_ns = {
            let h = &mut self.deref_mut().header;
            h.seq = seq;
            h.client_id = client_id;
            h.deadline_ns
        };
        // SAFETY: every byte of the chunk is initialised (see `Loan::deref`).
        let req = unsafe { self.req.assume_init() };
        let pending = match req.send() {
            Ok(p) => p,
            Err(RequestSendError::ExceedsMaxActiveRequests) => return Err(PlanError::Busy),
            Err(_) => {
                client.disconnect();
                return Err(PlanError::Ipc);
            }
        };
        if pending.number_of_server_connections() == 0 {
            client.disconnect();
            return Err(PlanError::DaemonAbsent);
        }
        if let Some(c) = &*client.conn.borrow() {
            // A lost wake-up only delays the daemon until its next tick.
            let _ = c.notifier.notify();
        }
        Ok(PendingPlan {
            client,
            pending,
            seq,
            client_id,
            deadline_ns,
        })
    }
}

/// A request in flight.
pub struct PendingPlan<'c> {
    client: &'c PlannerClient,
    pending: Pending,
    seq: u64,
    client_id: u64,
    deadline_ns: u64,
}

impl<'c> PendingPlan<'c> {
    /// The `seq` stamped into the request.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// The `client_id` stamped into the request (the response must echo it).
    pub fn client_id(&self) -> u64 {
        self.client_id
    }

    /// The request's absolute deadline, ns (monotonic).
    pub fn deadline_ns(&self) -> u64 {
        self.deadline_ns
    }

    /// Waits up to `timeout` for the response. `Ok` for status `ok` and
    /// `echo`; every other status is a typed error.
    pub fn wait(self, timeout: Duration) -> Result<Reply<'c>, PlanError> {
        let raw = self.wait_raw(timeout)?;
        match raw.status {
            status::OK | status::ECHO => Ok(raw),
            status::REJECTED => Err(PlanError::Rejected {
                reason: raw.reject_reason,
                field: raw.reject_field,
                index: raw.reject_index,
            }),
            status::EXPIRED => Err(PlanError::Expired),
            _ => Err(PlanError::Unavailable),
        }
    }

    /// Our response if it has arrived; responses that are not ours
    /// (cannot happen with a correct daemon) are counted and dropped.
    fn take_ours(&self) -> Result<Option<Reply<'c>>, PlanError> {
        loop {
            match self.pending.receive() {
                Ok(Some(resp)) => {
                    let r: &PlanResponse = &resp;
                    if r.seq == self.seq && r.client_id == self.client_id {
                        return Ok(Some(Reply {
                            resp,
                            _client: std::marker::PhantomData,
                        }));
                    }
                    let c = self.client;
                    c.mismatched.set(c.mismatched.get() + 1);
                }
                Ok(None) => return Ok(None),
                Err(ReceiveError::ExceedsMaxBorrows) => return Err(PlanError::TooManyHeldReplies),
                Err(_) => {
                    self.client.disconnect();
                    return Err(PlanError::Ipc);
                }
            }
        }
    }

    /// Waits up to `timeout` for the response whatever its status (for
    /// callers that inspect rejected or expired responses themselves).
    pub fn wait_raw(self, timeout: Duration) -> Result<Reply<'c>, PlanError> {
        let client = self.client;
        let start = monotonic_ns();
        let end = start.saturating_add(timeout.as_nanos() as u64);
        let liveness = client.options.liveness_interval.as_nanos().max(1) as u64;
        let mut next_check = start.saturating_add(liveness);
        loop {
            if let Some(reply) = self.take_ours()? {
                return Ok(reply);
            }
            let now = monotonic_ns();
            if now >= next_check || now >= end {
                if !self.pending.is_connected() || !client.daemon_alive() {
                    // The daemon may have answered and exited between the
                    // receive above and this check (it answers everything
                    // in flight on SIGTERM): take a response that is there.
                    if let Ok(Some(reply)) = self.take_ours() {
                        return Ok(reply);
                    }
                    client.disconnect();
                    return Err(PlanError::DaemonGone);
                }
                next_check = now.saturating_add(liveness);
                if now >= end {
                    return Err(PlanError::Timeout);
                }
            }
            if client.options.spin {
                std::hint::spin_loop();
                continue;
            }
            let sleep = Duration::from_nanos(next_check.min(end).saturating_sub(now));
            let conn = client.conn.borrow();
            match conn.as_ref().and_then(|c| c.listener.as_ref()) {
                Some(listener) => {
                    if listener.timed_wait(|_| {}, sleep).is_err() {
                        drop(conn);
                        client.disconnect();
                        return Err(PlanError::Ipc);
                    }
                }
                None => {
                    // The connection was dropped by another call on this
                    // client; keep polling our own pending response.
                    drop(conn);
                    std::thread::sleep(sleep.min(Duration::from_millis(1)));
                }
            }
        }
    }
}

/// A response in shared memory; dereferences to the [`PlanResponse`].
pub struct Reply<'c> {
    resp: Resp,
    _client: std::marker::PhantomData<&'c PlannerClient>,
}

impl Deref for Reply<'_> {
    type Target = PlanResponse;
    fn deref(&self) -> &PlanResponse {
        &self.resp
    }
}

impl Reply<'_> {
    /// The owned twin of the response (allocates; for convenience).
    pub fn to_plan(&self) -> Plan {
        Plan::from_response(self)
    }

    /// Round trip as seen by the daemon: receive → send, ns.
    pub fn daemon_ns(&self) -> u64 {
        self.send_ns.saturating_sub(self.recv_ns)
    }
}

impl std::fmt::Debug for Reply<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reply")
            .field("seq", &self.seq)
            .field("status", &status::name(self.status))
            .field("stage", &self.stage)
            .field("num_waypoints", &self.num_waypoints)
            .finish_non_exhaustive()
    }
}

impl std::fmt::Debug for Loan<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loan").finish_non_exhaustive()
    }
}

impl std::fmt::Debug for PendingPlan<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PendingPlan")
            .field("seq", &self.seq)
            .field("deadline_ns", &self.deadline_ns)
            .finish_non_exhaustive()
    }
}
