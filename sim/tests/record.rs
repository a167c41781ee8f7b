//! The recorder: futures equal the simulator's own trajectories, frames
//! round-trip through the file format, and the ego mix is seeded.

use rp_proto::record::{RecordReader, RecordWriter, KIND_FUTURES};
use rp_sim::backend::InProcess;
use rp_sim::episode::{run_episode, SimOptions, Variant};
use rp_sim::record::{ego_mix, record_episode, RecordSpec};
use rp_sim::scenario::{builtin_templates, scenario_for_seed};

#[test]
fn futures_match_the_simulated_trajectories() {
    let tpl = builtin_templates();
    let opts = SimOptions {
        samples: 16,
        ..SimOptions::default()
    };
    let horizon = 30;
    for (seed, variant) in [
        (10_003u64, Variant::BaselineIdm),
        (10_006, Variant::Reactive),
    ] {
        let sc = scenario_for_seed(&tpl, seed);
        let mut b1 = InProcess::new(rp_planner::Weights::default(), None).unwrap();
        let mut b2 = InProcess::new(rp_planner::Weights::default(), None).unwrap();
        let (backend1, backend2): (
            Option<&mut dyn rp_sim::backend::PlannerBackend>,
            Option<&mut dyn rp_sim::backend::PlannerBackend>,
        ) = if variant == Variant::BaselineIdm {
            (None, None)
        } else {
            (Some(&mut b1), Some(&mut b2))
        };
        let (res, frames) = record_episode(
            &sc,
            variant,
            backend1,
            &opts,
            RecordSpec {
                horizon,
                stride: 1,
                episode: seed,
            },
        )
        .unwrap();
        // The same episode again, with the renderer's per-step boxes.
        let mut boxes = Vec::new();
        let res2 = run_episode(&sc, variant, backend2, &opts, Some(&mut boxes)).unwrap();
        assert_eq!(
            (res.outcome, res.time_s, res.goal_m, res.plans),
            (res2.outcome, res2.time_s, res2.goal_m, res2.plans),
            "recording must not change the episode"
        );
        assert!(frames.len() > 10, "{} frames", frames.len());
        // The world after the last step is boxes[end].
        let end = boxes.len() - 1;
        // Every step of the episode at most (actors leaving the map cut
        // some); the last ones' futures run past the end.
        assert!(frames.len() <= end);
        assert!(
            frames.iter().any(|f| f.after_end > 0),
            "no frame records past the end"
        );
        let mut past_end_checked = 0;
        for fr in &frames {
            let s = fr.step as usize;
            assert_eq!(fr.after_end as usize, (s + horizon).saturating_sub(end));
            let inside = horizon - fr.after_end as usize;
            // Past the end the ego brakes at 3 m/s² along its heading.
            // (s < end, so at least the first future step is inside.)
            let mut prev = fr.ego_future[inside - 1];
            for p in &fr.ego_future[inside..] {
                assert!(p.speed <= prev.speed && prev.speed - p.speed <= 0.3 + 1e-4);
                assert_eq!(p.heading, prev.heading);
                prev = *p;
                past_end_checked += 1;
            }
            assert_eq!(fr.ego_future.len(), horizon);
            assert_eq!(fr.futures.len(), fr.scene.actors.len());
            let now = fr.scene.ego.history.last().unwrap();
            assert_eq!(
                (now.x, now.y),
                (boxes[s].ego.center.x as f32, boxes[s].ego.center.y as f32)
            );
            for (k, p) in fr.ego_future.iter().enumerate().take(inside) {
                let b = &boxes[s + k + 1].ego;
                assert_eq!(
                    (p.x, p.y, p.heading),
                    (b.center.x as f32, b.center.y as f32, b.heading as f32)
                );
                assert!((p.t - 0.1 * (k + 1) as f64).abs() < 1e-12);
            }
            for f in &fr.futures {
                assert_eq!(f.poses.len(), horizon);
                for (k, p) in f.poses.iter().enumerate().take(inside) {
                    let (_, b) = boxes[s + k + 1]
                        .actors
                        .iter()
                        .find(|(i, _)| *i + 1 == f.id as usize)
                        .expect("actor still active");
                    assert_eq!(
                        (p.x, p.y, p.heading),
                        (b.center.x as f32, b.center.y as f32, b.heading as f32)
                    );
                }
            }
        }
        assert!(past_end_checked > 0);
        // Through the file format and back.
        let dir = std::env::temp_dir().join(format!("rp-sim-record-{}-{seed}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("ep.rprec");
        let mut w = RecordWriter::create(&path, KIND_FUTURES).unwrap();
        for f in &frames {
            w.write(f).unwrap();
        }
        w.finish().unwrap();
        assert_eq!(
            RecordReader::open(&path).unwrap().read_all().unwrap(),
            frames
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn ego_mix_is_seeded_and_mixed() {
    let base = SimOptions::default();
    let a = ego_mix(10_000, &base);
    assert_eq!(a, ego_mix(10_000, &base));
    let names: std::collections::BTreeSet<String> = (10_000..10_100)
        .map(|s| ego_mix(s, &base).0.name())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
    let goals: Vec<f32> = (10_000..10_100)
        .map(|s| ego_mix(s, &base).1.w_goal.unwrap())
        .collect();
    assert!(goals.iter().any(|&g| g < 2.0) && goals.iter().any(|&g| g > 5.0));
}
