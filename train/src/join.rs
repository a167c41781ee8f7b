//! `planner-train join`: turns a snapshot stream (what a stack sent, with
//! track ids, no futures) into training frames by building each agent's
//! future from the later snapshots of the same track.
//!
//! **Time base.** A frame's time is its scene's `scene_time_ns` (the
//! client's own clock, e.g. simulation time) when the stream declares one
//! on every snapshot, else its monotonic `stamp_ns` (a stream declaring it
//! on some snapshots only is refused: [`JoinError::MixedTimeBase`]).
//!
//! **Episodes.** Tracks are per episode (the scene's `episode` mark): the
//! ego has one track per episode, each actor one per (episode, id), and no
//! future is built across an episode boundary.
//!
//! Every snapshot's current poses (the last history pose of the ego and of
//! each actor, at the frame's time) form the tracks. A frame's future at
//! `time + k·dt` (k = 1..=T) is the track's pose there, interpolated
//! linearly between the two observations around it (heading along the
//! shorter arc) when they are at most `max_gap_ns` apart.
//!
//! **Partial futures.** A track ends where the stream stops observing it
//! (the episode ended, in a collision or at its goal; the actor left the
//! sensed set). A frame is kept when every agent's future is observed for
//! at least [`JoinOptions::min_observed`] steps; the rest of each future
//! is completed as `planner-sim record` completes the steps after an
//! episode's end — the actors driving on at their last speed and heading,
//! the ego braking at [`EGO_BRAKE_MPS2`] — and the frame's `after_end`
//! counts the completed steps of its shortest observed future (the mask:
//! steps `T − after_end ..` of some agent are not observed).
//!
//! Two checks keep a stream from giving wrong futures silently:
//!
//! * **Jumps.** Consecutive observations of a track farther apart than
//!   its speed could carry it ([`jumps`]) break the track there, and no
//!   future is built across the break: a stream without episode marks
//!   whose track ids restart (a client's next episode) is not joined
//!   across the restart.
//! * **Clock.** Over the whole stream, the distance the tracks move
//!   between observations must match their speeds times the time base's
//!   differences ([`CLOCK_TOLERANCE`]); otherwise the stamps are not on
//!   the poses' clock (a simulator stamping wall time while it runs slower
//!   or faster than real time, without declaring its own clock) and `join`
//!   fails with [`JoinError::ClockMismatch`] instead of placing futures at
//!   the wrong times.

use rp_proto::record::{AgentFuture, RecordFrame};
use rp_proto::PoseSpec;
use std::collections::BTreeMap;

/// How far the stream's distance-over-speed ratio may fall from 1 before
/// `join` refuses the stream: ±25 % (a chord is shorter than its arc and
/// speeds are noisy, but a clock off by a quarter is not noise).
pub const CLOCK_TOLERANCE: f64 = 0.25;

/// Least speed-implied distance, m, over the whole stream before the
/// clock check judges it (a parked stream says nothing about its clock).
pub const CLOCK_EVIDENCE_M: f64 = 50.0;

/// Speeds below this (m/s, both ends of a pair) are left out of the clock
/// check: a standing car's position noise is no motion.
const CLOCK_MIN_SPEED: f32 = 2.0;

/// The ego's deceleration over the completed steps of a partial future,
/// m/s² (as `planner-sim record` brakes the ego after an episode's end).
pub const EGO_BRAKE_MPS2: f32 = 3.0;

/// What `join` builds: the futures' grid and which frames it keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JoinOptions {
    /// Future steps per agent (T).
    pub horizon: usize,
    /// Step of the futures, ns.
    pub dt_ns: u64,
    /// Largest gap between two observations of a track that is
    /// interpolated, ns.
    pub max_gap_ns: u64,
    /// Least observed future steps of every agent for a frame to be kept
    /// (1..=T; T keeps only frames whose futures are observed whole).
    pub min_observed: usize,
}

impl Default for JoinOptions {
    /// 30 steps of 100 ms, gaps up to 250 ms, frames with at least one
    /// observed step per agent.
    fn default() -> Self {
        JoinOptions {
            horizon: 30,
            dt_ns: 100_000_000,
            max_gap_ns: 250_000_000,
            min_observed: 1,
        }
    }
}

/// Why a stream cannot be joined.
#[derive(Debug, Clone, PartialEq)]
pub enum JoinError {
    /// The tracks moved `ratio` times the distance their speeds and the
    /// time base say (over `metres` of speed-implied travel).
    ClockMismatch {
        /// Observed distance / (speed × time difference).
        ratio: f64,
        /// The speed-implied distance the ratio is taken over, m.
        metres: f64,
        /// Whether the time base was the scenes' own clock
        /// (`scene_time_ns`) rather than `stamp_ns`.
        scene_clock: bool,
    },
    /// Some snapshots declare their own clock (`scene_time_ns`) and
    /// others do not: their times are not comparable.
    MixedTimeBase {
        /// Snapshots with `scene_time_ns`.
        with: usize,
        /// Snapshots without it.
        without: usize,
    },
    /// [`JoinOptions::min_observed`] is outside 1..=horizon.
    MinObserved {
        /// The value given.
        min_observed: usize,
        /// The horizon.
        horizon: usize,
    },
}

impl std::fmt::Display for JoinError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JoinError::ClockMismatch {
                ratio,
                metres,
                scene_clock: false,
            } => write!(
                f,
                "stamp_ns does not follow the poses' clock: the tracks moved {ratio:.2} times \
                 what their speeds and the stamps say (over {metres:.0} m); a client whose \
                 clock is not real time declares it in scene_time_ns (e.g. simulation time)"
            ),
            JoinError::ClockMismatch {
                ratio,
                metres,
                scene_clock: true,
            } => write!(
                f,
                "scene_time_ns does not follow the poses' clock: the tracks moved {ratio:.2} \
                 times what their speeds and the scene times say (over {metres:.0} m)"
            ),
            JoinError::MixedTimeBase { with, without } => write!(
                f,
                "{with} snapshots declare scene_time_ns and {without} do not: a stream has \
                 one time base (set scene_time_ns on every snapshot, never 0, or on none)"
            ),
            JoinError::MinObserved {
                min_observed,
                horizon,
            } => write!(
                f,
                "min_observed must be 1..={horizon} steps (the horizon), not {min_observed}"
            ),
        }
    }
}

impl std::error::Error for JoinError {}

/// One observed pose of a track; `segment` counts the track's breaks
/// before it (a future never crosses a break).
#[derive(Debug, Clone, Copy)]
struct Obs {
    time: u64,
    pose: PoseSpec,
    segment: u32,
}

/// Whether going from `a` to `b` in `dt_s` is a jump no vehicle makes:
/// farther than twice its faster speed carries it, plus 5 m.
pub fn jumps(a: &PoseSpec, b: &PoseSpec, dt_s: f64) -> bool {
    let d = ((b.x - a.x) as f64).hypot((b.y - a.y) as f64);
    d > 2.0 * a.speed.max(b.speed).max(0.0) as f64 * dt_s + 5.0
}

/// Sorts a track, numbers its segments, and adds its pairs' observed and
/// speed-implied distances to `clock`.
fn settle_track(track: &mut [Obs], max_gap_ns: u64, clock: &mut (f64, f64)) {
    track.sort_by_key(|o| o.time);
    let mut segment = 0;
    for i in 0..track.len() {
        if i > 0 {
            let (a, b) = (track[i - 1], track[i]);
            let dt_s = (b.time - a.time) as f64 * 1e-9;
            if jumps(&a.pose, &b.pose, dt_s) {
                segment += 1;
            } else if b.time - a.time <= max_gap_ns
                && a.pose.speed.min(b.pose.speed) >= CLOCK_MIN_SPEED
            {
                let d = ((b.pose.x - a.pose.x) as f64).hypot((b.pose.y - a.pose.y) as f64);
                clock.0 += d;
                clock.1 += 0.5 * (a.pose.speed + b.pose.speed) as f64 * dt_s;
            }
        }
        track[i].segment = segment;
    }
}

fn lerp_angle(a: f32, b: f32, w: f32) -> f32 {
    let mut d = b - a;
    while d > std::f32::consts::PI {
        d -= std::f32::consts::TAU;
    }
    while d < -std::f32::consts::PI {
        d += std::f32::consts::TAU;
    }
    a + w * d
}

/// The segment of `track`'s observation at `time`, if there is one.
fn segment_at(track: &[Obs], time: u64) -> Option<u32> {
    let i = track.partition_point(|o| o.time < time);
    track.get(i).filter(|o| o.time == time).map(|o| o.segment)
}

/// The pose of `track` at `at`, if observations of `segment` bracket it
/// closely enough.
fn pose_at(track: &[Obs], at: u64, segment: u32, max_gap_ns: u64, t_rel: f64) -> Option<PoseSpec> {
    let i = track.partition_point(|o| o.time < at);
    let hi = track.get(i).filter(|o| o.segment == segment)?;
    if hi.time == at {
        return Some(PoseSpec {
            t: t_rel,
            ..hi.pose
        });
    }
    let lo = track.get(i.checked_sub(1)?)?;
    if hi.time - lo.time > max_gap_ns || lo.segment != segment {
        return None;
    }
    let w = (at - lo.time) as f32 / (hi.time - lo.time) as f32;
    let (a, b) = (lo.pose, hi.pose);
    Some(PoseSpec {
        t: t_rel,
        x: a.x + w * (b.x - a.x),
        y: a.y + w * (b.y - a.y),
        heading: lerp_angle(a.heading, b.heading, w),
        speed: a.speed + w * (b.speed - a.speed),
    })
}

/// Completes `poses` (observed, at least one) to `horizon` steps of `dt_s`:
/// on along the last pose's heading, decelerating at `brake` m/s² (0: at
/// constant speed) down to standstill.
fn complete(poses: &mut Vec<PoseSpec>, horizon: usize, dt_s: f64, brake: f32) {
    while poses.len() < horizon {
        let last = *poses.last().expect("at least one observed pose");
        let dt = dt_s as f32;
        let v = (last.speed - brake * dt).max(0.0);
        let ds = 0.5 * (last.speed + v) * dt;
        poses.push(PoseSpec {
            t: last.t + dt_s,
            x: last.x + ds * last.heading.cos(),
            y: last.y + ds * last.heading.sin(),
            heading: last.heading,
            speed: v,
        });
    }
}

/// The time base of a stream: whether every frame declares its scene's
/// own clock (`true`), none does (`false`), or it is mixed (an error).
fn scene_clock(frames: &[RecordFrame]) -> Result<bool, JoinError> {
    let with = frames.iter().filter(|f| f.scene.scene_time_ns != 0).count();
    match (with, frames.len() - with) {
        (0, _) => Ok(false),
        (_, 0) => Ok(true),
        (with, without) => Err(JoinError::MixedTimeBase { with, without }),
    }
}

/// Joins futures into a snapshot stream (frames in any order; times must
/// be distinct per track and episode). Returns the frames whose agents
/// are each observed for at least `opts.min_observed` future steps, their
/// futures completed to the horizon (see the module docs), in stamp
/// order; or why the stream's times cannot be trusted.
pub fn join(frames: &[RecordFrame], opts: &JoinOptions) -> Result<Vec<RecordFrame>, JoinError> {
    let JoinOptions {
        horizon,
        dt_ns,
        max_gap_ns,
        min_observed,
    } = *opts;
    if min_observed == 0 || min_observed > horizon {
        return Err(JoinError::MinObserved {
            min_observed,
            horizon,
        });
    }
    let on_scene_clock = scene_clock(frames)?;
    let time = |f: &RecordFrame| {
        if on_scene_clock {
            f.scene.scene_time_ns
        } else {
            f.stamp_ns
        }
    };
    let mut egos: BTreeMap<u64, Vec<Obs>> = BTreeMap::new();
    let mut tracks: BTreeMap<(u64, u32), Vec<Obs>> = BTreeMap::new();
    for f in frames {
        let (ep, at) = (f.scene.episode, time(f));
        if let Some(p) = f.scene.ego.history.last() {
            egos.entry(ep).or_default().push(Obs {
                time: at,
                pose: *p,
                segment: 0,
            });
        }
        for a in &f.scene.actors {
            if let Some(p) = a.history.last() {
                tracks.entry((ep, a.id)).or_default().push(Obs {
                    time: at,
                    pose: *p,
                    segment: 0,
                });
            }
        }
    }
    let mut clock = (0.0, 0.0);
    for t in egos.values_mut().chain(tracks.values_mut()) {
        settle_track(t, max_gap_ns, &mut clock);
    }
    if clock.1 >= CLOCK_EVIDENCE_M {
        let ratio = clock.0 / clock.1;
        if (ratio - 1.0).abs() > CLOCK_TOLERANCE {
            return Err(JoinError::ClockMismatch {
                ratio,
                metres: clock.1,
                scene_clock: on_scene_clock,
            });
        }
    }
    let dt_s = dt_ns as f64 * 1e-9;
    // The observed part of a track's future from `at` (up to the horizon),
    // None when fewer than `min_observed` steps are observed.
    let observed = |track: &[Obs], at: u64| -> Option<Vec<PoseSpec>> {
        let segment = segment_at(track, at)?;
        let poses: Vec<PoseSpec> = (1..=horizon)
            .map_while(|k| {
                pose_at(
                    track,
                    at + k as u64 * dt_ns,
                    segment,
                    max_gap_ns,
                    k as f64 * dt_s,
                )
            })
            .collect();
        (poses.len() >= min_observed).then_some(poses)
    };
    let mut out: Vec<RecordFrame> = frames
        .iter()
        .filter_map(|f| {
            let (ep, at) = (f.scene.episode, time(f));
            let mut ego_future = observed(egos.get(&ep)?, at)?;
            let mut shortest = ego_future.len();
            let mut futures = f
                .scene
                .actors
                .iter()
                .map(|a| {
                    let poses = observed(tracks.get(&(ep, a.id))?, at)?;
                    shortest = shortest.min(poses.len());
                    Some(AgentFuture { id: a.id, poses })
                })
                .collect::<Option<Vec<_>>>()?;
            complete(&mut ego_future, horizon, dt_s, EGO_BRAKE_MPS2);
            for fu in &mut futures {
                complete(&mut fu.poses, horizon, dt_s, 0.0);
            }
            Some(RecordFrame {
                ego_future,
                futures,
                after_end: (horizon - shortest) as u32,
                ..f.clone()
            })
        })
        .collect();
    out.sort_by_key(|f| f.stamp_ns);
    Ok(out)
}
