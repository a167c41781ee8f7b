//! The floor: a raw iceoryx2 request-response round trip with the
//! daemon's payload types (`rp::SceneSnapshot::v1` → `rp::PlanResponse::v1`)
//! and none of its logic (no copy, no validation, no queue): the server
//! answers every request with an echo header written into a loaned
//! response. Event variant: the client notifies `<S>/request`, the server
//! notifies `<S>/response` (listener/notifier, as the daemon does); spin
//! variant: both busy-poll.

use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, request_response};
use iceoryx2_bb_posix::signal::SignalHandler;
use rp_load::Template;
use rp_proto::{monotonic_ns, status, PlanResponse, SceneSnapshot};
use std::time::Duration;

type Rr = request_response::PortFactory<ipc::Service, SceneSnapshot, (), PlanResponse, ()>;

fn sname(s: &str) -> Result<ServiceName, String> {
    ServiceName::new(s).map_err(|e| format!("service name {s:?}: {e:?}"))
}

fn e<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> String {
    move |err| format!("{what}: {err:?}")
}

/// Runs the raw server on `service` until SIGTERM/SIGINT.
pub fn serve(service: &str, spin: bool) -> Result<(), String> {
    let node = NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(e("node"))?;
    node.try_cleanup_dead_nodes();
    let rr: Rr = node
        .service_builder(&sname(service)?)
        .request_response::<SceneSnapshot, PlanResponse>()
        .max_servers(1)
        .max_clients(4)
        .open_or_create()
        .map_err(e("request-response service"))?;
    let server: Server<ipc::Service, SceneSnapshot, (), PlanResponse, ()> =
        rr.server_builder().create().map_err(e("server port"))?;
    let req_ev = node
        .service_builder(&sname(&format!("{service}/request"))?)
        .event()
        .open_or_create()
        .map_err(e("request event"))?;
    let listener = req_ev.listener_builder().create().map_err(e("listener"))?;
    let resp_ev = node
        .service_builder(&sname(&format!("{service}/response"))?)
        .event()
        .open_or_create()
        .map_err(e("response event"))?;
    let notifier = resp_ev.notifier_builder().create().map_err(e("notifier"))?;
    let mut spins = 0u32;
    loop {
        while let Ok(Some(active)) = server.receive() {
            let recv_ns = monotonic_ns();
            let header = active.payload().header;
            let Ok(mut out) = active.loan_uninit() else {
                continue;
            };
            // SAFETY: the chunk is iceoryx2 shared memory, zero-filled when
            // created and only ever written as whole PlanResponses; the type
            // is plain numbers, valid for any bytes.
            let r = unsafe { out.payload_mut().assume_init_mut() };
            r.reset_for(&header);
            r.status = status::ECHO;
            r.recv_ns = recv_ns;
            r.dequeue_ns = recv_ns;
            r.send_ns = monotonic_ns();
            // SAFETY: as above.
            let out = unsafe { out.assume_init() };
            if out.send().is_ok() && !spin {
                let _ = notifier.notify();
            }
        }
        if spin {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(65_536) && SignalHandler::termination_requested() {
                return Ok(());
            }
            std::hint::spin_loop();
        } else {
            if SignalHandler::termination_requested() {
                return Ok(());
            }
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
        }
    }
}

/// The client side of the raw round trip.
pub struct RawClient {
    client: Client<ipc::Service, SceneSnapshot, (), PlanResponse, ()>,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
    _req_ev: event::PortFactory<ipc::Service>,
    _resp_ev: event::PortFactory<ipc::Service>,
    _rr: Rr,
    _node: Node<ipc::Service>,
    spin: bool,
    seq: u64,
}

impl RawClient {
    /// Opens the raw server's services; retries for up to `wait` while the
    /// server is starting.
    pub fn connect(service: &str, spin: bool, wait: Duration) -> Result<RawClient, String> {
        let start = std::time::Instant::now();
        loop {
            match Self::try_connect(service, spin) {
                Ok(c) => return Ok(c),
                Err(err) if start.elapsed() > wait => return Err(err),
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }

    fn try_connect(service: &str, spin: bool) -> Result<RawClient, String> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(e("node"))?;
        let rr: Rr = node
            .service_builder(&sname(service)?)
            .request_response::<SceneSnapshot, PlanResponse>()
            .open()
            .map_err(e("open request-response"))?;
        if rr.dynamic_config().number_of_servers() == 0 {
            return Err("no raw server yet".into());
        }
        let req_ev = node
            .service_builder(&sname(&format!("{service}/request"))?)
            .event()
            .open()
            .map_err(e("open request event"))?;
        let resp_ev = node
            .service_builder(&sname(&format!("{service}/response"))?)
            .event()
            .open()
            .map_err(e("open response event"))?;
        Ok(RawClient {
            client: rr.client_builder().create().map_err(e("client port"))?,
            notifier: req_ev.notifier_builder().create().map_err(e("notifier"))?,
            listener: resp_ev.listener_builder().create().map_err(e("listener"))?,
            _req_ev: req_ev,
            _resp_ev: resp_ev,
            _rr: rr,
            _node: node,
            spin,
            seq: 0,
        })
    }

    /// One round trip: loan, copy `t` in (stamped now), send, wait for the
    /// answer up to `timeout`. Returns the round trip in ns, measured like
    /// `planner-load` (just before send → response in hand). Allocates
    /// nothing.
    pub fn round_trip(&mut self, t: &Template, timeout: Duration) -> Result<u64, String> {
        let mut req = self.client.loan_uninit().map_err(e("loan"))?;
        let now = monotonic_ns();
        // SAFETY: shared memory chunk, every byte initialised (see `serve`);
        // SceneSnapshot is plain numbers.
        let snap = unsafe { req.payload_mut().assume_init_mut() };
        t.fill(snap, now, now + 1_000_000_000);
        self.seq += 1;
        snap.header.seq = self.seq;
        // SAFETY: as above.
        let req = unsafe { req.assume_init() };
        let t0 = monotonic_ns();
        let pending = req.send().map_err(e("send"))?;
        if !self.spin {
            let _ = self.notifier.notify();
        }
        let end = t0 + timeout.as_nanos() as u64;
        loop {
            if let Some(resp) = pending.receive().map_err(e("receive"))? {
                let t1 = monotonic_ns();
                if resp.seq != self.seq {
                    return Err(format!("mismatched seq {} != {}", resp.seq, self.seq));
                }
                return Ok(t1 - t0);
            }
            let now = monotonic_ns();
            if now >= end {
                return Err("timeout".into());
            }
            if self.spin {
                std::hint::spin_loop();
            } else {
                let _ = self
                    .listener
                    .timed_wait(|_| {}, Duration::from_nanos((end - now).min(10_000_000)));
            }
        }
    }
}
