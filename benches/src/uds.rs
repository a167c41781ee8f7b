//! The baseline a team would otherwise write: the same request and
//! response over a Unix domain socket, serialised with serde + bincode 2
//! (standard config), framed by a little-endian u32 length.
//!
//! Request: the owned [`Scene`] (what a client holds), stamped in
//! [`UdsRequest`]. The server decodes it, converts it into a validated
//! [`SceneSnapshot`] (the daemon's copy + validate), and answers with a full
//! [`Plan`] (the owned twin of a `PlanResponse`): 30 waypoints and, per
//! actor, three predicted trajectories of 30 points — the size of a real
//! answer to that scene — encoded into one frame. Event variant: blocking
//! reads; spin variant: non-blocking sockets polled in a loop.

use rp_proto::{
    monotonic_ns, status, timing, Plan, PlanResponse, Point2, Scene, SceneSnapshot, Waypoint,
    MAX_ACTORS, TOP_PREDICTIONS,
};
use serde::{Deserialize, Serialize};
use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::time::Duration;

/// Largest frame either side accepts (a bad length is an error, not an
/// allocation).
pub const MAX_FRAME: usize = 16 << 20;

/// Steps per answer (the default horizon).
const STEPS: usize = 30;

/// A request on the socket.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UdsRequest {
    /// Stamp, ns (monotonic).
    pub stamp_ns: u64,
    /// Absolute deadline, ns.
    pub deadline_ns: u64,
    /// The scene (its `seq` is echoed).
    pub scene: Scene,
}

fn cfg() -> bincode::config::Configuration {
    bincode::config::standard()
}

fn read_full(s: &mut UnixStream, buf: &mut [u8], spin: bool) -> std::io::Result<()> {
    let mut off = 0;
    while off < buf.len() {
        match s.read(&mut buf[off..]) {
            Ok(0) => return Err(ErrorKind::UnexpectedEof.into()),
            Ok(n) => off += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock && spin => std::hint::spin_loop(),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn write_full(s: &mut UnixStream, buf: &[u8], spin: bool) -> std::io::Result<()> {
    let mut off = 0;
    while off < buf.len() {
        match s.write(&buf[off..]) {
            Ok(0) => return Err(ErrorKind::WriteZero.into()),
            Ok(n) => off += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock && spin => std::hint::spin_loop(),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Encodes `v` as one frame into `buf` (cleared first; reused across calls).
pub fn encode_frame<T: Serialize>(v: &T, buf: &mut Vec<u8>) -> Result<(), String> {
    buf.clear();
    buf.extend_from_slice(&[0; 4]);
    bincode::serde::encode_into_std_write(v, buf, cfg()).map_err(|e| format!("encode: {e}"))?;
    let n = (buf.len() - 4) as u32;
    buf[..4].copy_from_slice(&n.to_le_bytes());
    Ok(())
}

/// Reads one frame into `buf` and decodes it.
pub fn read_frame<T: for<'de> Deserialize<'de>>(
    s: &mut UnixStream,
    buf: &mut Vec<u8>,
    spin: bool,
) -> Result<T, String> {
    let mut len = [0u8; 4];
    read_full(s, &mut len, spin).map_err(|e| format!("read length: {e}"))?;
    let n = u32::from_le_bytes(len) as usize;
    if n > MAX_FRAME {
        return Err(format!("frame of {n} bytes exceeds {MAX_FRAME}"));
    }
    buf.resize(n, 0);
    read_full(s, buf, spin).map_err(|e| format!("read frame: {e}"))?;
    let (v, _) =
        bincode::serde::decode_from_slice(buf, cfg()).map_err(|e| format!("decode: {e}"))?;
    Ok(v)
}

/// A response the size of a real answer to a scene with `actors` actors.
pub fn full_response(actors: usize) -> Box<PlanResponse> {
    let mut r = PlanResponse::new_boxed();
    r.num_waypoints = STEPS as u16;
    for (k, w) in r.waypoints[..STEPS].iter_mut().enumerate() {
        *w = Waypoint {
            t: 0.1 * (k + 1) as f32,
            x: 2.2 * (k + 1) as f32,
            speed: 22.0,
            ..Default::default()
        };
    }
    let n = actors.min(MAX_ACTORS);
    r.num_predictions = n as u16;
    for (i, p) in r.predictions[..n].iter_mut().enumerate() {
        p.id = i as u32 + 1;
        p.num_trajectories = TOP_PREDICTIONS as u8;
        p.num_steps = STEPS as u16;
        for j in 0..TOP_PREDICTIONS {
            p.sample_index[j] = j as u16;
            p.probability[j] = 1.0 / TOP_PREDICTIONS as f32;
            for (k, q) in p.trajectories[j][..STEPS].iter_mut().enumerate() {
                *q = Point2 {
                    x: i as f32 + k as f32,
                    y: j as f32,
                };
            }
        }
    }
    r
}

fn handle(mut s: UnixStream, spin: bool) -> Result<(), String> {
    if spin {
        s.set_nonblocking(true).map_err(|e| e.to_string())?;
    }
    let mut inbuf = Vec::new();
    let mut outbuf = Vec::new();
    let mut snap = SceneSnapshot::new_boxed();
    let mut resp = full_response(0);
    let mut resp_actors = 0usize;
    loop {
        let req: UdsRequest = match read_frame(&mut s, &mut inbuf, spin) {
            Ok(r) => r,
            Err(_) => return Ok(()), // client gone (or garbage): drop it
        };
        let recv_ns = monotonic_ns();
        let valid = req
            .scene
            .write_snapshot(req.stamp_ns, req.deadline_ns, &mut snap);
        let n = snap.header.num_actors as usize;
        if n != resp_actors {
            resp = full_response(n);
            resp_actors = n;
        }
        resp.reset_for(&snap.header);
        resp.num_waypoints = STEPS as u16;
        resp.num_predictions = n as u16;
        resp.seq = req.scene.seq;
        resp.status = if valid.is_ok() {
            status::ECHO
        } else {
            status::REJECTED
        };
        resp.recv_ns = recv_ns;
        resp.dequeue_ns = monotonic_ns();
        resp.stage_ns[timing::VALIDATE] = resp.dequeue_ns - recv_ns;
        resp.send_ns = monotonic_ns();
        encode_frame(&Plan::from_response(&resp), &mut outbuf)?;
        if write_full(&mut s, &outbuf, spin).is_err() {
            return Ok(());
        }
    }
}

/// Serves on `path` until killed, one thread per connection.
pub fn serve(path: &Path, spin: bool) -> Result<(), String> {
    let _ = std::fs::remove_file(path);
    let l = UnixListener::bind(path).map_err(|e| format!("bind {}: {e}", path.display()))?;
    for conn in l.incoming() {
        match conn {
            Ok(s) => {
                std::thread::spawn(move || handle(s, spin));
            }
            Err(e) => return Err(format!("accept: {e}")),
        }
    }
    Ok(())
}

/// The client side of the UDS baseline.
pub struct UdsClient {
    s: UnixStream,
    spin: bool,
    req: UdsRequest,
    outbuf: Vec<u8>,
    inbuf: Vec<u8>,
    /// Bytes of the last request frame.
    pub req_bytes: usize,
    /// Bytes of the last response frame.
    pub resp_bytes: usize,
}

impl UdsClient {
    /// Connects to the server at `path` (retrying up to `wait` while it
    /// starts) to send `scene`.
    pub fn connect(path: &Path, spin: bool, scene: &Scene, wait: Duration) -> Result<Self, String> {
        let start = std::time::Instant::now();
        let s = loop {
            match UnixStream::connect(path) {
                Ok(s) => break s,
                Err(e) if start.elapsed() > wait => {
                    return Err(format!("connect {}: {e}", path.display()))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        };
        if spin {
            s.set_nonblocking(true).map_err(|e| e.to_string())?;
        }
        Ok(UdsClient {
            s,
            spin,
            req: UdsRequest {
                stamp_ns: 0,
                deadline_ns: 0,
                scene: Scene {
                    seq: 0,
                    ..scene.clone()
                },
            },
            outbuf: Vec::new(),
            inbuf: Vec::new(),
            req_bytes: 0,
            resp_bytes: 0,
        })
    }

    /// One round trip: encode, write, read and decode the answer into a
    /// [`Plan`]. Returns the round trip in ns (before encoding → answer
    /// decoded: serialisation is part of this transport's cost).
    pub fn round_trip(&mut self) -> Result<u64, String> {
        let t0 = monotonic_ns();
        self.req.scene.seq += 1;
        self.req.stamp_ns = t0;
        self.req.deadline_ns = t0 + 1_000_000_000;
        encode_frame(&self.req, &mut self.outbuf)?;
        self.req_bytes = self.outbuf.len();
        write_full(&mut self.s, &self.outbuf, self.spin).map_err(|e| format!("write: {e}"))?;
        let plan: Plan = read_frame(&mut self.s, &mut self.inbuf, self.spin)?;
        let t1 = monotonic_ns();
        self.resp_bytes = self.inbuf.len() + 4;
        let seq = self.req.scene.seq;
        if plan.seq != seq {
            return Err(format!("mismatched seq {} != {seq}", plan.seq));
        }
        Ok(t1 - t0)
    }
}
