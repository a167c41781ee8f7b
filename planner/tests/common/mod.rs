//! Scene builders shared by the planner tests.
#![allow(dead_code)]

use rp_proto::*;

/// An agent with a short constant-velocity history ending at (x, y).
pub fn agent(id: u32, x: f32, y: f32, heading: f32, v: f32) -> Agent {
    let (s, c) = heading.sin_cos();
    Agent {
        predictions: Vec::new(),
        id,
        class: AgentClass::Vehicle,
        length: 4.5,
        width: 2.0,
        history: (0..3)
            .map(|i| {
                let back = (2 - i) as f32 * 0.1;
                PoseSpec {
                    t: -(back as f64),
                    x: x - c * v * back,
                    y: y - s * v * back,
                    heading,
                    speed: v,
                }
            })
            .collect(),
    }
}

/// A scene with the given ego and actors, no map.
pub fn scene(ego: Agent, actors: Vec<Agent>) -> Scene {
    Scene {
        seq: 0,
        client_id: 0,
        flags: 0,
        ego,
        actors,
        goal: GoalSpec::None,
        lanes: vec![],
        obstacles: vec![],
        params: ParamOverrides::default(),
        prev_plan: vec![],
        ..Default::default()
    }
}

/// Loads an example scene from `examples/scenes/`.
pub fn example(name: &str) -> Scene {
    let path = format!("{}/../examples/scenes/{name}", env!("CARGO_MANIFEST_DIR"));
    Scene::from_json(&std::fs::read_to_string(&path).expect("example scene")).expect("parse")
}

/// Moves a whole scene: rotate by `th` about the origin, then translate.
pub fn transform(s: &Scene, th: f32, dx: f32, dy: f32) -> Scene {
    let (sn, cs) = th.sin_cos();
    let tp = |x: f32, y: f32| (cs * x - sn * y + dx, sn * x + cs * y + dy);
    let mut out = s.clone();
    for a in std::iter::once(&mut out.ego).chain(out.actors.iter_mut()) {
        for p in &mut a.history {
            (p.x, p.y) = tp(p.x, p.y);
            p.heading += th;
        }
    }
    for l in &mut out.lanes {
        for p in &mut l.points {
            let q = tp(p[0], p[1]);
            *p = [q.0, q.1];
        }
    }
    out.goal = match &s.goal {
        GoalSpec::Point { x, y } => {
            let q = tp(*x, *y);
            GoalSpec::Point { x: q.0, y: q.1 }
        }
        GoalSpec::Lane { points } => GoalSpec::Lane {
            points: points
                .iter()
                .map(|p| {
                    let q = tp(p[0], p[1]);
                    [q.0, q.1]
                })
                .collect(),
        },
        GoalSpec::None => GoalSpec::None,
        GoalSpec::Route => GoalSpec::Route,
    };
    for o in &mut out.obstacles {
        (o.x, o.y) = tp(o.x, o.y);
        o.heading += th;
    }
    for b in &mut out.boundaries {
        for p in &mut b.points {
            let q = tp(p[0], p[1]);
            *p = [q.0, q.1];
        }
    }
    for w in &mut out.prev_plan {
        (w.x, w.y) = tp(w.x, w.y);
        w.heading += th;
    }
    out
}
