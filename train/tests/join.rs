//! The join step rebuilds the recorder's futures from a snapshot stream
//! (the same episode with futures stripped and monotonic stamps), exactly
//! at the stream's rate and by interpolation when every other snapshot is
//! missing.

use rp_proto::record::RecordFrame;
use rp_sim::episode::{SimOptions, Variant};
use rp_sim::record::{record_episode, RecordSpec};
use rp_sim::scenario::{builtin_templates, scenario_for_seed};
use rp_train::join::{join, JoinError};

fn stream(frames: &[RecordFrame]) -> Vec<RecordFrame> {
    frames
        .iter()
        .map(|f| RecordFrame {
            stamp_ns: 5_000_000_000 + f.step * 100_000_000,
            ego_future: vec![],
            futures: vec![],
            ..f.clone()
        })
        .collect()
}

#[test]
fn join_rebuilds_futures() {
    let tpl = builtin_templates();
    let sc = scenario_for_seed(&tpl, 10_002);
    // Horizon 0: every step of the episode, the last ones included.
    let (_, all) = record_episode(
        &sc,
        Variant::BaselineIdm,
        None,
        &SimOptions::default(),
        RecordSpec {
            horizon: 0,
            stride: 1,
            episode: 1,
        },
    )
    .unwrap();
    let (_, truth) = record_episode(
        &sc,
        Variant::BaselineIdm,
        None,
        &SimOptions::default(),
        RecordSpec {
            horizon: 30,
            stride: 1,
            episode: 1,
        },
    )
    .unwrap();
    let snaps = stream(&all);
    let joined = join(&snaps, 30, 100_000_000, 250_000_000).unwrap();
    // Frames whose actors later leave the sensed set cannot be completed
    // from the stream (the simulator knows those futures, a stack does not).
    assert!(
        joined.len() * 4 >= truth.len(),
        "{} of {}",
        joined.len(),
        truth.len()
    );
    assert!(joined.len() <= truth.len());
    let by_step = |s: u64| truth.iter().find(|f| f.step == s);
    let mut compared = 0;
    for j in &joined {
        let t = by_step(j.step).expect("a joined frame has a true future");
        let key = |p: &rp_proto::PoseSpec| (p.x, p.y, p.heading, p.speed);
        assert_eq!(
            j.ego_future.iter().map(key).collect::<Vec<_>>(),
            t.ego_future.iter().map(key).collect::<Vec<_>>()
        );
        for (a, b) in j.futures.iter().zip(&t.futures) {
            assert_eq!(a.id, b.id);
            assert_eq!(
                a.poses.iter().map(key).collect::<Vec<_>>(),
                b.poses.iter().map(key).collect::<Vec<_>>()
            );
            for (p, q) in a.poses.iter().zip(&b.poses) {
                assert!((p.t - q.t).abs() < 1e-9);
            }
        }
        compared += 1;
    }
    assert!(compared > 10);
    // Every other snapshot dropped: the odd steps are interpolated.
    let half: Vec<RecordFrame> = snaps.iter().filter(|f| f.step % 2 == 0).cloned().collect();
    let joined = join(&half, 30, 100_000_000, 250_000_000).unwrap();
    assert!(!joined.is_empty());
    for j in &joined {
        let t = by_step(j.step).unwrap();
        for (p, q) in j.ego_future.iter().zip(&t.ego_future) {
            assert!(
                (p.x - q.x).hypot(p.y - q.y) < 0.1,
                "step {}: {p:?} vs {q:?}",
                j.step
            );
        }
    }
    // A gap wider than allowed is not bridged.
    assert!(join(&half, 30, 100_000_000, 150_000_000)
        .unwrap()
        .is_empty());
}

fn episode(seed: u64) -> Vec<RecordFrame> {
    let tpl = builtin_templates();
    let sc = scenario_for_seed(&tpl, seed);
    let spec = RecordSpec {
        horizon: 0,
        stride: 1,
        episode: seed,
    };
    record_episode(
        &sc,
        Variant::BaselineIdm,
        None,
        &SimOptions::default(),
        spec,
    )
    .unwrap()
    .1
}

/// Stamps that do not advance with the poses (a simulator stamping wall
/// time while it runs at 0.7× real time, or 1.4×) fail the join, naming
/// the ratio; the simulation's own clock joins.
#[test]
fn stamps_off_the_poses_clock_fail_loudly() {
    let frames = episode(10_002);
    let stamped = |ns_per_step: u64| -> Vec<RecordFrame> {
        frames
            .iter()
            .map(|f| RecordFrame {
                stamp_ns: 5_000_000_000 + f.step * ns_per_step,
                ego_future: vec![],
                futures: vec![],
                ..f.clone()
            })
            .collect()
    };
    assert!(join(&stamped(100_000_000), 30, 100_000_000, 250_000_000).is_ok());
    for (ns, want) in [(140_000_000, 1.0 / 1.4), (70_000_000, 1.0 / 0.7)] {
        match join(&stamped(ns), 30, 100_000_000, 250_000_000) {
            Err(JoinError::ClockMismatch { ratio, metres }) => {
                assert!((ratio - want).abs() < 0.05, "{ratio} vs {want}");
                assert!(metres >= rp_train::join::CLOCK_EVIDENCE_M);
                let msg = JoinError::ClockMismatch { ratio, metres }.to_string();
                assert!(msg.contains("stamp_ns"), "{msg}");
            }
            other => panic!("{ns} ns per step: {other:?}"),
        }
    }
}

/// Two episodes of one client back to back, track ids restarting 100 ms
/// after the first ended: no future is built across the restart, so every
/// joined frame of the first episode is one its own stream completes.
#[test]
fn a_restarted_stream_is_not_joined_across_the_restart() {
    // The same episode again (every track id recurs), the ego's track
    // alone (so every frame of it can be completed but for the end).
    let ego_only = |mut frames: Vec<RecordFrame>| {
        for f in &mut frames {
            f.scene.actors.clear();
        }
        frames
    };
    let (a, b) = (ego_only(episode(10_002)), ego_only(episode(10_002)));
    let a_end = a.iter().map(|f| f.step).max().unwrap();
    let mut snaps = stream(&a);
    let b_start = 5_000_000_000 + (a_end + 1) * 100_000_000;
    snaps.extend(b.iter().map(|f| RecordFrame {
        stamp_ns: b_start + f.step * 100_000_000,
        ego_future: vec![],
        futures: vec![],
        ..f.clone()
    }));
    let alone = join(&stream(&a), 30, 100_000_000, 250_000_000).unwrap();
    let both = join(&snaps, 30, 100_000_000, 250_000_000).unwrap();
    let first: Vec<&RecordFrame> = both.iter().filter(|f| f.stamp_ns < b_start).collect();
    assert!(!first.is_empty());
    // Exactly the frames the first episode completes on its own (none of
    // its last 3 s borrows the second episode's poses).
    assert_eq!(first.len(), alone.len());
    for (j, k) in first.iter().zip(&alone) {
        assert_eq!(j.step, k.step);
        assert!(j.step + 30 <= a_end, "step {} of {a_end}", j.step);
    }
}
