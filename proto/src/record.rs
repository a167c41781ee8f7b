//! Recordings: the scenes a planner saw, each with the true future of every
//! agent in it, as versioned bincode-2 frames (the training data of the
//! joint model).
//!
//! # File layout (`*.rprec`)
//!
//! | bytes | what |
//! |---|---|
//! | 8 | magic `RPRECORD` |
//! | 4 | format version, u32 little endian ([`RECORD_VERSION`]) |
//! | 4 | kind, u32 little endian: [`KIND_FUTURES`] (frames carry futures) or [`KIND_SNAPSHOTS`] (a snapshot stream, futures to be joined) |
//! | … | frames, each a u32 little-endian byte length followed by that many bytes: one [`RecordFrame`] encoded with bincode 2 (`bincode::config::standard()`, serde) |
//!
//! The [`Scene`] is recorded as it is (its serde form), so recordings follow
//! the scene format. A frame is at most [`MAX_FRAME_BYTES`] long; a longer
//! length field, a truncated frame or a frame that does not decode is an
//! error naming the file and the frame index.

use crate::scene::{PoseSpec, Scene};
use serde::{Deserialize, Serialize};
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// File magic.
pub const MAGIC: [u8; 8] = *b"RPRECORD";
/// Format version written and read. Version 3 follows scene format 3
/// (right-of-way, stop lines, predicted modes, episode and scene time);
/// recordings of versions 1 and 2 hold scenes of the older format and are
/// refused with a message to re-record them.
pub const RECORD_VERSION: u32 = 3;
/// Kind code: every frame carries the agents' true futures.
pub const KIND_FUTURES: u32 = 0;
/// Kind code: a stream of snapshots as a stack sent them (no futures yet).
pub const KIND_SNAPSHOTS: u32 = 1;
/// Largest frame accepted, bytes.
pub const MAX_FRAME_BYTES: u32 = 64 << 20;
/// File name extension of recordings.
pub const EXTENSION: &str = "rprec";

/// The true future of one actor: poses at `dt, 2·dt, …` after the scene's
/// present (`t` relative to the present, > 0), in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentFuture {
    /// Track id (as in the scene).
    pub id: u32,
    /// Future poses, oldest first.
    pub poses: Vec<PoseSpec>,
}

/// One recorded step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordFrame {
    /// Where it came from (e.g. `sim template=merge-tight-slow seed=10003 ego=reactive`).
    pub source: String,
    /// Episode (or stream) number within the recording.
    pub episode: u64,
    /// Step within the episode.
    pub step: u64,
    /// Monotonic stamp of the scene's present, ns (0 when simulated).
    pub stamp_ns: u64,
    /// The scene exactly as the planner got it.
    pub scene: Scene,
    /// The ego's true future (empty in a snapshot stream).
    pub ego_future: Vec<PoseSpec>,
    /// Every actor's true future, in scene order (empty in a snapshot stream).
    pub futures: Vec<AgentFuture>,
    /// How many of the future's last steps lie after the episode ended
    /// (a collision, leaving the road, the goal or the timer): the world
    /// ran on with the actors driving as before and the ego braking at
    /// 3 m/s². In frames `planner-train join` builds: the steps past the
    /// last observation of the agent observed shortest, completed at
    /// constant speed (the ego braking at 3 m/s²). 0 for a future wholly
    /// observed (and in streams).
    pub after_end: u32,
}

impl RecordFrame {
    /// Shortest future length over the ego and the actors (0 without futures).
    pub fn min_future_len(&self) -> usize {
        self.futures
            .iter()
            .map(|f| f.poses.len())
            .fold(self.ego_future.len(), usize::min)
    }
}

/// What went wrong reading or writing a recording.
#[derive(Debug)]
pub struct RecordError {
    /// The file.
    pub path: PathBuf,
    /// Frame index (None: the header or the file itself).
    pub frame: Option<usize>,
    /// What is wrong.
    pub problem: String,
}

impl std::fmt::Display for RecordError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.frame {
            Some(i) => write!(f, "{}: frame {i}: {}", self.path.display(), self.problem),
            None => write!(f, "{}: {}", self.path.display(), self.problem),
        }
    }
}

impl std::error::Error for RecordError {}

fn err(path: &Path, frame: Option<usize>, problem: impl Into<String>) -> RecordError {
    RecordError {
        path: path.to_path_buf(),
        frame,
        problem: problem.into(),
    }
}

/// Appends frames to a recording file.
pub struct RecordWriter {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
    buf: Vec<u8>,
    frames: usize,
}

impl RecordWriter {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: &Path, kind: u32) -> Result<RecordWriter, RecordError> {
        let f = std::fs::File::create(path).map_err(|e| err(path, None, e.to_string()))?;
        let mut out = BufWriter::new(f);
        let mut head = [0u8; 16];
        head[..8].copy_from_slice(&MAGIC);
        head[8..12].copy_from_slice(&RECORD_VERSION.to_le_bytes());
        head[12..16].copy_from_slice(&kind.to_le_bytes());
        out.write_all(&head)
            .map_err(|e| err(path, None, e.to_string()))?;
        Ok(RecordWriter {
            path: path.to_path_buf(),
            out,
            buf: Vec::new(),
            frames: 0,
        })
    }

    /// Appends one frame.
    pub fn write(&mut self, frame: &RecordFrame) -> Result<(), RecordError> {
        self.buf.clear();
        bincode::serde::encode_into_std_write(frame, &mut self.buf, bincode::config::standard())
            .map_err(|e| err(&self.path, Some(self.frames), e.to_string()))?;
        if self.buf.len() > MAX_FRAME_BYTES as usize {
            return Err(err(&self.path, Some(self.frames), "frame too large"));
        }
        let n = self.buf.len() as u32;
        self.out
            .write_all(&n.to_le_bytes())
            .and_then(|_| self.out.write_all(&self.buf))
            .map_err(|e| err(&self.path, Some(self.frames), e.to_string()))?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Writes buffered frames to the file (it stays open).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.out
            .flush()
            .map_err(|e| err(&self.path, None, e.to_string()))
    }

    /// Flushes and closes the file.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.out
            .flush()
            .map_err(|e| err(&self.path, None, e.to_string()))
    }
}

/// Reads the frames of one recording file in order.
pub struct RecordReader {
    path: PathBuf,
    input: BufReader<std::fs::File>,
    /// The file's kind code.
    pub kind: u32,
    /// The file's format version.
    pub version: u32,
    index: usize,
    done: bool,
}

impl RecordReader {
    /// Opens `path` and checks its header (magic, version, kind).
    pub fn open(path: &Path) -> Result<RecordReader, RecordError> {
        let f = std::fs::File::open(path).map_err(|e| err(path, None, e.to_string()))?;
        let mut input = BufReader::new(f);
        let mut head = [0u8; 16];
        input
            .read_exact(&mut head)
            .map_err(|_| err(path, None, "too short for the 16-byte header"))?;
        if head[..8] != MAGIC {
            return Err(err(path, None, "not a recording (magic is not RPRECORD)"));
        }
        let version = u32::from_le_bytes(head[8..12].try_into().unwrap());
        if version == 1 || version == 2 {
            return Err(err(
                path,
                None,
                format!(
                    "recording format version {version} holds scenes of an older format; \
                     re-record it (planner-sim record) to get version {RECORD_VERSION}"
                ),
            ));
        }
        if version != RECORD_VERSION {
            return Err(err(
                path,
                None,
                format!("recording format version {version} is not {RECORD_VERSION}"),
            ));
        }
        let kind = u32::from_le_bytes(head[12..16].try_into().unwrap());
        if kind != KIND_FUTURES && kind != KIND_SNAPSHOTS {
            return Err(err(path, None, format!("unknown recording kind {kind}")));
        }
        Ok(RecordReader {
            path: path.to_path_buf(),
            input,
            kind,
            version,
            index: 0,
            done: false,
        })
    }

    /// The next frame, `None` at a clean end of file.
    pub fn next_frame(&mut self) -> Result<Option<RecordFrame>, RecordError> {
        if self.done {
            return Ok(None);
        }
        let mut len = [0u8; 4];
        match read_full(&mut self.input, &mut len) {
            Ok(0) => {
                self.done = true;
                return Ok(None);
            }
            Ok(4) => {}
            Ok(_) => return Err(err(&self.path, Some(self.index), "truncated length field")),
            Err(e) => return Err(err(&self.path, Some(self.index), e.to_string())),
        }
        let n = u32::from_le_bytes(len);
        if n > MAX_FRAME_BYTES {
            return Err(err(
                &self.path,
                Some(self.index),
                format!("frame length {n} exceeds {MAX_FRAME_BYTES}"),
            ));
        }
        let mut buf = vec![0u8; n as usize];
        self.input
            .read_exact(&mut buf)
            .map_err(|_| err(&self.path, Some(self.index), "truncated frame"))?;
        let bad = |e: bincode::error::DecodeError| err(&self.path, Some(self.index), e.to_string());
        let (frame, used): (RecordFrame, usize) =
            bincode::serde::decode_from_slice(&buf, bincode::config::standard()).map_err(bad)?;
        if used != buf.len() {
            return Err(err(
                &self.path,
                Some(self.index),
                "trailing bytes after the frame",
            ));
        }
        self.index += 1;
        Ok(Some(frame))
    }

    /// Every remaining frame.
    pub fn read_all(mut self) -> Result<Vec<RecordFrame>, RecordError> {
        let mut v = Vec::new();
        while let Some(f) = self.next_frame()? {
            v.push(f);
        }
        Ok(v)
    }
}

fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..])? {
            0 => break,
            n => got += n,
        }
    }
    Ok(got)
}

/// The recording files (`*.rprec`) of a directory, sorted by name; a file
/// path is returned as itself.
pub fn recording_files(path: &Path) -> Result<Vec<PathBuf>, RecordError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let rd = std::fs::read_dir(path).map_err(|e| err(path, None, e.to_string()))?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == EXTENSION))
        .collect();
    v.sort();
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Agent;

    fn frame(step: u64) -> RecordFrame {
        let pose = |t: f64, x: f32| PoseSpec {
            t,
            x,
            y: 0.5,
            heading: 0.1,
            speed: 3.0,
        };
        RecordFrame {
            source: "test".into(),
            episode: 7,
            step,
            stamp_ns: 0,
            scene: Scene {
                seq: step,
                client_id: 0,
                flags: 0,
                ego: Agent {
                    predictions: Vec::new(),
                    id: 0,
                    class: Default::default(),
                    length: 4.6,
                    width: 1.9,
                    history: vec![pose(-0.1, 0.0), pose(0.0, 0.3)],
                },
                actors: vec![],
                goal: Default::default(),
                lanes: vec![],
                obstacles: vec![],
                params: Default::default(),
                prev_plan: vec![],
                ..Default::default()
            },
            ego_future: vec![pose(0.1, 0.6), pose(0.2, 0.9)],
            futures: vec![AgentFuture {
                id: 3,
                poses: vec![pose(0.1, 5.0)],
            }],
            after_end: step as u32,
        }
    }

    #[test]
    fn round_trip_and_errors() {
        let dir = std::env::temp_dir().join(format!("rprec-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.rprec");
        let mut w = RecordWriter::create(&p, KIND_FUTURES).unwrap();
        for s in 0..3 {
            w.write(&frame(s)).unwrap();
        }
        w.finish().unwrap();
        let r = RecordReader::open(&p).unwrap();
        assert_eq!(r.kind, KIND_FUTURES);
        let got = r.read_all().unwrap();
        assert_eq!(got, (0..3).map(frame).collect::<Vec<_>>());
        assert_eq!(got[0].min_future_len(), 1);
        assert_eq!(recording_files(&dir).unwrap(), vec![p.clone()]);
        // Truncated: the last frame is cut short.
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        let e = RecordReader::open(&p).unwrap().read_all().unwrap_err();
        assert_eq!(e.frame, Some(2));
        assert!(e.problem.contains("truncated"), "{e}");
        // Versions 1 and 2 hold older scenes: refused, asking to re-record.
        for old in [1u32, 2] {
            let mut b = bytes.clone();
            b[8..12].copy_from_slice(&old.to_le_bytes());
            std::fs::write(&p, &b).unwrap();
            let e = RecordReader::open(&p).err().unwrap();
            assert!(e.to_string().contains("re-record"), "{e}");
        }
        // Unknown version.
        let mut b2 = bytes.clone();
        b2[8] = 9;
        std::fs::write(&p, &b2).unwrap();
        let e = RecordReader::open(&p).err().unwrap();
        assert!(e.to_string().contains("version 9"), "{e}");
        // Not a recording.
        std::fs::write(&p, b"hello world, not a recording").unwrap();
        assert!(RecordReader::open(&p).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
