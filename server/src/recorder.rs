//! `plannerd serve --record DIR`: every accepted snapshot, as the planner
//! gets it, written to a snapshot stream (`rp_proto::record`, kind
//! `KIND_SNAPSHOTS`) that `planner-train join` turns into training data.
//!
//! The request path only copies the validated snapshot into one of
//! [`RECORD_SLOTS`] preallocated buffers and hands it to a writer thread
//! over a bounded channel: no allocation, no blocking, no file I/O. When
//! every buffer is in use (the writer fell behind) the frame is dropped and
//! counted ([`Recorder::dropped`]). The writer converts the snapshot to its
//! [`Scene`] (stamps made relative to the snapshot's `stamp_ns`, which the
//! frame keeps), writes one file per client id
//! (`DIR/snap-<client_id>-<daemon start ns>.rprec`) and flushes whenever it
//! has drained the channel, so the files are complete up to the last frame
//! handed over while the daemon runs, and again when it stops.

use rp_proto::record::{RecordFrame, RecordWriter, KIND_SNAPSHOTS};
use rp_proto::{monotonic_ns, Scene, SceneSnapshot};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use tracing::warn;

/// Snapshot buffers between the request path and the writer (≈ 20 KB each).
pub const RECORD_SLOTS: usize = 256;

/// Most stream files open at once (one per client id); beyond it the
/// least recently opened is closed and a later frame of its client opens a
/// new file.
pub const MAX_OPEN_STREAMS: usize = 64;

/// Counters the writer thread shares.
#[derive(Default)]
struct Shared {
    written: AtomicU64,
    write_errors: AtomicU64,
}

/// The request path's side of the recorder.
pub struct Recorder {
    free: Receiver<Box<SceneSnapshot>>,
    full: Option<SyncSender<Box<SceneSnapshot>>>,
    shared: Arc<Shared>,
    dropped: u64,
    writer: Option<JoinHandle<()>>,
}

impl Recorder {
    /// Creates `dir` if needed, preallocates the buffers and starts the
    /// writer thread.
    pub fn start(dir: &Path) -> Result<Recorder, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("record_dir {}: {e}", dir.display()))?;
        let probe = dir.join(".plannerd-record-probe");
        std::fs::write(&probe, b"")
            .and_then(|_| std::fs::remove_file(&probe))
            .map_err(|e| format!("record_dir {}: not writable: {e}", dir.display()))?;
        let (free_tx, free) = sync_channel(RECORD_SLOTS);
        let (full, full_rx) = sync_channel(RECORD_SLOTS);
        for _ in 0..RECORD_SLOTS {
            free_tx
                .send(SceneSnapshot::new_boxed())
                .map_err(|_| "record: buffer channel closed".to_string())?;
        }
        let shared = Arc::new(Shared::default());
        let writer = {
            let shared = shared.clone();
            let dir = dir.to_path_buf();
            std::thread::Builder::new()
                .name("plannerd-record".into())
                .spawn(move || write_loop(&dir, full_rx, free_tx, &shared))
                .map_err(|e| format!("record: writer thread: {e}"))?
        };
        Ok(Recorder {
            free,
            full: Some(full),
            shared,
            dropped: 0,
            writer: Some(writer),
        })
    }

    /// Hands a copy of `snap` to the writer, or drops (and counts) it when
    /// no buffer is free. Never allocates or blocks.
    pub fn offer(&mut self, snap: &SceneSnapshot) {
        let Some(full) = &self.full else { return };
        let mut buf = match self.free.try_recv() {
            Ok(b) => b,
            Err(_) => {
                self.dropped += 1;
                return;
            }
        };
        *buf = *snap;
        match full.try_send(buf) {
            Ok(()) => {}
            // Cannot be full (as many places as buffers); a gone writer
            // loses the frame.
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    /// Frames dropped because the writer fell behind (or stopped).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Frames written so far.
    pub fn written(&self) -> u64 {
        self.shared.written.load(Ordering::Relaxed)
    }

    /// Frames that could not be converted or written.
    pub fn write_errors(&self) -> u64 {
        self.shared.write_errors.load(Ordering::Relaxed)
    }

    /// Lets the writer write what it holds, close its files and stop.
    pub fn finish(&mut self) {
        self.full = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.finish();
    }
}

/// The writer thread: frames out of `full`, buffers back into `free`.
fn write_loop(
    dir: &Path,
    full: Receiver<Box<SceneSnapshot>>,
    free: SyncSender<Box<SceneSnapshot>>,
    shared: &Shared,
) {
    let start_ns = monotonic_ns();
    let mut files: HashMap<u64, (u64, RecordWriter)> = HashMap::new();
    let mut opened = 0u64;
    let mut next = full.recv().ok();
    while let Some(snap) = next.take() {
        let ok = write_one(dir, start_ns, &snap, &mut files, &mut opened);
        let _ = free.try_send(snap);
        match ok {
            Ok(()) => shared.written.fetch_add(1, Ordering::Relaxed),
            Err(e) => {
                if shared.write_errors.fetch_add(1, Ordering::Relaxed) == 0 {
                    warn!(error = %e, "recording a snapshot failed (further failures are counted)");
                }
                0
            }
        };
        next = match full.try_recv() {
            Ok(s) => Some(s),
            Err(TryRecvError::Empty) => {
                for (_, w) in files.values_mut() {
                    let _ = w.flush();
                }
                full.recv().ok()
            }
            Err(TryRecvError::Disconnected) => None,
        };
    }
    for (_, (_, w)) in files.drain() {
        let _ = w.finish();
    }
}

fn stream_path(dir: &Path, client_id: u64, start_ns: u64) -> PathBuf {
    dir.join(format!("snap-{client_id:016x}-{start_ns}.rprec"))
}

fn write_one(
    dir: &Path,
    start_ns: u64,
    snap: &SceneSnapshot,
    files: &mut HashMap<u64, (u64, RecordWriter)>,
    opened: &mut u64,
) -> Result<(), String> {
    let scene = Scene::from_snapshot(snap).map_err(|r| format!("{r:?}"))?;
    let h = &snap.header;
    if !files.contains_key(&h.client_id) {
        if files.len() >= MAX_OPEN_STREAMS {
            let oldest = files.iter().min_by_key(|(_, (n, _))| *n).map(|(k, _)| *k);
            if let Some((_, w)) = oldest.and_then(|k| files.remove(&k)) {
                let _ = w.finish();
            }
        }
        // A client seen again after its file was closed gets a new one.
        let mut path = stream_path(dir, h.client_id, start_ns);
        let mut n = 1;
        while path.exists() {
            path = dir.join(format!("snap-{:016x}-{start_ns}-{n}.rprec", h.client_id));
            n += 1;
        }
        let w = RecordWriter::create(&path, KIND_SNAPSHOTS).map_err(|e| e.to_string())?;
        *opened += 1;
        files.insert(h.client_id, (*opened, w));
    }
    let (_, w) = files.get_mut(&h.client_id).expect("inserted above");
    let frame = RecordFrame {
        source: format!("plannerd client={:016x}", h.client_id),
        // The client's episode mark, else one stream per client.
        episode: if h.episode != 0 {
            h.episode
        } else {
            h.client_id
        },
        step: h.seq,
        stamp_ns: h.stamp_ns,
        scene,
        ego_future: Vec::new(),
        futures: Vec::new(),
        after_end: 0,
    };
    w.write(&frame).map_err(|e| e.to_string())
}
