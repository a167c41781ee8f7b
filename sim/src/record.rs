//! Recordings for training the joint model (`planner-sim record`): every
//! step of every episode, the scene the ego's planner got and the true
//! future of every agent in it (the ego included) over the horizon, as
//! [`rp_proto::record`] frames.
//!
//! The ego is driven by a mix of planner variants and the simulator's
//! IDM baseline, with perturbed goal weight and interaction weight (assertive
//! and timid egos), chosen from the scenario seed ([`ego_mix`]).

use crate::backend::PlannerBackend;
use crate::episode::{run_episode_observed, EpisodeResult, SimOptions, Variant, Watch};
use crate::rng::{mix, Rng};
use crate::scenario::Scenario;
use crate::world::{Pose, World, DT};
use rp_proto::record::{AgentFuture, RecordFrame};
use rp_proto::{PoseSpec, Scene};

/// Training seeds start here (disjoint from `val` 0..50 and `test` 50..300).
pub const TRAIN_SEEDS_START: u64 = 10_000;

/// The ego driver of a recorded episode and its perturbation, from the seed:
/// reactive 35 %, non-reactive 25 %, interpolated (k = 0.4·K) 15 %,
/// IDM baseline (`baseline-idm`) 25 %; the planner variants' goal weight and λ_b scaled by
/// log-uniform factors in [0.4, 2.5] (timid to assertive).
pub fn ego_mix(seed: u64, base: &SimOptions) -> (Variant, SimOptions) {
    let mut r = Rng::new(mix(seed ^ 0x7EC0_4D00));
    let u = r.unit();
    let v = if u < 0.35 {
        Variant::Reactive
    } else if u < 0.6 {
        Variant::NonReactive
    } else if u < 0.75 {
        Variant::Interpolated(0.4)
    } else {
        Variant::BaselineIdm
    };
    let f_goal = (r.range(0.4f64.ln(), 2.5f64.ln())).exp() as f32;
    let f_b = (r.range(0.4f64.ln(), 2.5f64.ln())).exp() as f32;
    let w_goal = base
        .w_goal
        .unwrap_or(rp_planner::ModelParams::default().objective.w_goal);
    let opts = SimOptions {
        w_goal: Some(w_goal * f_goal),
        lambda_b: base.lambda_b * f_b,
        nonreactive_lambda_b: base.nonreactive_lambda_b.map(|l| l * f_b),
        ..base.clone()
    };
    (v, opts)
}

fn spec(p: &Pose, t: f64) -> PoseSpec {
    PoseSpec {
        t,
        x: p.x as f32,
        y: p.y as f32,
        heading: p.heading as f32,
        speed: p.speed as f32,
    }
}

/// One step's world state: the ego pose and every actor's (None when
/// inactive).
struct Snap {
    ego: Pose,
    actors: Vec<Option<Pose>>,
}

/// How an episode is recorded ([`record_episode`]).
#[derive(Debug, Clone, Copy)]
pub struct RecordSpec {
    /// Future steps per frame.
    pub horizon: usize,
    /// Every how many steps a frame is kept.
    pub stride: u64,
    /// The episode's id in the recording.
    pub episode: u64,
}

/// Runs one episode and returns its result and the frames of every
/// `stride`-th step whose agents all have a complete future of `horizon`
/// steps. The world runs on `horizon` steps past the episode's end (the
/// actors as always, the ego braking at 3 m/s²), so the last steps before
/// a collision get complete futures too; such a frame says how many of its
/// future steps lie after the end ([`RecordFrame::after_end`]).
pub fn record_episode(
    sc: &Scenario,
    variant: Variant,
    backend: Option<&mut dyn PlannerBackend>,
    opts: &SimOptions,
    rec: RecordSpec,
) -> Result<(EpisodeResult, Vec<RecordFrame>), String> {
    let RecordSpec {
        horizon,
        stride,
        episode,
    } = rec;
    let mut log: Vec<Snap> = Vec::new();
    let mut scenes: Vec<Option<Scene>> = Vec::new();
    let mut obs = |w: &World, scene: Option<&Scene>| {
        log.push(Snap {
            ego: w.ego.pose,
            actors: w
                .actors
                .iter()
                .map(|a| a.active.then_some(a.veh.pose))
                .collect(),
        });
        scenes.push(scene.cloned());
    };
    let res = run_episode_observed(
        sc,
        variant,
        backend,
        opts,
        Watch {
            frames: None,
            observer: Some(&mut obs),
            past_end_steps: horizon,
        },
    )?;
    // Steps the episode ran (the world after the last one is log[end]).
    let end = scenes.iter().filter(|s| s.is_some()).count();
    // The traffic is named unless cooperative, so default recordings
    // stay byte for byte what they were.
    let mut source = format!(
        "sim template={} seed={} ego={}",
        sc.template,
        sc.seed,
        variant.name()
    );
    if !sc.traffic.is_cooperative() {
        source.push_str(&format!(" traffic={}", sc.traffic));
    }
    let mut frames = Vec::new();
    for (s, scene) in scenes.iter().enumerate() {
        let Some(scene) = scene else { continue };
        if !(s as u64).is_multiple_of(stride.max(1)) || s + horizon >= log.len() {
            continue;
        }
        let fut = |k: usize| (k as f64) * DT;
        let ego_future: Vec<PoseSpec> = (1..=horizon)
            .map(|k| spec(&log[s + k].ego, fut(k)))
            .collect();
        let mut futures = Vec::with_capacity(scene.actors.len());
        let mut complete = true;
        for a in &scene.actors {
            let idx = a.id as usize - 1;
            let poses: Option<Vec<PoseSpec>> = (1..=horizon)
                .map(|k| {
                    log[s + k]
                        .actors
                        .get(idx)
                        .copied()
                        .flatten()
                        .map(|p| spec(&p, fut(k)))
                })
                .collect();
            match poses {
                Some(poses) => futures.push(AgentFuture { id: a.id, poses }),
                None => {
                    complete = false;
                    break;
                }
            }
        }
        if !complete {
            continue;
        }
        frames.push(RecordFrame {
            source: source.clone(),
            episode,
            step: s as u64,
            stamp_ns: 0,
            scene: scene.clone(),
            ego_future,
            futures,
            after_end: (s + horizon).saturating_sub(end) as u32,
        });
    }
    Ok((res, frames))
}
