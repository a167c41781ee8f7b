//! The trainer's energies are the planner's: on recorded frames of the
//! `map` set (boundaries, lane ends, routes, speed limits) the problem's
//! unary and interaction energies at the file's weights equal the ones
//! `Engine::explain` reports for the engine's own samples (lane-following
//! ones included), with and without a planning γ of its own.

use rp_planner::{Engine, EngineConfig, ModelParams, Weights};
use rp_sim::episode::{SimOptions, Variant};
use rp_sim::record::{record_episode, RecordSpec};
use rp_sim::scenario::{map_templates, scenario_for_seed};
use rp_train::problem;
use rp_train::table;

fn close(a: f64, b: f32) -> bool {
    (a - b as f64).abs() <= 1e-3 * (b.abs() as f64).max(1.0)
}

fn check(weights: Weights) {
    let tpl = map_templates();
    let mut frames_checked = 0;
    let mut edges_checked = 0;
    let mut hard_terms = 0;
    for seed in 10_000u64..10_004 {
        let sc = scenario_for_seed(&tpl, seed);
        let (_, frames) = record_episode(
            &sc,
            Variant::BaselineIdm,
            None,
            &SimOptions::default(),
            RecordSpec {
                horizon: 30,
                stride: 15,
                episode: seed,
            },
        )
        .unwrap();
        for f in frames.iter().filter(|f| !f.scene.actors.is_empty()) {
            let cfg = EngineConfig {
                weights,
                ..Default::default()
            };
            let mut engine = Engine::new(cfg).unwrap();
            let pb = problem::build(&mut engine, f, 3).unwrap().unwrap();
            let (_, x) = engine.explain(&f.scene).unwrap();
            let theta = table::read(&table::materialise(&weights, &engine.config().params));
            let (mut u, mut e) = (Vec::new(), Vec::new());
            pb.unary_energies(&theta, &mut u);
            pb.pair_energies(&theta, &mut e);
            let k = pb.k - 1;
            assert_eq!(x.nodes.len(), pb.nodes);
            for (n, node) in x.nodes.iter().enumerate() {
                assert_eq!(node.unary.len(), k);
                for a in 0..k {
                    let got = u[n * pb.k + a];
                    assert!(
                        close(got, node.unary[a]),
                        "seed {seed} step {} node {n} sample {a}: trainer {got}, engine {}",
                        f.step,
                        node.unary[a]
                    );
                    hard_terms += (node.unary[a] > 50.0) as usize;
                }
            }
            let kk = pb.k * pb.k;
            for xe in &x.edges {
                let Some(pe) = pb.edges.iter().position(|&ij| ij == (xe.i, xe.j)) else {
                    panic!("engine edge ({}, {}) not in the problem", xe.i, xe.j);
                };
                for a in 0..k {
                    for b in 0..k {
                        let got = e[pe * kk + a * pb.k + b];
                        assert!(
                            close(got, xe.energy[a][b]),
                            "edge ({}, {}) pair ({a}, {b}): trainer {got}, engine {}",
                            xe.i,
                            xe.j,
                            xe.energy[a][b]
                        );
                    }
                }
                edges_checked += 1;
            }
            frames_checked += 1;
        }
    }
    assert!(frames_checked >= 8, "{frames_checked} frames");
    assert!(edges_checked > 0, "no interacting pair was compared");
    assert!(hard_terms > 0, "no γ-charged unary term was compared");
}

#[test]
fn trainer_energies_equal_the_engines_on_map_scenes() {
    check(Weights::handset());
    // The built-in fitted model (weights/learned.json), with its planning γ.
    check(Weights::default());
}

#[test]
fn trainer_energies_follow_a_separate_planning_gamma() {
    let mut w = Weights::handset();
    w.interaction.gamma = Some(30.0);
    w.interaction.plan_gamma = Some(ModelParams::default().model.gamma);
    check(w);
}
