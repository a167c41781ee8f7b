//! The join step rebuilds the recorder's futures from a snapshot stream
//! (the same episode with futures stripped and monotonic stamps), exactly
//! at the stream's rate and by interpolation when every other snapshot is
//! missing.

use rp_proto::record::RecordFrame;
use rp_sim::episode::{SimOptions, Variant};
use rp_sim::record::{record_episode, RecordSpec};
use rp_sim::scenario::{builtin_templates, scenario_for_seed};
use rp_train::join::join;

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
    let joined = join(&snaps, 30, 100_000_000, 250_000_000);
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
    let joined = join(&half, 30, 100_000_000, 250_000_000);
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
    assert!(join(&half, 30, 100_000_000, 150_000_000).is_empty());
}
