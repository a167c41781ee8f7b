//! Approximate mode (`LbpParams::prune_mass`): which samples it keeps,
//! and that the kept part of the model is the exact model's.
#![allow(clippy::needless_range_loop)]

use rp_planner::details::energy::{
    interaction_matrix, interaction_matrix_kept, pair_energy, NodeBounds, PairGeom, PairScratch,
    PairSide,
};
use rp_planner::details::sampler::{node_seed, sample_node, AgentInit, Samples};
use rp_planner::{Engine, EngineConfig, Explanation, ModelParams};
use rp_proto::Scene;

fn explain(scene: &Scene, prune_mass: f32) -> Explanation {
    let mut config = EngineConfig::default();
    config.params.lbp.prune_mass = prune_mass;
    let mut engine = Engine::new(config).expect("valid config");
    engine.explain(scene).expect("scene accepted").1
}

fn scene(name: &str) -> Scene {
    let path = format!("{}/../examples/scenes/{name}", env!("CARGO_MANIFEST_DIR"));
    Scene::from_json(&std::fs::read_to_string(&path).expect("example scene")).expect("parses")
}

/// Per actor, the kept set is the smallest prefix of the samples ranked by
/// the exact unary energy that holds 1 − m of softmax(−U), plus samples
/// 0–2; kept samples keep their unary energy, pruned ones get no mass; the
/// ego keeps everything; edge energies are the exact ones on kept pairs and
/// 0 wherever a pruned sample is involved.
#[test]
fn pruning_keeps_the_smallest_high_mass_set_and_the_exact_kept_model() {
    for (name, m) in [
        ("highway_cruise_32.json", 1e-6f32),
        ("lane_merge.json", 1e-3),
        ("map_merge_edges.json", 1e-4),
    ] {
        let s = scene(name);
        let exact = explain(&s, 0.0);
        let approx = explain(&s, m);
        assert_eq!(exact.nodes[0].unary, approx.nodes[0].unary, "{name}: ego");
        let mut pruned_total = 0;
        let mut keep: Vec<Vec<bool>> = vec![vec![true; exact.nodes[0].unary.len()]];
        for (n, (e, a)) in exact.nodes.iter().zip(&approx.nodes).enumerate().skip(1) {
            let u = &e.unary;
            let k = u.len();
            let u_min = u
                .iter()
                .copied()
                .fold(f64::INFINITY, |x, y| x.min(y as f64));
            let w: Vec<f64> = u.iter().map(|&x| (u_min - x as f64).exp()).collect();
            let total: f64 = w.iter().sum();
            // A pruned sample's energy is raised to min U + 10⁴ nats (no
            // mass); a kept one's is untouched.
            let kept: Vec<bool> = (0..k).map(|b| a.unary[b] == u[b]).collect();
            for b in 0..k {
                if !kept[b] {
                    assert!(b >= 3, "{name} node {n}: control sample {b} pruned");
                    assert_eq!(a.unary[b], u_min as f32 + 1e4, "{name} node {n} sample {b}");
                }
            }
            // A prefix of the ranking: every kept non-control sample is at
            // least as likely as every pruned one.
            let worst_kept = (3..k)
                .filter(|&b| kept[b])
                .map(|b| u[b])
                .fold(f32::NEG_INFINITY, f32::max);
            let best_pruned = (0..k)
                .filter(|&b| !kept[b])
                .map(|b| u[b])
                .fold(f32::INFINITY, f32::min);
            assert!(worst_kept <= best_pruned, "{name} node {n}: not a prefix");
            // Enough mass, and not one ranked sample more than needed: the
            // samples strictly more likely than the least likely kept one
            // did not hold the mass yet.
            let need = (1.0 - m as f64) * total;
            let kept_mass: f64 = (0..k).filter(|&b| kept[b]).map(|b| w[b]).sum();
            assert!(
                kept_mass >= need * (1.0 - 1e-5),
                "{name} node {n}: kept mass {kept_mass} < {need}"
            );
            let before_last: f64 = (0..k).filter(|&b| u[b] < worst_kept).map(|b| w[b]).sum();
            assert!(
                before_last < need * (1.0 + 1e-5),
                "{name} node {n}: more kept than needed ({before_last} >= {need})"
            );
            pruned_total += kept.iter().filter(|&&x| !x).count();
            keep.push(kept);
        }
        assert!(pruned_total > 0, "{name}: nothing pruned at {m}");
        for ea in &approx.edges {
            let Some(ee) = exact.edges.iter().find(|x| x.i == ea.i && x.j == ea.j) else {
                continue;
            };
            for (a, row) in ea.energy.iter().enumerate() {
                for (b, &v) in row.iter().enumerate() {
                    let want = if keep[ea.i][a] && keep[ea.j][b] {
                        ee.energy[a][b]
                    } else {
                        0.0
                    };
                    assert_eq!(v, want, "{name} edge ({}, {}) [{a}][{b}]", ea.i, ea.j);
                }
            }
        }
    }
}

/// `interaction_matrix_kept` equals the definition on kept pairs and is 0
/// elsewhere, for random keep masks, in traffic where boxes collide.
#[test]
fn kept_matrix_matches_definition_on_kept_pairs() {
    let p = ModelParams::default();
    let (k, t) = (24, 30);
    let inits: Vec<AgentInit> = (0..6)
        .map(|i| AgentInit {
            x: -12.0 + 6.0 * i as f32,
            y: 3.5 * ((i % 2) as f32) - 1.0,
            heading: 0.05 * i as f32,
            speed: 8.0 + 2.0 * (i % 3) as f32,
            accel: if i % 2 == 0 { -1.0 } else { 1.0 },
            length: 4.5,
            width: 1.9,
            ..Default::default()
        })
        .collect();
    let n = inits.len();
    let mut s = Samples::with_capacity(n, k, t);
    s.reshape(n, k, t);
    let mut bounds: Vec<NodeBounds> = (0..n).map(|_| NodeBounds::with_capacity(k, t)).collect();
    for i in 0..n {
        sample_node(&inits[i], &p, k, t, node_seed(7, i), s.block_mut(i));
        bounds[i].compute(&s.node(i));
    }
    let mut scratch = PairScratch::with_capacity(k);
    let (mut full, mut kept) = (vec![0.0; k * k], vec![0.0; k * k]);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut checked_nonzero = 0;
    for i in 0..n {
        for j in i + 1..n {
            let mask = |state: &mut u64| -> Vec<f32> {
                (0..k)
                    .map(|_| {
                        *state ^= *state << 13;
                        *state ^= *state >> 7;
                        *state ^= *state << 17;
                        if (*state).is_multiple_of(3) {
                            0.0
                        } else {
                            1.0
                        }
                    })
                    .collect()
            };
            let (ki, kj) = (mask(&mut state), mask(&mut state));
            let g = PairGeom::new(&inits[i], &inits[j], p.model.d_safe);
            let (ni, nj) = (s.node(i), s.node(j));
            interaction_matrix(
                &PairSide::all(ni, &bounds[i]),
                &PairSide::all(nj, &bounds[j]),
                &g,
                &p,
                &mut scratch,
                &mut full,
            );
            interaction_matrix_kept(
                &PairSide {
                    samples: ni,
                    bounds: &bounds[i],
                    keep: &ki,
                },
                &PairSide {
                    samples: nj,
                    bounds: &bounds[j],
                    keep: &kj,
                },
                &g,
                &p,
                &mut scratch,
                &mut kept,
            );
            for a in 0..k {
                for b in 0..k {
                    let got = kept[a * k + b];
                    if ki[a] == 1.0 && kj[b] == 1.0 {
                        let want = pair_energy(&ni, a, &nj, b, &g, &p);
                        assert!(
                            (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                            "({i},{j}) [{a}][{b}]: {got} vs {want}"
                        );
                        assert_eq!(got, full[a * k + b], "({i},{j}) [{a}][{b}]");
                        checked_nonzero += usize::from(want > 0.0);
                    } else {
                        assert_eq!(got, 0.0, "({i},{j}) [{a}][{b}] pruned");
                    }
                }
            }
        }
    }
    assert!(checked_nonzero > 100, "{checked_nonzero}");
}

#[test]
fn prune_mass_outside_its_range_is_a_configuration_error() {
    for m in [-1e-3f32, 0.5, f32::NAN] {
        let mut config = EngineConfig::default();
        config.params.lbp.prune_mass = m;
        let err = Engine::new(config).err().expect("rejected");
        assert_eq!(err.field, "lbp.prune_mass", "{m}");
    }
}

fn plan(config: EngineConfig, scene: &Scene) -> rp_proto::Plan {
    let mut engine = Engine::new(config).expect("valid config");
    engine.plan_scene(scene, None).expect("scene accepted")
}

fn answer(p: &rp_proto::Plan) -> (u8, u16, u32, f32, String) {
    (
        p.stage,
        p.chosen_index,
        p.lbp.iterations,
        p.cost.total,
        p.lbp.stop_reason.clone(),
    )
}

/// The scene's `params.prune_mass` plans exactly as the daemon's
/// configured one, and an explicit 0 in the scene restores the exact
/// model on an engine configured approximate.
#[test]
fn prune_mass_per_request_equals_the_configured_one() {
    let base = rp_testkit::scene::highway_scene(32, 1);
    let mut approx = base.clone();
    approx.params.prune_mass = Some(1e-6);
    let mut configured = EngineConfig::default();
    configured.params.lbp.prune_mass = 1e-6;
    let by_scene = plan(EngineConfig::default(), &approx);
    let by_config = plan(configured, &base);
    assert_eq!(answer(&by_scene), answer(&by_config));
    let exact = plan(EngineConfig::default(), &base);
    assert!(
        by_scene.lbp.iterations < exact.lbp.iterations,
        "pruned {} exact {}",
        by_scene.lbp.iterations,
        exact.lbp.iterations
    );
    let mut exact_again = base.clone();
    exact_again.params.prune_mass = Some(0.0);
    assert_eq!(answer(&plan(configured, &exact_again)), answer(&exact));
}

/// The settled stop ends LBP before the residual reaches the tolerance on
/// the bench scenes, keeps the exact model's chosen plan there, and the
/// scene's `lbp_stop` selects it per request like the configuration does.
/// With plain damping (`damping_steady = damping`): with the default
/// per-message damping LBP converges at N = 32 before the settled check
/// can stop it, so the stop has nothing to end there.
#[test]
fn settled_stop_keeps_the_chosen_plan_in_fewer_sweeps() {
    let mut plain = EngineConfig::default();
    plain.params.lbp.damping_steady = plain.params.lbp.damping;
    for n in [32, 64] {
        let base = rp_testkit::scene::highway_scene(n, 1);
        let exact = plan(plain, &base);
        assert_eq!(exact.lbp.stop_reason, "converged", "N = {n}");
        let mut settled = base.clone();
        settled.params.lbp_stop = Some("settled".into());
        let by_scene = plan(plain, &settled);
        assert_eq!(by_scene.chosen_index, exact.chosen_index, "N = {n}");
        if by_scene.lbp.stop_reason == "converged" {
            // Converged before the settled check could stop it (N = 32,
            // with the safety envelope's veto): the exact run, sweep for
            // sweep.
            assert_eq!(n, 32, "the settled stop never ended LBP at N = {n}");
            assert_eq!(answer(&by_scene), answer(&exact), "N = {n}");
        } else {
            assert_eq!(by_scene.lbp.stop_reason, "settled", "N = {n}");
            assert!(by_scene.lbp.iterations < exact.lbp.iterations, "N = {n}");
            assert!(
                by_scene.lbp.residual >= 1e-3,
                "N = {n}: stopped before the tolerance"
            );
        }
        let mut configured = plain;
        configured.params.lbp.stop = rp_planner::LbpStop::Settled;
        assert_eq!(
            answer(&plan(configured, &base)),
            answer(&by_scene),
            "N = {n}"
        );
        let mut converged = base.clone();
        converged.params.lbp_stop = Some("converged".into());
        assert_eq!(
            answer(&plan(configured, &converged)),
            answer(&exact),
            "N = {n}"
        );
    }
}
