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
/// Format version written. Version 4 is version 3 without the scene
/// parameter `lambda_d` (removed: the planner never used it). Version 3
/// files are read in both layouts they were written in (with and without
/// `lambda_d`; a frame is taken in the layout that decodes it exactly,
/// and a `lambda_d` it carries is dropped). Versions 1 and 2 hold scenes of
/// an older format and are refused with a message to re-record them.
pub const RECORD_VERSION: u32 = 4;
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
        if version != RECORD_VERSION && version != 3 {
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
        let frame = match decode_exact::<RecordFrame>(&buf) {
            Ok(f) => f,
            // Version 3 before `lambda_d` left the scene parameters.
            Err(e) if self.version == 3 => decode_exact::<v3::Frame>(&buf)
                .map(RecordFrame::from)
                .map_err(|_| e)
                .map_err(|e| err(&self.path, Some(self.index), e))?,
            Err(e) => return Err(err(&self.path, Some(self.index), e)),
        };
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

/// One frame's bytes decoded as `T`, every byte used.
fn decode_exact<T: serde::de::DeserializeOwned>(buf: &[u8]) -> Result<T, String> {
    let (v, used): (T, usize) = bincode::serde::decode_from_slice(buf, bincode::config::standard())
        .map_err(|e| e.to_string())?;
    if used != buf.len() {
        return Err("trailing bytes after the frame".into());
    }
    Ok(v)
}

/// Version 3 frames as written while the scene parameters still held
/// `lambda_d`: the same fields in the same order, read and converted,
/// never written.
mod v3 {
    use crate::scene::{Agent, BoundarySpec, GoalSpec, LaneSpec, ObstacleSpec, ParamOverrides};
    use crate::scene::{PoseSpec, Scene};
    use crate::wire::Waypoint;
    use serde::Deserialize;

    #[derive(Deserialize)]
    pub(super) struct Frame {
        source: String,
        episode: u64,
        step: u64,
        stamp_ns: u64,
        scene: SceneV3,
        ego_future: Vec<PoseSpec>,
        futures: Vec<super::AgentFuture>,
        after_end: u32,
    }

    #[derive(Deserialize)]
    struct SceneV3 {
        seq: u64,
        client_id: u64,
        flags: u32,
        episode: u64,
        scene_time_ns: u64,
        ego: Agent,
        actors: Vec<Agent>,
        goal: GoalSpec,
        lanes: Vec<LaneSpec>,
        obstacles: Vec<ObstacleSpec>,
        boundaries: Vec<BoundarySpec>,
        route: Vec<u8>,
        params: ParamsV3,
        prev_plan: Vec<Waypoint>,
        prev_plan_t: f64,
    }

    #[derive(Deserialize)]
    struct ParamsV3 {
        mode: Option<String>,
        k: Option<u16>,
        lambda_b: Option<f32>,
        lambda_c: Option<f32>,
        _lambda_d: Option<f32>,
        w_goal: Option<f32>,
        samples: Option<u16>,
        horizon: Option<u16>,
        seed: Option<u64>,
        prune_mass: Option<f32>,
        lbp_stop: Option<String>,
    }

    impl From<Frame> for super::RecordFrame {
        fn from(f: Frame) -> Self {
            let s = f.scene;
            let p = s.params;
            super::RecordFrame {
                source: f.source,
                episode: f.episode,
                step: f.step,
                stamp_ns: f.stamp_ns,
                scene: Scene {
                    seq: s.seq,
                    client_id: s.client_id,
                    flags: s.flags,
                    episode: s.episode,
                    scene_time_ns: s.scene_time_ns,
                    ego: s.ego,
                    actors: s.actors,
                    goal: s.goal,
                    lanes: s.lanes,
                    obstacles: s.obstacles,
                    boundaries: s.boundaries,
                    route: s.route,
                    params: ParamOverrides {
                        mode: p.mode,
                        k: p.k,
                        lambda_b: p.lambda_b,
                        lambda_c: p.lambda_c,
                        w_goal: p.w_goal,
                        samples: p.samples,
                        horizon: p.horizon,
                        seed: p.seed,
                        prune_mass: p.prune_mass,
                        lbp_stop: p.lbp_stop,
                    },
                    prev_plan: s.prev_plan,
                    prev_plan_t: s.prev_plan_t,
                },
                ego_future: f.ego_future,
                futures: f.futures,
                after_end: f.after_end,
            }
        }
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

    /// Version 3 files in both layouts: the current one (a version-4 file
    /// relabelled 3 reads the same) and the one with `lambda_d` in the
    /// scene parameters (two frames of a recording `planner-sim record`
    /// wrote then), whose frames keep every other field.
    #[test]
    fn version_3_reads_in_both_layouts() {
        let dir = std::env::temp_dir().join(format!("rprec-v3-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("now.rprec");
        let mut w = RecordWriter::create(&p, KIND_FUTURES).unwrap();
        w.write(&frame(4)).unwrap();
        w.finish().unwrap();
        let mut b = std::fs::read(&p).unwrap();
        assert_eq!(b[8..12], RECORD_VERSION.to_le_bytes());
        b[8..12].copy_from_slice(&3u32.to_le_bytes());
        std::fs::write(&p, &b).unwrap();
        assert_eq!(
            RecordReader::open(&p).unwrap().read_all().unwrap(),
            vec![frame(4)]
        );

        let old = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fixtures/record_v3_with_lambda_d.rprec");
        let r = RecordReader::open(&old).unwrap();
        assert_eq!((r.version, r.kind), (3, KIND_FUTURES));
        let frames = r.read_all().unwrap();
        assert_eq!(frames.len(), 2);
        for (i, f) in frames.iter().enumerate() {
            assert!(f.source.starts_with("sim template="), "{}", f.source);
            assert_eq!(f.step, i as u64);
            assert!(!f.scene.ego.history.is_empty() && !f.scene.actors.is_empty());
            assert_eq!(f.futures.len(), f.scene.actors.len());
            assert!(f.ego_future.len() >= 10, "{}", f.ego_future.len());
            assert!(f.scene.params.mode.is_some(), "{:?}", f.scene.params);
            // Futures continue from the present.
            let last = f.scene.ego.history.last().unwrap();
            let next = &f.ego_future[0];
            assert!(next.t > 0.0 && (next.x - last.x).hypot(next.y - last.y) < 5.0);
        }
        // Converted frames are written and read back as version 4.
        let q = dir.join("again.rprec");
        let mut w = RecordWriter::create(&q, KIND_FUTURES).unwrap();
        for f in &frames {
            w.write(f).unwrap();
        }
        w.finish().unwrap();
        assert_eq!(RecordReader::open(&q).unwrap().read_all().unwrap(), frames);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
