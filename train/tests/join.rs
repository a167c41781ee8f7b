//! The join step rebuilds the recorder's futures from a snapshot stream
//! (the same episode with futures stripped and monotonic stamps), exactly
//! at the stream's rate and by interpolation when every other snapshot is
//! missing; it follows a declared scene clock, never joins across an
//! episode mark and keeps the frames before an episode's end with their
//! futures completed and counted.

use rp_proto::record::RecordFrame;
use rp_sim::episode::{SimOptions, Variant};
use rp_sim::record::{record_episode, RecordSpec};
use rp_sim::scenario::{builtin_templates, scenario_for_seed};
use rp_train::join::{join, JoinError, JoinOptions};

/// Options with futures observed whole and a gap limit of `max_gap_ms`.
fn whole(max_gap_ms: u64) -> JoinOptions {
    JoinOptions {
        min_observed: 30,
        max_gap_ns: max_gap_ms * 1_000_000,
        ..JoinOptions::default()
    }
}

/// A client that stamps `ns_per_step` of monotonic time per 0.1 s step and
/// declares no clock of its own.
fn stamped(frames: &[RecordFrame], ns_per_step: u64) -> Vec<RecordFrame> {
    frames
        .iter()
        .map(|f| {
            let mut g = RecordFrame {
                stamp_ns: 5_000_000_000 + f.step * ns_per_step,
                ego_future: vec![],
                futures: vec![],
                ..f.clone()
            };
            g.scene.scene_time_ns = 0;
            g
        })
        .collect()
}

fn stream(frames: &[RecordFrame]) -> Vec<RecordFrame> {
    stamped(frames, 100_000_000)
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
    let joined = join(&snaps, &whole(250)).unwrap();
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
    let joined = join(&half, &whole(250)).unwrap();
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
    assert!(join(&half, &whole(150)).unwrap().is_empty());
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
    let opts = JoinOptions::default();
    assert!(join(&stamped(&frames, 100_000_000), &opts).is_ok());
    for (ns, want) in [(140_000_000, 1.0 / 1.4), (70_000_000, 1.0 / 0.7)] {
        match join(&stamped(&frames, ns), &opts) {
            Err(e @ JoinError::ClockMismatch { ratio, metres, .. }) => {
                assert!((ratio - want).abs() < 0.05, "{ratio} vs {want}");
                assert!(metres >= rp_train::join::CLOCK_EVIDENCE_M);
                let msg = e.to_string();
                assert!(msg.contains("stamp_ns"), "{msg}");
                assert!(msg.contains("scene_time_ns"), "{msg}");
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
    for f in &mut snaps {
        f.scene.scene_time_ns = 0;
        f.scene.episode = 0;
    }
    let alone = join(&stream(&a), &whole(250)).unwrap();
    let both = join(&snaps, &whole(250)).unwrap();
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

/// Every step of seed `seed`'s episode (no futures), and the simulator's
/// own frames with 30-step futures.
fn steps_and_truth(seed: u64) -> (Vec<RecordFrame>, Vec<RecordFrame>) {
    let tpl = builtin_templates();
    let sc = scenario_for_seed(&tpl, seed);
    let spec = |horizon| RecordSpec {
        horizon,
        stride: 1,
        episode: 1,
    };
    let opts = SimOptions::default();
    let (_, all) = record_episode(&sc, Variant::BaselineIdm, None, &opts, spec(0)).unwrap();
    let (_, truth) = record_episode(&sc, Variant::BaselineIdm, None, &opts, spec(30)).unwrap();
    (all, truth)
}

/// Wall stamps of a simulator running at 0.7× real time, with the
/// simulation's clock declared in `scene_time_ns`: the futures follow the
/// scene clock and equal the simulator's; the same stamps without the
/// declaration fail the clock check.
#[test]
fn a_declared_scene_clock_is_the_time_base() {
    let (all, truth) = steps_and_truth(10_002);
    let slow: Vec<RecordFrame> = all
        .iter()
        .map(|f| RecordFrame {
            stamp_ns: 5_000_000_000 + f.step * 142_857_143,
            ego_future: vec![],
            futures: vec![],
            ..f.clone()
        })
        .collect();
    assert!(slow.iter().all(|f| f.scene.scene_time_ns != 0));
    let joined = join(&slow, &whole(250)).unwrap();
    assert!(joined.len() > 10);
    for j in &joined {
        let t = truth.iter().find(|f| f.step == j.step).unwrap();
        assert_eq!(j.ego_future, t.ego_future, "step {}", j.step);
        assert_eq!(j.futures, t.futures, "step {}", j.step);
    }
    let undeclared = stamped(&all, 142_857_143);
    assert!(matches!(
        join(&undeclared, &whole(250)),
        Err(JoinError::ClockMismatch {
            scene_clock: false,
            ..
        })
    ));
    // A stream that declares its clock on some snapshots only is refused.
    let mut mixed = slow.clone();
    mixed[3].scene.scene_time_ns = 0;
    assert_eq!(
        join(&mixed, &whole(250)),
        Err(JoinError::MixedTimeBase {
            with: slow.len() - 1,
            without: 1
        })
    );
}

/// One continuous drive marked as two episodes half-way: no future of the
/// first crosses the mark (without the mark the same stream is joined
/// across it, since no track jumps there).
#[test]
fn an_episode_mark_is_never_joined_across() {
    let frames = episode(10_002);
    let end = frames.iter().map(|f| f.step).max().unwrap();
    let mark = end / 2;
    assert!(mark > 40, "episode of {end} steps");
    let marked: Vec<RecordFrame> = frames
        .iter()
        .map(|f| {
            let mut g = f.clone();
            g.scene.episode = if f.step < mark { 11 } else { 12 };
            g
        })
        .collect();
    let across = join(&frames, &whole(250)).unwrap();
    assert!(across.iter().any(|f| f.step < mark && f.step + 30 >= mark));
    let joined = join(&marked, &whole(250)).unwrap();
    let first: Vec<&RecordFrame> = joined.iter().filter(|f| f.step < mark).collect();
    assert!(!first.is_empty());
    for f in &first {
        assert!(
            f.step + 30 < mark,
            "step {} of episode 11 (mark {mark})",
            f.step
        );
    }
    // With partial futures, the frames just before the mark are kept with
    // their futures observed up to the mark and completed after it.
    let partial = join(&marked, &JoinOptions::default()).unwrap();
    let near: Vec<&RecordFrame> = partial
        .iter()
        .filter(|f| f.step < mark && f.step + 30 >= mark)
        .collect();
    assert!(
        near.len() >= 20,
        "{} frames kept before the mark",
        near.len()
    );
    // The second episode's frames are joined within it.
    assert!(partial
        .iter()
        .any(|f| f.step >= mark && f.scene.episode == 12));
    for f in near {
        // Observed up to the mark (step mark − 1) at most.
        assert!(f.after_end as usize >= f.step as usize + 31 - mark as usize);
    }
}

/// The last 3 s of an episode (the frames leading into its end) are kept
/// with partial futures: the observed steps are the simulator's own, the
/// rest continue at the last speed and heading (the ego brakes at
/// 3 m/s²), and `after_end` counts the completed steps.
#[test]
fn frames_before_the_end_keep_their_observed_futures() {
    let (all, truth) = steps_and_truth(10_002);
    let end = all.iter().map(|f| f.step).max().unwrap();
    let snaps = stream(&all);
    let complete = join(&snaps, &whole(250)).unwrap();
    let partial = join(&snaps, &JoinOptions::default()).unwrap();
    assert!(partial.len() > complete.len());
    // The same frames as before where the futures are observed whole.
    for c in &complete {
        let p = partial.iter().find(|p| p.step == c.step).unwrap();
        assert_eq!(p, c);
        assert_eq!(p.after_end, 0);
    }
    let mut seen = 0;
    for p in partial.iter().filter(|p| p.step + 30 > end) {
        let observed = (end - p.step) as usize;
        assert!(observed >= 1);
        // Some agent's track ends with the stream; none is observed longer.
        assert!(p.after_end as usize >= 30 - observed, "step {}", p.step);
        let t = truth.iter().find(|f| f.step == p.step).unwrap();
        let key = |q: &rp_proto::PoseSpec| (q.x, q.y, q.heading, q.speed);
        assert_eq!(
            p.ego_future[..observed].iter().map(key).collect::<Vec<_>>(),
            t.ego_future[..observed].iter().map(key).collect::<Vec<_>>(),
            "step {}",
            p.step
        );
        assert_eq!(p.ego_future.len(), 30);
        // After the last observation: braking at 3 m/s², on the same heading.
        for w in p.ego_future[observed - 1..].windows(2) {
            assert_eq!(w[1].heading, w[0].heading);
            assert!(
                (w[1].speed - (w[0].speed - 0.3).max(0.0)).abs() < 1e-4,
                "{w:?}"
            );
        }
        // No track outlives the stream: every actor's future is completed
        // from the same step on, at its last speed.
        for fu in &p.futures {
            assert_eq!(fu.poses.len(), 30);
            for w in fu.poses[observed - 1..].windows(2) {
                assert_eq!(w[1].speed, w[0].speed);
                assert_eq!(w[1].heading, w[0].heading);
            }
        }
        seen += 1;
    }
    assert!(seen >= 20, "{seen} frames in the last 3 s");
    // The frame at the very end has no future to observe: left out.
    assert!(partial.iter().all(|p| p.step < end));
    assert!(matches!(
        join(
            &snaps,
            &JoinOptions {
                min_observed: 0,
                ..JoinOptions::default()
            }
        ),
        Err(JoinError::MinObserved { .. })
    ));
}
