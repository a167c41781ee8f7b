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

use rp_proto::record::{AgentFuture, RecordFrame};
use rp_proto::PoseSpec;
use std::collections::BTreeMap;

/// One observed pose of a track.
#[derive(Debug, Clone, Copy)]
struct Obs {
    stamp: u64,
    pose: PoseSpec,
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

/// The pose of `track` at `at`, if observations bracket it closely enough.
fn pose_at(track: &[Obs], at: u64, max_gap_ns: u64, t_rel: f64) -> Option<PoseSpec> {
    let i = track.partition_point(|o| o.stamp < at);
    let hi = track.get(i)?;
    if hi.stamp == at {
        return Some(PoseSpec {
            t: t_rel,
            ..hi.pose
        });
    }
    let lo = track.get(i.checked_sub(1)?)?;
    if hi.stamp - lo.stamp > max_gap_ns {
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
/// frames that could be completed, in stamp order.
pub fn join(
    frames: &[RecordFrame],
    horizon: usize,
    dt_ns: u64,
    max_gap_ns: u64,
) -> Vec<RecordFrame> {
    let mut ego: Vec<Obs> = Vec::new();
    let mut tracks: BTreeMap<u32, Vec<Obs>> = BTreeMap::new();
    for f in frames {
        if let Some(p) = f.scene.ego.history.last() {
            ego.push(Obs {
                stamp: f.stamp_ns,
                pose: *p,
            });
        }
        for a in &f.scene.actors {
            if let Some(p) = a.history.last() {
                tracks.entry(a.id).or_default().push(Obs {
                    stamp: f.stamp_ns,
                    pose: *p,
                });
            }
        }
    }
    ego.sort_by_key(|o| o.stamp);
    for t in tracks.values_mut() {
        t.sort_by_key(|o| o.stamp);
    }
    let future = |track: &[Obs], stamp: u64| -> Option<Vec<PoseSpec>> {
        (1..=horizon)
            .map(|k| {
                let at = stamp + k as u64 * dt_ns;
                pose_at(track, at, max_gap_ns, k as f64 * dt_ns as f64 * 1e-9)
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
    out
}
