//! `plannerd serve --record DIR`: a client's snapshot stream is recorded
//! and `planner-train join` rebuilds every agent's future from it.

use rp_client::PlannerClient;
use rp_proto::record::{recording_files, RecordReader, KIND_SNAPSHOTS};
use rp_proto::{monotonic_ns, status, PoseSpec, Scene};
use rp_tests::*;
use std::time::Duration;

const DT_NS: u64 = 100_000_000;
const FRAMES: u64 = 45;
const HORIZON: usize = 30;
const EPISODE: u64 = 0x5eed;

/// Agent `id`'s pose at frame `k` of the stream (a distinct, exactly
/// representable path per agent).
fn pose(id: u32, k: u64) -> PoseSpec {
    let kf = k as f32;
    PoseSpec {
        t: 0.0,
        x: -20.0 + 8.0 * id as f32 + 1.25 * kf,
        y: if id == 0 { 0.0 } else { 3.5 },
        heading: 0.0078125 * (id as f32 + kf),
        speed: 12.5 + 0.25 * id as f32,
    }
}

/// Frame `k`: the ego and actor 3 throughout, actor 7 from frame 10 on.
fn scene_at(template: &Scene, k: u64) -> Scene {
    let mut s = template.clone();
    s.episode = EPISODE;
    let history = |id: u32| {
        (0..2u64)
            .rev()
            .filter(|back| *back <= k)
            .map(|back| PoseSpec {
                t: -(back as f64) * 0.1,
                ..pose(id, k - back)
            })
            .collect::<Vec<_>>()
    };
    s.ego.history = history(0);
    let proto = template.actors[0].clone();
    s.actors = [3u32, 7]
        .into_iter()
        .filter(|&id| id != 7 || k >= 10)
        .map(|id| {
            let mut a = proto.clone();
            a.id = id;
            a.history = history(id);
            a
        })
        .collect();
    s
}

#[test]
fn recorded_stream_joins_into_the_true_futures() {
    init();
    let dir = std::env::temp_dir().join(format!("rp-record-it-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut d = DaemonProc::start(
        &unique_service("record"),
        &["--record", dir.to_str().unwrap(), "--budget-ms", "60000"],
    );
    let client = PlannerClient::connect(&d.service).unwrap();
    let template = merge_scene();
    // Stamps on a 100 ms grid, in the recent past (within the daemon's
    // 10 s stamp window).
    let base = monotonic_ns() - 6_000_000_000;
    for k in 0..FRAMES {
        let stamp = base + k * DT_NS;
        let mut loan = client.loan().unwrap();
        scene_at(&template, k)
            .write_snapshot(stamp, stamp + 60_000_000_000, &mut loan)
            .unwrap();
        let r = loan.send().unwrap().wait(Duration::from_secs(60)).unwrap();
        assert_eq!(r.status, status::OK, "frame {k}");
    }
    // Echo pings are not traffic: not recorded.
    client.echo(Duration::from_secs(10)).unwrap();
    drop(client);
    d.signal(libc::SIGTERM);
    assert!(d.wait_exit().success());

    let files = recording_files(&dir).unwrap();
    assert_eq!(files.len(), 1, "one stream per client: {files:?}");
    let reader = RecordReader::open(&files[0]).unwrap();
    assert_eq!(reader.kind, KIND_SNAPSHOTS);
    let stream = reader.read_all().unwrap();
    assert_eq!(stream.len() as u64, FRAMES);
    for (k, f) in stream.iter().enumerate() {
        let k = k as u64;
        assert_eq!(f.stamp_ns, base + k * DT_NS);
        assert!(f.futures.is_empty() && f.ego_future.is_empty());
        let ids: Vec<u32> = f.scene.actors.iter().map(|a| a.id).collect();
        assert_eq!(ids, if k < 10 { vec![3] } else { vec![3, 7] });
        let now = f.scene.ego.history.last().unwrap();
        assert_eq!((now.t, now.x, now.y), (0.0, pose(0, k).x, pose(0, k).y));
        // The client's episode mark is the recorded episode.
        assert_eq!((f.episode, f.scene.episode), (EPISODE, EPISODE));
    }
    let whole = rp_train::join::JoinOptions {
        horizon: HORIZON,
        dt_ns: DT_NS,
        max_gap_ns: 250_000_000,
        min_observed: HORIZON,
    };
    // With partial futures: every frame but the last, the steps past the
    // stream's end completed and counted.
    let partial = rp_train::join::join(
        &stream,
        &rp_train::join::JoinOptions {
            min_observed: 1,
            ..whole
        },
    )
    .expect("joins");
    assert_eq!(partial.len() as u64, FRAMES - 1);
    for (k, f) in partial.iter().enumerate() {
        let observed = (FRAMES - 1 - k as u64).min(HORIZON as u64);
        assert_eq!(f.after_end as u64, HORIZON as u64 - observed, "frame {k}");
    }

    let joined = rp_train::join::join(&stream, &whole).expect("joins");
    // Frames 0..=14 have every agent observed over the next 30 steps.
    assert_eq!(
        joined.iter().map(|f| f.stamp_ns).collect::<Vec<_>>(),
        (0..FRAMES - HORIZON as u64)
            .map(|k| base + k * DT_NS)
            .collect::<Vec<_>>()
    );
    for (k, f) in joined.iter().enumerate() {
        let k = k as u64;
        let truth = |id: u32| -> Vec<PoseSpec> {
            (1..=HORIZON as u64)
                .map(|s| PoseSpec {
                    t: s as f64 * 0.1,
                    ..pose(id, k + s)
                })
                .collect()
        };
        let close = |a: &[PoseSpec], b: &[PoseSpec]| {
            a.len() == b.len()
                && a.iter().zip(b).all(|(p, q)| {
                    (p.t - q.t).abs() < 1e-9
                        && (p.x, p.y, p.heading, p.speed) == (q.x, q.y, q.heading, q.speed)
                })
        };
        assert!(close(&f.ego_future, &truth(0)), "ego future of frame {k}");
        assert_eq!(f.futures.len(), f.scene.actors.len());
        for fut in &f.futures {
            assert!(
                close(&fut.poses, &truth(fut.id)),
                "actor {} frame {k}",
                fut.id
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
