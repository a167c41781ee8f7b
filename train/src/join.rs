//! `planner-train join`: turns a snapshot stream (what a stack sent, with
//! monotonic stamps and track ids, no futures) into training frames by
//! building each agent's future from the later snapshots of the same track.
//!
//! Every snapshot's current poses (the last history pose of the ego and of
//! each actor, at the frame's stamp) form one track per id (the ego has its
//! own track). A frame's future at `stamp + k·dt` (k = 1..=T) is the
//! track's pose there, interpolated linearly between the two observations
//! around it (heading along the shorter arc) when they are at most
//! `max_gap_ns` apart; a frame any of whose agents cannot be completed is
//! left out.
//!
//! Two checks keep a stream from giving wrong futures silently:
//!
//! * **Jumps.** Consecutive observations of a track farther apart than
//!   its speed could carry it ([`jumps`]) break the track there, and no
//!   future is built across the break: a stream whose track ids restart
//!   (a client's next episode) is never joined across the restart.
//! * **Clock.** Over the whole stream, the distance the tracks move
//!   between observations must match their speeds times the stamps'
//!   differences ([`CLOCK_TOLERANCE`]); otherwise the stamps are not on
//!   the poses' clock (a simulator stamping wall time while it runs slower
//!   or faster than real time) and `join` fails with
//!   [`JoinError::ClockMismatch`] instead of placing futures at the wrong
//!   times.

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

/// Why a stream cannot be joined.
#[derive(Debug, Clone, PartialEq)]
pub enum JoinError {
    /// The tracks moved `ratio` times the distance their speeds and the
    /// stamps say (over `metres` of speed-implied travel).
    ClockMismatch {
        /// Observed distance / (speed × stamp difference).
        ratio: f64,
        /// The speed-implied distance the ratio is taken over, m.
        metres: f64,
    },
}

impl std::fmt::Display for JoinError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JoinError::ClockMismatch { ratio, metres } => write!(
                f,
                "stamp_ns does not follow the poses' clock: the tracks moved {ratio:.2} times \
                 what their speeds and the stamps say (over {metres:.0} m); stamp snapshots \
                 with the simulation's own time, not wall time"
            ),
        }
    }
}

impl std::error::Error for JoinError {}

/// One observed pose of a track; `segment` counts the track's breaks
/// before it (a future never crosses a break).
#[derive(Debug, Clone, Copy)]
struct Obs {
    stamp: u64,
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
    track.sort_by_key(|o| o.stamp);
    let mut segment = 0;
    for i in 0..track.len() {
        if i > 0 {
            let (a, b) = (track[i - 1], track[i]);
            let dt_s = (b.stamp - a.stamp) as f64 * 1e-9;
            if jumps(&a.pose, &b.pose, dt_s) {
                segment += 1;
            } else if b.stamp - a.stamp <= max_gap_ns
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

/// The segment of `track`'s observation at `stamp`, if there is one.
fn segment_at(track: &[Obs], stamp: u64) -> Option<u32> {
    let i = track.partition_point(|o| o.stamp < stamp);
    track.get(i).filter(|o| o.stamp == stamp).map(|o| o.segment)
}

/// The pose of `track` at `at`, if observations of `segment` bracket it
/// closely enough.
fn pose_at(track: &[Obs], at: u64, segment: u32, max_gap_ns: u64, t_rel: f64) -> Option<PoseSpec> {
    let i = track.partition_point(|o| o.stamp < at);
    let hi = track.get(i).filter(|o| o.segment == segment)?;
    if hi.stamp == at {
        return Some(PoseSpec {
            t: t_rel,
            ..hi.pose
        });
    }
    let lo = track.get(i.checked_sub(1)?)?;
    if hi.stamp - lo.stamp > max_gap_ns || lo.segment != segment {
        return None;
    }
    let w = (at - lo.stamp) as f32 / (hi.stamp - lo.stamp) as f32;
    let (a, b) = (lo.pose, hi.pose);
    Some(PoseSpec {
        t: t_rel,
        x: a.x + w * (b.x - a.x),
        y: a.y + w * (b.y - a.y),
        heading: lerp_angle(a.heading, b.heading, w),
        speed: a.speed + w * (b.speed - a.speed),
    })
}

/// Joins futures of `horizon` steps of `dt_ns` into a snapshot stream
/// (frames in any order; stamps must be distinct per track). Returns the
/// frames that could be completed, in stamp order, or why the stream's
/// stamps cannot be trusted.
pub fn join(
    frames: &[RecordFrame],
    horizon: usize,
    dt_ns: u64,
    max_gap_ns: u64,
) -> Result<Vec<RecordFrame>, JoinError> {
    let mut ego: Vec<Obs> = Vec::new();
    let mut tracks: BTreeMap<u32, Vec<Obs>> = BTreeMap::new();
    for f in frames {
        if let Some(p) = f.scene.ego.history.last() {
            ego.push(Obs {
                stamp: f.stamp_ns,
                pose: *p,
                segment: 0,
            });
        }
        for a in &f.scene.actors {
            if let Some(p) = a.history.last() {
                tracks.entry(a.id).or_default().push(Obs {
                    stamp: f.stamp_ns,
                    pose: *p,
                    segment: 0,
                });
            }
        }
    }
    let mut clock = (0.0, 0.0);
    settle_track(&mut ego, max_gap_ns, &mut clock);
    for t in tracks.values_mut() {
        settle_track(t, max_gap_ns, &mut clock);
    }
    if clock.1 >= CLOCK_EVIDENCE_M {
        let ratio = clock.0 / clock.1;
        if (ratio - 1.0).abs() > CLOCK_TOLERANCE {
            return Err(JoinError::ClockMismatch {
                ratio,
                metres: clock.1,
            });
        }
    }
    let future = |track: &[Obs], stamp: u64| -> Option<Vec<PoseSpec>> {
        let segment = segment_at(track, stamp)?;
        (1..=horizon)
            .map(|k| {
                let at = stamp + k as u64 * dt_ns;
                pose_at(
                    track,
                    at,
                    segment,
                    max_gap_ns,
                    k as f64 * dt_ns as f64 * 1e-9,
                )
            })
            .collect()
    };
    let mut out: Vec<RecordFrame> = frames
        .iter()
        .filter_map(|f| {
            let ego_future = future(&ego, f.stamp_ns)?;
            let futures = f
                .scene
                .actors
                .iter()
                .map(|a| {
                    let poses = future(tracks.get(&a.id)?, f.stamp_ns)?;
                    Some(AgentFuture { id: a.id, poses })
                })
                .collect::<Option<Vec<_>>>()?;
            Some(RecordFrame {
                ego_future,
                futures,
                ..f.clone()
            })
        })
        .collect();
    out.sort_by_key(|f| f.stamp_ns);
    Ok(out)
}
