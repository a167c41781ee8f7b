//! Prints the rule planner's proposals and their scores for one scene:
//! `cargo run --release -p rp-planner --example rule_scores -- SCENE.json`
//!
//! Environment: `RULE_DUMP=A` prints proposal A's rollout, `RULE_PATHS=1`
//! the ego's lane paths, `RULE_FORECASTS=1` the forecasts at a few steps,
//! `RULE_CONTACTS=1` where the chosen proposal meets each forecast,
//! `RULE_REPEAT=N` plans N more times (for instruction counts).

use rp_planner::details::rule::RulePlanner;
use rp_planner::{Engine, EngineConfig};
use rp_proto::Scene;

fn main() {
    let path = std::env::args()
        .nth(1)
        .expect("usage: rule_scores SCENE.json");
    let text = std::fs::read_to_string(&path).expect("read scene");
    let scene = Scene::from_json(&text).expect("parse scene");
    let mut engine = Engine::new(EngineConfig::default()).expect("engine");
    let inputs = engine.scene_inputs(&scene).expect("valid scene");
    let mut rule = RulePlanner::new();
    let chosen = rule.plan(inputs.inits, inputs.map, &inputs.params, inputs.safety);
    let v = rule.proposals_view();
    println!(
        "{:>3} {:>5} {:>6} {:>5} | {:>4} {:>5} {:>5} {:>6} {:>5} | {:>7} {:>5} {:>4} {:>5} {:>4} | {:>6} {:>6} {:>6} | safety",
        "#", "path", "off", "frac", "mult", "coll", "off", "wrong", "spd!", "prog m", "prog", "ttc", "speed", "comf", "score", "v_end", "y_end"
    );
    for (a, (k, s)) in rule.kinds().iter().zip(rule.scores()).enumerate() {
        let last = (v.t - 1) * v.k + a;
        println!(
            "{:>3} {:>5} {:>6.1} {:>5.1} | {:>4.1} {:>5} {:>5} {:>6.1} {:>5} | {:>7.1} {:>5.2} {:>4.0} {:>5.2} {:>4.0} | {:>6.3} {:>6.2} {:>6.2} | {}{}",
            a,
            k.path.map_or("fixed".to_string(), |p| p.to_string()),
            k.offset_m,
            k.speed_fraction,
            s.multiplier,
            s.at_fault_collision,
            s.offroad,
            s.wrong_way_m,
            s.speeding,
            s.progress_m,
            s.progress,
            s.ttc,
            s.speed,
            s.comfort,
            s.score,
            v.v[last],
            v.y[last],
            rp_planner::details::safety::rule_names(s.safety)
                .collect::<Vec<_>>()
                .join(","),
            if a == chosen { "  <- chosen" } else { "" }
        );
    }
    if let Some(a) = std::env::var("RULE_DUMP")
        .ok()
        .and_then(|a| a.parse::<usize>().ok())
    {
        for st in 0..v.t {
            let i = st * v.k + a;
            println!(
                "{st:>2} x {:>7.2} y {:>6.2} h {:>6.3} v {:>5.2} a {:>5.2}",
                v.x[i], v.y[i], v.heading[i], v.v[i], v.accel[i]
            );
        }
    }
    if std::env::var("RULE_PATHS").is_ok() {
        for (b, r) in inputs.map.paths[0].iter().enumerate() {
            let (pts, cum) = inputs.map.path(*r);
            println!(
                "path {b}: {} points, offset {:.2}: {:?}",
                pts.len(),
                inputs.map.path_offset[0][b],
                pts.iter()
                    .zip(cum)
                    .map(|(p, c)| (p.x, p.y, *c))
                    .collect::<Vec<_>>()
            );
        }
        println!(
            "route {} points s0 {:.1}",
            inputs.map.route_pts.len(),
            inputs.map.route_s0
        );
    }
    if let Ok(n) = std::env::var("RULE_REPEAT") {
        // Rough wall time per plan (not a benchmark: see benches/benches/rule.rs).
        let n: u32 = n.parse().unwrap_or(100);
        let t0 = std::time::Instant::now();
        for _ in 0..n {
            rule.plan(inputs.inits, inputs.map, &inputs.params, inputs.safety);
        }
        println!(
            "{:.1} µs per plan",
            t0.elapsed().as_secs_f64() * 1e6 / n as f64
        );
    }
    if std::env::var("RULE_FORECASTS").is_ok() {
        let f = rule.forecasts_view();
        for j in 0..f.k {
            let at = |st: usize| (f.x[st * f.k + j], f.y[st * f.k + j]);
            println!(
                "forecast {j}: {:?} {:?} {:?} {:?}",
                at(0),
                at(8),
                at(16),
                at(f.t - 1)
            );
        }
    }
    if std::env::var("RULE_CONTACTS").is_ok() {
        contacts(&rule, chosen, inputs.inits[0].length, inputs.inits[0].width);
        for (n, i) in inputs.inits.iter().enumerate() {
            println!(
                "node {n}: ({:.1},{:.1}) h {:.2} v {:.1} fc {:?}",
                i.x,
                i.y,
                i.heading,
                i.speed,
                rule.forecasts_of(n)
            );
        }
    }
}

/// First contact of proposal `a` with each forecast (debug aid).
#[allow(dead_code)]
pub fn contacts(rule: &RulePlanner, a: usize, ego_l: f32, ego_w: f32) {
    use rp_planner::details::geometry::{obb_overlap, Obb};
    let v = rule.proposals_view();
    let f = rule.forecasts_view();
    for j in 0..f.k {
        for st in 0..v.t.min(f.t) {
            let i = st * v.k + a;
            let e = Obb {
                centre: glam::Vec2::new(v.x[i], v.y[i]),
                c: v.c[i],
                s: v.s[i],
                hl: 0.5 * ego_l + 0.2,
                hw: 0.5 * ego_w + 0.2,
            };
            let q = st * f.k + j;
            let o = Obb {
                centre: glam::Vec2::new(f.x[q], f.y[q]),
                c: f.c[q],
                s: f.s[q],
                hl: 2.25,
                hw: 1.0,
            };
            if obb_overlap(&e, &o) {
                println!("proposal {a} meets forecast {j} at step {st}: ego ({:.1},{:.1}) fc ({:.1},{:.1}) fc v {:.1} h {:.2}", v.x[i], v.y[i], f.x[q], f.y[q], f.v[q], f.heading[q]);
                break;
            }
        }
    }
}
