//! The engine's inference against brute-force enumeration on scenes small
//! enough to enumerate (≤ 4 nodes, K ≤ 8), and its objectives recomputed
//! from the dumped terms.
#![allow(clippy::needless_range_loop)]

mod common;
use common::*;
use rp_planner::{Engine, EngineConfig, Explanation};
use rp_proto::*;

/// Exact marginals and ego-conditionals from the dumped unaries and edge
/// energies, by enumerating every joint assignment.
fn brute_force(ex: &Explanation) -> (Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>) {
    let n = ex.nodes.len();
    let k = ex.params.num_samples as usize;
    let total = k.pow(n as u32);
    let mut energies = Vec::with_capacity(total);
    let mut assign = vec![0usize; n];
    for idx in 0..total {
        let mut r = idx;
        for a in assign.iter_mut() {
            *a = r % k;
            r /= k;
        }
        let mut e: f64 = (0..n).map(|i| ex.nodes[i].unary[assign[i]] as f64).sum();
        for ed in &ex.edges {
            e += ed.energy[assign[ed.i]][assign[ed.j]] as f64;
        }
        energies.push(e);
    }
    let mn = energies.iter().cloned().fold(f64::INFINITY, f64::min);
    let mut marg = vec![vec![0.0; k]; n];
    let mut pair0 = vec![vec![vec![0.0; k]; k]; n]; // [i][a][b] = p(y0=a, yi=b)
    let mut z = 0.0;
    for (idx, e) in energies.iter().enumerate() {
        let w = (-(e - mn)).exp();
        z += w;
        let mut r = idx;
        for a in assign.iter_mut() {
            *a = r % k;
            r /= k;
        }
        for i in 0..n {
            marg[i][assign[i]] += w;
            pair0[i][assign[0]][assign[i]] += w;
        }
    }
    for m in marg.iter_mut() {
        for v in m.iter_mut() {
            *v /= z;
        }
    }
    let cond = pair0
        .iter()
        .map(|rows| {
            rows.iter()
                .map(|row| {
                    let s: f64 = row.iter().sum();
                    row.iter().map(|v| v / s).collect()
                })
                .collect()
        })
        .collect();
    (marg, cond)
}

fn explain(s: &Scene) -> (Plan, Explanation) {
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    e.explain(s).unwrap()
}

fn small(mut s: Scene, k: u16) -> Scene {
    s.params.samples = Some(k);
    s
}

/// Ego driving ahead; three actors each near the ego's samples but moving
/// apart from one another: the interaction graph is a star.
fn star_scene() -> Scene {
    use std::f32::consts::{FRAC_PI_2, PI};
    scene(
        agent(0, 0.0, 0.0, 0.0, 8.0),
        vec![
            agent(1, 14.0, 7.0, FRAC_PI_2, 3.0),
            agent(2, 14.0, -7.0, -FRAC_PI_2, 3.0),
            agent(3, -8.0, 0.0, PI, 2.0),
        ],
    )
}

/// Ego and two actors in the next lane close to each other: a triangle.
fn loopy_scene() -> Scene {
    scene(
        agent(0, 0.0, 0.0, 0.0, 8.0),
        vec![agent(1, 9.0, 3.5, 0.0, 6.0), agent(2, -7.0, 3.5, 0.0, 9.0)],
    )
}

fn max_diff(a: &[f32], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn tree_marginals_and_conditionals_are_exact() {
    let (plan, ex) = explain(&small(star_scene(), 7));
    assert_eq!(plan.stage, 2);
    assert!(
        ex.edges.len() >= 2,
        "need a real star: {:?}",
        ex.edges.iter().map(|e| (e.i, e.j)).collect::<Vec<_>>()
    );
    assert!(
        ex.edges.iter().all(|e| e.i == 0),
        "star around the ego expected"
    );
    assert_eq!(ex.lbp.stop_reason, "exact_tree");
    let (marg, cond) = brute_force(&ex);
    for i in 0..ex.nodes.len() {
        let d = max_diff(&ex.beliefs[i], &marg[i]);
        assert!(d < 1e-4, "node {i} marginal off by {d}");
    }
    for c in &ex.conditional {
        for (a, row) in c.p.iter().enumerate() {
            let s: f32 = row.iter().sum();
            assert!((s - 1.0).abs() < 1e-5);
            let d = max_diff(row, &cond[c.i][a]);
            assert!(d < 1e-4, "p(y_{} | y_0 = {a}) off by {d}", c.i);
        }
    }
}

/// Loopy graphs: LBP is approximate. We state the tolerance: marginals and
/// conditionals within 0.1 (max abs), checked on a triangle.
#[test]
fn loopy_marginals_are_close() {
    let (_, ex) = explain(&small(loopy_scene(), 6));
    let pairs: Vec<_> = ex.edges.iter().map(|e| (e.i, e.j)).collect();
    assert_eq!(pairs, vec![(0, 1), (0, 2), (1, 2)], "triangle expected");
    assert_ne!(ex.lbp.stop_reason, "exact_tree");
    assert!(ex.lbp.converged, "{:?}", ex.lbp);
    let (marg, cond) = brute_force(&ex);
    for i in 0..ex.nodes.len() {
        let d = max_diff(&ex.beliefs[i], &marg[i]);
        assert!(d < 0.1, "node {i} marginal off by {d}");
    }
    for c in &ex.conditional {
        for (a, row) in c.p.iter().enumerate() {
            let d = max_diff(row, &cond[c.i][a]);
            assert!(d < 0.1, "p(y_{} | y_0 = {a}) off by {d}", c.i);
        }
    }
}

/// Both LBP schedules converge on the triangle to the same fixed point
/// (within their tolerance), and both stay within the stated tolerance of
/// brute force.
#[test]
fn sweep_and_flood_schedules_agree_on_a_loopy_graph() {
    let run = |schedule| {
        let mut cfg = EngineConfig::default();
        cfg.params.lbp.schedule = schedule;
        cfg.params.lbp.tolerance = 1e-5;
        cfg.params.lbp.max_iters = 500;
        let mut e = Engine::new(cfg).unwrap();
        e.explain(&small(loopy_scene(), 6)).unwrap().1
    };
    let sweep = run(rp_planner::LbpSchedule::Sweep);
    let flood = run(rp_planner::LbpSchedule::Flood);
    assert!(sweep.lbp.converged && flood.lbp.converged);
    let (marg, _) = brute_force(&sweep);
    for i in 0..sweep.nodes.len() {
        let d: f64 = max_diff(
            &sweep.beliefs[i],
            &flood.beliefs[i]
                .iter()
                .map(|&x| x as f64)
                .collect::<Vec<_>>(),
        );
        assert!(d < 1e-3, "node {i}: schedules differ by {d}");
        assert!(max_diff(&sweep.beliefs[i], &marg[i]) < 0.1);
    }
}

/// Recomputes every candidate's reactive cost from the dump.
fn reactive_from_dump(ex: &Explanation) -> Vec<f64> {
    let k = ex.params.num_samples as usize;
    let p = &ex.params;
    (0..k)
        .map(|a| {
            let mut f = ex.nodes[0].unary[a] as f64
                + p.w_goal as f64 * ex.nodes[0].goal.as_ref().unwrap()[a] as f64;
            for c in &ex.conditional {
                let e = ex.edges.iter().find(|e| e.i == 0 && e.j == c.i).unwrap();
                // The objective's cost: contacts at the planning γ.
                let cost = e.plan_energy.as_ref().unwrap_or(&e.energy);
                let (row, doubt) = (&c.p[a], p.yield_doubt as f64);
                // Speed-up doubt: the share δ(b) of p(b|a) moves to the
                // cavity; δ from the samples' mean speeds against the
                // cavity's expectation.
                let slack = c.speedup_slack.unwrap_or(p.yield_speedup_mps);
                let delta = speedup_delta(ex, c, slack as f64);
                let mass: f64 = (0..k).map(|b| row[b] as f64 * delta[b]).sum();
                // Crossing actors' cavity doubt: the share η of the row
                // moves to the cavity, η from the actor's heading against
                // the ego's (first future step of the keep-speed samples).
                let eta = cavity_share(ex, c);
                // Yield doubt: the interaction is expected under
                // (1 − ε)·r(b) + ε·b_i(b), r the row after the speed-up
                // and cavity doubts; the actor term under p(b|a).
                let belief = &ex.beliefs[c.i];
                for b in 0..k {
                    let pb = row[b] as f64;
                    let kept = pb * (1.0 - delta[b]);
                    let cav = c.cavity.as_ref().map_or(0.0, |v| v[b] as f64);
                    let r = (1.0 - eta) * (kept + mass * cav) + eta * cav;
                    let q = (1.0 - doubt) * r + doubt * belief[b] as f64;
                    f += p.lambda_b as f64 * q * cost[a][b] as f64;
                    f += p.lambda_c as f64 * pb * ex.nodes[c.i].unary[b] as f64;
                }
            }
            f
        })
        .collect()
}

/// η of the crossing actors' cavity doubt from the dump: the parameter
/// where the actor's heading is more than 60° from the ego's, else 0
/// (headings read off the first step of sample 0, the keep-speed one),
/// checked against the dumped `cavity_share`; 1 for an actor with right
/// of way over the ego under the priority cavity.
fn cavity_share(ex: &Explanation, c: &rp_planner::explain::ExplainConditional) -> f64 {
    let cross = ex.params.yield_doubt_cross as f64;
    if cross <= 0.0 && !ex.params.priority_cavity {
        assert!(c.cavity_share.is_none());
        return 0.0;
    }
    let heading = |n: usize| ex.nodes[n].samples[0][0][2] as f64;
    let cos = (heading(0) - heading(c.i)).cos();
    // Away from the 60° boundary the first step's heading decides as the
    // initial one does.
    let eta = if cos < 0.5 { cross } else { 0.0 };
    let dumped = c.cavity_share.expect("cavity_share dumped") as f64;
    // An actor with right of way over the ego is wholly under its cavity.
    let priority = ex.params.priority_cavity && dumped == 1.0;
    if (cos - 0.5).abs() > 0.05 && !priority {
        assert_eq!(eta, dumped, "actor {}: cos {cos}", c.i);
    }
    dumped
}

/// δ(b) of the speed-up doubt from the dump (0 when it is off), checked
/// against the dumped `doubted`.
fn speedup_delta(
    ex: &Explanation,
    c: &rp_planner::explain::ExplainConditional,
    slack: f64,
) -> Vec<f64> {
    let k = ex.params.num_samples as usize;
    if slack <= 0.0 {
        if let Some(d) = &c.doubted {
            assert!(d.iter().all(|&x| x == 0.0));
        }
        return vec![0.0; k];
    }
    let samples = &ex.nodes[c.i].samples;
    let mean_v: Vec<f64> = samples
        .iter()
        .map(|s| s.iter().map(|w| w[3] as f64).sum::<f64>() / s.len() as f64)
        .collect();
    let cav = c
        .cavity
        .as_ref()
        .expect("cavity dumped with the speed-up doubt");
    let v_cav: f64 = (0..k).map(|b| cav[b] as f64 * mean_v[b]).sum();
    let delta: Vec<f64> = mean_v
        .iter()
        .map(|v| ((v - v_cav) / slack).clamp(0.0, 1.0))
        .collect();
    let dumped = c.doubted.as_ref().expect("doubted dumped");
    for b in 0..k {
        assert!((delta[b] - dumped[b] as f64).abs() < 1e-3, "δ({b})");
    }
    delta
}

#[test]
fn reactive_cost_recomputed_from_dump() {
    for yield_doubt in [0.0, 0.1, 0.5] {
        for speedup in [0.0, 1.0, 8.0] {
            for doubt_cross in [0.0, 0.5, 1.0] {
                let mut cfg = EngineConfig::default();
                cfg.params.objective.yield_doubt = yield_doubt;
                cfg.params.objective.yield_speedup_mps = speedup;
                cfg.params.objective.yield_doubt_cross = doubt_cross;
                check_reactive_dump(cfg);
            }
        }
    }
}

fn check_reactive_dump(cfg: EngineConfig) {
    for s in [
        example("lane_merge.json"),
        small(example("unprotected_left.json"), 16),
        small(star_scene(), 8),
        loopy_scene(),
        with_stack_modes(example("lane_merge.json")),
    ] {
        let (plan, ex) = Engine::new(cfg).unwrap().explain(&s).unwrap();
        assert_eq!(ex.params.mode, "reactive");
        assert_eq!(ex.params.yield_doubt, cfg.params.objective.yield_doubt);
        assert_eq!(
            ex.params.yield_speedup_mps,
            cfg.params.objective.yield_speedup_mps
        );
        assert_eq!(
            ex.params.yield_doubt_cross,
            cfg.params.objective.yield_doubt_cross
        );
        if cfg.params.objective.yield_speedup_mps > 0.0 {
            // The doubt acts: some response of some actor is doubted.
            assert!(ex.conditional.iter().any(|c| c
                .doubted
                .as_ref()
                .unwrap()
                .iter()
                .any(|&d| d > 0.0)));
        }
        let f = reactive_from_dump(&ex);
        for (a, c) in ex.candidates.iter().enumerate() {
            assert!(
                (f[a] - c.total as f64).abs() < 1e-3 * (1.0 + f[a].abs()),
                "candidate {a}: {} vs {}",
                f[a],
                c.total
            );
        }
        // The veto: the cheapest among the candidates not vetoed, if any.
        let on_road: Vec<usize> = (0..f.len()).filter(|&a| !ex.candidates[a].vetoed).collect();
        let pool = if on_road.is_empty() {
            (0..f.len()).collect()
        } else {
            on_road
        };
        let best = pool
            .into_iter()
            .min_by(|&x, &y| f[x].total_cmp(&f[y]))
            .unwrap();
        assert!(!ex.candidates[ex.chosen].vetoed || ex.candidates.iter().all(|c| c.vetoed));
        assert!(f[ex.chosen] - f[best] < 1e-3 * (1.0 + f[best].abs()));
        if plan.validator == "passed" {
            assert_eq!(plan.chosen_index as usize, ex.chosen);
            assert!((plan.cost.total - ex.candidates[ex.chosen].total).abs() < 1e-5);
        }
    }
}

#[test]
fn interpolated_limits() {
    // The limits hold for the paper's reactive objective (no yield,
    // speed-up or cavity doubt).
    let mut config = EngineConfig::default();
    config.params.objective.yield_doubt = 0.0;
    config.params.objective.yield_speedup_mps = 0.0;
    config.params.objective.yield_doubt_cross = 0.0;
    for base in [example("lane_merge.json"), small(star_scene(), 10)] {
        let mut e = Engine::new(config).unwrap();
        let k = e
            .config()
            .params
            .model
            .num_samples
            .min(base.params.samples.unwrap_or(u16::MAX));
        let with = |mode: &str, kc: Option<u16>| {
            let mut s = base.clone();
            s.params.mode = Some(mode.into());
            s.params.k = kc;
            s
        };
        let reactive = e.plan_scene(&with("reactive", None), None).unwrap();
        let interp1 = e.plan_scene(&with("interpolated", Some(1)), None).unwrap();
        assert_eq!(interp1.chosen_index, reactive.chosen_index);
        assert!(
            (interp1.cost.total - reactive.cost.total).abs()
                < 1e-4 * (1.0 + reactive.cost.total.abs())
        );
        let nonreactive = e.plan_scene(&with("nonreactive", None), None).unwrap();
        let interp_k = e.plan_scene(&with("interpolated", Some(k)), None).unwrap();
        assert!(matches!(
            nonreactive.lbp.stop_reason.as_str(),
            "converged" | "exact_tree"
        ));
        assert_eq!(interp_k.chosen_index, nonreactive.chosen_index);
        assert!(
            (interp_k.cost.interaction - nonreactive.cost.interaction).abs()
                < 2e-2 * (1.0 + nonreactive.cost.interaction.abs())
        );
    }
}

#[test]
fn interaction_matrix_matches_definition() {
    use rp_planner::details::sampler::AgentInit;
    let p = rp_planner::ModelParams::default();
    let (k, t) = (40usize, p.model.horizon as usize);
    let inits = [
        AgentInit {
            speed: 10.0,
            length: 4.5,
            width: 2.0,
            ..Default::default()
        },
        AgentInit {
            x: 12.0,
            y: 3.5,
            speed: 8.0,
            length: 5.0,
            width: 2.2,
            ..Default::default()
        },
        AgentInit {
            x: 30.0,
            y: -2.0,
            heading: 2.5,
            speed: 6.0,
            yaw_rate: 0.2,
            length: 4.0,
            width: 1.8,
            ..Default::default()
        },
        AgentInit {
            x: -150.0,
            y: 40.0,
            speed: 5.0,
            length: 4.0,
            width: 1.8,
            ..Default::default()
        },
    ];
    let (nonzero_pairs, _) = check_against_definition(&inits, k, t, 3, &p);
    assert!((2..6).contains(&nonzero_pairs), "{nonzero_pairs}");
}

/// Every pair's interaction matrix against `pair_energy` (the definition,
/// no culling); returns (non-zero pairs, entries with a collision).
fn check_against_definition(
    inits: &[rp_planner::details::sampler::AgentInit],
    k: usize,
    t: usize,
    seed: u64,
    p: &rp_planner::ModelParams,
) -> (usize, usize) {
    use rp_planner::details::energy::{
        interaction_matrix, pair_energy, NodeBounds, PairGeom, PairScratch, PairSide,
    };
    use rp_planner::details::sampler::{node_seed, sample_node, Samples};
    let n = inits.len();
    let mut s = Samples::with_capacity(n, k, t);
    s.reshape(n, k, t);
    let mut bounds: Vec<NodeBounds> = (0..n).map(|_| NodeBounds::with_capacity(k, t)).collect();
    for i in 0..n {
        sample_node(&inits[i], p, k, t, node_seed(seed, i), s.block_mut(i));
        bounds[i].compute(&s.node(i));
    }
    let mut scratch = PairScratch::with_capacity(k);
    let mut out = vec![0.0; k * k];
    let (mut nonzero_pairs, mut collisions) = (0, 0);
    for i in 0..n {
        for j in i + 1..n {
            let g = PairGeom::new(&inits[i], &inits[j], p.model.d_safe);
            let any = interaction_matrix(
                &PairSide::all(s.node(i), &bounds[i]),
                &PairSide::all(s.node(j), &bounds[j]),
                &g,
                p,
                &mut scratch,
                &mut out,
            );
            let mut ref_any = false;
            for a in 0..k {
                for b in 0..k {
                    let want = pair_energy(&s.node(i), a, &s.node(j), b, &g, p);
                    ref_any |= want > 0.0;
                    collisions += (want >= p.model.gamma) as usize;
                    let got = out[a * k + b];
                    assert!(
                        (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                        "T={t} ({i},{j}) a={a} b={b}: {got} vs {want}"
                    );
                }
            }
            assert_eq!(any, ref_any, "T={t} ({i},{j})");
            nonzero_pairs += any as usize;
        }
    }
    (nonzero_pairs, collisions)
}

/// Dense traffic (three lanes, an oncoming car, a crossing car, a truck
/// and a motorbike) at horizons that do and do not fill the last chunk of
/// eight steps: the culled matrices equal the definition everywhere.
#[test]
fn interaction_matrix_matches_definition_in_dense_traffic() {
    use rp_planner::details::sampler::AgentInit;
    let p = rp_planner::ModelParams::default();
    let mut inits = Vec::new();
    for i in 0..9 {
        let lane = (i % 3) as f32 - 1.0;
        inits.push(AgentInit {
            x: -30.0 + 8.0 * i as f32,
            y: 3.6 * lane,
            speed: 12.0 + 2.0 * (i % 4) as f32,
            accel: if i % 2 == 0 { -1.0 } else { 0.5 },
            yaw_rate: 0.02 * lane,
            length: 4.5,
            width: 1.9,
            ..Default::default()
        });
    }
    inits.push(AgentInit {
        x: 40.0,
        y: 7.2,
        heading: std::f32::consts::PI,
        speed: 15.0,
        length: 4.8,
        width: 2.0,
        ..Default::default()
    });
    inits.push(AgentInit {
        x: 10.0,
        y: -25.0,
        heading: std::f32::consts::FRAC_PI_2,
        speed: 9.0,
        length: 12.0,
        width: 2.6,
        ..Default::default()
    });
    inits.push(AgentInit {
        x: 2.0,
        y: 1.0,
        heading: 0.3,
        speed: 0.0,
        length: 2.0,
        width: 0.8,
        ..Default::default()
    });
    for t in [30usize, 13, 8, 1] {
        let (pairs, collisions) = check_against_definition(&inits, 24, t, 11 + t as u64, &p);
        if t >= 8 {
            assert!(pairs >= 5, "T={t}: {pairs} pairs");
            assert!(collisions > 0, "T={t}: the box test was not exercised");
        }
    }
}

/// The engine's own samples of a scene (lane-following ones included), its
/// start states and effective parameters, with `k` samples per node.
fn engine_samples(
    scene: &Scene,
    k: u16,
) -> (
    rp_planner::details::sampler::Samples,
    Vec<rp_planner::details::sampler::AgentInit>,
    rp_planner::ModelParams,
) {
    use rp_planner::details::sampler::{engine_node_samples, Samples};
    let mut s = scene.clone();
    s.params.samples = Some(k);
    let mut engine = Engine::new(EngineConfig::default()).unwrap();
    let inp = engine.scene_inputs(&s).expect("valid scene");
    let (p, n) = (inp.params, inp.inits.len());
    let (k, t) = (p.model.num_samples as usize, p.model.horizon as usize);
    let mut samples = Samples::with_capacity(n, k, t);
    samples.reshape(n, k, t);
    for (i, init) in inp.inits.iter().enumerate() {
        engine_node_samples(init, i, &p, inp.map, (k, t), samples.block_mut(i));
    }
    (samples, inp.inits.to_vec(), p)
}

/// Every pair's interaction matrix on the engine's samples of the bench
/// scenes (`highway_scene(N, 1)`, N = 8 and 32, K = 100) and of every example
/// scene against `pair_energy`, the definition (every step, no culling):
/// the culls, the lane kernel and its skipped box tests change nothing.
#[test]
fn interaction_matrix_matches_definition_on_bench_and_example_scenes() {
    use rp_planner::details::energy::{
        interaction_matrix, pair_energy, NodeBounds, PairGeom, PairScratch, PairSide,
    };
    let mut scenes: Vec<(String, Scene)> = [8usize, 32]
        .iter()
        .map(|&n| (format!("bench {n}"), rp_testkit::scene::highway_scene(n, 1)))
        .collect();
    let dir = format!("{}/../examples/scenes", env!("CARGO_MANIFEST_DIR"));
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".json"))
        .collect();
    names.sort();
    for name in names {
        scenes.push((name.clone(), example(&name)));
    }
    let (mut pairs, mut collisions) = (0, 0);
    for (name, scene) in &scenes {
        let (s, inits, p) = engine_samples(scene, 100);
        let (n, k) = (inits.len(), p.model.num_samples as usize);
        let t = p.model.horizon as usize;
        let bounds: Vec<NodeBounds> = (0..n)
            .map(|i| {
                let mut b = NodeBounds::with_capacity(k, t);
                b.compute(&s.node(i));
                b
            })
            .collect();
        let mut scratch = PairScratch::with_capacity(k);
        let mut out = vec![0.0; k * k];
        for i in 0..n {
            for j in i + 1..n {
                let g = PairGeom::new(&inits[i], &inits[j], p.model.d_safe);
                let (ni, nj) = (s.node(i), s.node(j));
                let any = interaction_matrix(
                    &PairSide::all(ni, &bounds[i]),
                    &PairSide::all(nj, &bounds[j]),
                    &g,
                    &p,
                    &mut scratch,
                    &mut out,
                );
                let mut ref_any = false;
                for a in 0..k {
                    for b in 0..k {
                        let want = pair_energy(&ni, a, &nj, b, &g, &p);
                        ref_any |= want > 0.0;
                        collisions += (want >= p.model.gamma) as usize;
                        let got = out[a * k + b];
                        assert!(
                            (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                            "{name} ({i},{j}) a={a} b={b}: {got} vs {want}"
                        );
                    }
                }
                assert_eq!(any, ref_any, "{name} ({i},{j})");
                pairs += any as usize;
            }
        }
    }
    assert!(pairs > 100, "{pairs} interacting pairs");
    assert!(collisions > 1000, "{collisions} colliding sample pairs");
}

/// The scene with two predicted modes for its first actor (one slowing
/// down, one keeping its speed) and one for the second, so that the
/// stack's samples take part in the dumped problem.
fn with_stack_modes(mut s: Scene) -> Scene {
    for (i, a) in s.actors.iter_mut().take(2).enumerate() {
        let p = *a.history.last().unwrap();
        let (c, sn) = (p.heading.cos(), p.heading.sin());
        let mode = |v_end: f32, probability: f32| ModeSpec {
            probability,
            dt: 0.1,
            points: (1..=30)
                .map(|k| {
                    let t = 0.1 * k as f32;
                    let d = p.speed * t + 0.5 * (v_end - p.speed) / 3.0 * t * t;
                    [p.x + c * d, p.y + sn * d]
                })
                .collect(),
            std: (1..=30).map(|k| 0.1 + 0.05 * k as f32).collect(),
        };
        a.predictions = if i == 0 {
            vec![mode(p.speed * 0.5, 0.6), mode(p.speed, 0.3)]
        } else {
            vec![mode(p.speed, 0.9)]
        };
    }
    s
}
