//! How well the online calibration's responsiveness estimate E[ρ] tells
//! the actors that make way for the ego (`cooperative`) from those that
//! do not (`idm-mobil`, `aggressive`), in mixed traffic: the reactive
//! planner with the calibration on drives each episode in process, and
//! each track's E[ρ] is read when its evidence first reaches 0.5, 1 and
//! 2 seconds of interaction with the ego. Prints, per evidence level, the
//! tracks that reached it and the AUC of E[ρ] for "cooperative".
//!
//! `cargo run --release -p rp-sim --example responsiveness_auc -- [SET] [A..B]`
//! (default `classic 5000..5100`).

use rp_planner::online::TrackEstimate;
use rp_planner::{Engine, EngineConfig, OnlineCalibration};
use rp_proto::{Plan, PlanResponse, Scene};
use rp_sim::backend::PlannerBackend;
use rp_sim::episode::{run_episode_observed, SimOptions, Variant, Watch};
use rp_sim::scenario::{builtin_set, scenario_for_seed};
use rp_sim::traffic::{Population, Traffic};
use rp_sim::world::World;
use std::collections::BTreeMap;

/// Evidence levels, s.
const LEVELS: [f32; 3] = [0.5, 1.0, 2.0];

/// The in-process engine with its stream state, keeping each track's
/// E[ρ] from when its evidence first reached each of [`LEVELS`].
struct Calibrated {
    engine: Engine,
    stream: Box<OnlineCalibration>,
    out: Box<PlanResponse>,
    first: [BTreeMap<u32, f32>; LEVELS.len()],
}

impl PlannerBackend for Calibrated {
    fn plan(&mut self, scene: &Scene) -> Result<Plan, String> {
        self.engine
            .plan_scene_online(scene, None, Some(&mut self.stream), &mut self.out)
            .map_err(|r| format!("rejected: {r:?}"))?;
        let p = &self.engine.config().params.online;
        for a in &scene.actors {
            let e: TrackEstimate = self.stream.estimate(a.id, p);
            for (level, first) in LEVELS.iter().zip(&mut self.first) {
                if e.evidence_s >= *level {
                    first.entry(a.id).or_insert(e.responds);
                }
            }
        }
        Ok(Plan::from_response(&self.out))
    }
}

/// Area under the ROC curve of `score` for the positives (ties count ½).
fn auc(pos: &[f32], neg: &[f32]) -> f64 {
    let mut s = 0.0;
    for &p in pos {
        for &n in neg {
            s += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
        }
    }
    s / (pos.len() * neg.len()).max(1) as f64
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let set = a.first().map_or("classic", |s| s.as_str());
    let (lo, hi) = a
        .get(1)
        .and_then(|r| r.split_once(".."))
        .map(|(x, y)| (x.parse::<u64>().unwrap(), y.parse::<u64>().unwrap()))
        .unwrap_or((5000, 5100));
    let tpl = builtin_set(set).expect("set is classic or map");
    let opts = SimOptions::default();
    let mut config = EngineConfig {
        threads: 1,
        ..EngineConfig::default()
    };
    config.params.online.enabled = true;
    let mut pos: [Vec<f32>; LEVELS.len()] = Default::default();
    let mut neg: [Vec<f32>; LEVELS.len()] = Default::default();
    let mut seen = 0usize;
    for seed in lo..hi {
        let sc = scenario_for_seed(&tpl, seed).with_traffic(Traffic::Mixed);
        let mut backend = Calibrated {
            engine: Engine::new(config).unwrap(),
            stream: Box::new(OnlineCalibration::new()),
            out: PlanResponse::new_boxed(),
            first: Default::default(),
        };
        let mut population: BTreeMap<u32, Population> = BTreeMap::new();
        let mut obs = |w: &World, _: Option<&Scene>| {
            for (i, act) in w.actors.iter().enumerate() {
                population.insert(i as u32 + 1, act.population);
            }
        };
        run_episode_observed(
            &sc,
            Variant::Reactive,
            Some(&mut backend),
            &opts,
            Watch {
                frames: None,
                observer: Some(&mut obs),
                past_end_steps: 0,
            },
        )
        .expect("episode runs");
        seen += population.len();
        for (l, first) in backend.first.iter().enumerate() {
            for (id, &responds) in first {
                match population.get(id) {
                    Some(Population::Cooperative) => pos[l].push(responds),
                    Some(_) => neg[l].push(responds),
                    None => {}
                }
            }
        }
    }
    println!("{set} {lo}..{hi}, mixed traffic, {seen} actors");
    for (l, level) in LEVELS.iter().enumerate() {
        println!(
            "evidence >= {level} s: {} cooperative, {} IDM/MOBIL or aggressive tracks; AUC of E[rho] {:.3}",
            pos[l].len(),
            neg[l].len(),
            auc(&pos[l], &neg[l])
        );
    }
}
