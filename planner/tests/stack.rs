//! The stack's predicted modes as samples: a mode that matches what the
//! actor does takes most of its belief, a mode of probability 0 changes
//! nothing, and the answer says which predictions came from the stack.

mod common;
use common::*;
use rp_planner::{Engine, EngineConfig};
use rp_proto::*;

/// An actor driving +x at 10 m/s beside the ego's lane; truth: it turns
/// left on a 25 m radius (its history is straight, nothing in the scene
/// says it will turn).
fn scene_with(modes: Vec<ModeSpec>) -> Scene {
    let mut actor = agent(1, 20.0, 6.0, 0.0, 10.0);
    actor.predictions = modes;
    let mut s = scene(agent(0, 0.0, 0.0, 0.0, 10.0), vec![actor]);
    s.params.samples = Some(64);
    s
}

/// The turn at 0.1 s steps for 3 s, with its standard deviations.
fn turn(probability: f32) -> ModeSpec {
    let (r, v) = (25.0f32, 10.0f32);
    let points = (1..=30)
        .map(|k| {
            let a = v * 0.1 * k as f32 / r;
            [20.0 + r * a.sin(), 6.0 + r * (1.0 - a.cos())]
        })
        .collect();
    ModeSpec {
        probability,
        dt: 0.1,
        points,
        std: (1..=30).map(|k| 0.2 + 0.05 * k as f32).collect(),
    }
}

fn straight(probability: f32) -> ModeSpec {
    ModeSpec {
        probability,
        dt: 0.5,
        points: (1..=6).map(|k| [20.0 + 5.0 * k as f32, 6.0]).collect(),
        std: vec![],
    }
}

/// Belief of actor 1 on samples ending within 2 m of the turn's end.
fn mass_on_turn(e: &mut Engine, s: &Scene) -> (f32, f32) {
    let (_, ex) = e.explain(s).unwrap();
    let end = *turn(1.0).points.last().unwrap();
    let node = &ex.nodes[1];
    let mut near = 0.0;
    let mut stack = 0.0;
    for (b, traj) in node.samples.iter().enumerate() {
        let last = traj.last().unwrap();
        if (last[0] - end[0]).hypot(last[1] - end[1]) < 2.0 {
            near += ex.beliefs[1][b];
        }
        if node.from_stack[b] > 0 {
            stack += ex.beliefs[1][b];
        }
    }
    (near, stack)
}

#[test]
fn a_mode_that_matches_the_truth_takes_most_of_the_belief() {
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    let (without, none) = mass_on_turn(&mut e, &scene_with(vec![]));
    assert_eq!(none, 0.0);
    let (with, stack) = mass_on_turn(&mut e, &scene_with(vec![turn(0.8), straight(0.2)]));
    assert!(
        without < 0.05,
        "own samples already predict the turn: {without}"
    );
    assert!(
        with > 0.5,
        "belief near the turn: {with} (on stack samples {stack})"
    );
}

#[test]
fn a_mode_of_probability_zero_changes_nothing() {
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    let bare = e.plan_scene(&scene_with(vec![]), None).unwrap();
    let zero = e.plan_scene(&scene_with(vec![turn(0.0)]), None).unwrap();
    assert_eq!(bare.waypoints, zero.waypoints);
    assert_eq!(bare.predictions, zero.predictions);
    assert_eq!(bare.cost, zero.cost);
    let (_, ex) = e.explain(&scene_with(vec![turn(0.0)])).unwrap();
    assert!(ex.nodes[1].from_stack.iter().all(|&m| m == 0));
}

#[test]
fn the_answer_says_which_predictions_came_from_the_stack() {
    let mut e = Engine::new(EngineConfig::default()).unwrap();
    let p = e.plan_scene(&scene_with(vec![turn(0.9)]), None).unwrap();
    let pr = &p.predictions[0];
    assert!(pr.trajectories.iter().any(|t| t.from_stack), "{pr:?}");
    let p = e.plan_scene(&scene_with(vec![]), None).unwrap();
    assert!(p.predictions[0].trajectories.iter().all(|t| !t.from_stack));
    // The unary of a stack sample carries −w_pred · ln p(mode): the same
    // mode at probability 0.9 and 0.45 (the modes summing to 1 both times)
    // differs by ln 2 there.
    let mut u = |prob: f32| {
        let (_, ex) = e
            .explain(&scene_with(vec![turn(prob), straight(1.0 - prob)]))
            .unwrap();
        let n = &ex.nodes[1];
        let b = n.from_stack.iter().position(|&m| m == 1).unwrap();
        (n.unary[b], ex.params.w_pred)
    };
    let ((hi, w), (lo, _)) = (u(0.9), u(0.45));
    assert!(((lo - hi) - w * 2f32.ln()).abs() < 1e-4, "{hi} {lo}");
}
