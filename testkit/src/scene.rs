//! Seeded test scenes: the highway bench scene used to measure the engine.
//!
//! One generator shared by the benchmarks (`rp-bench`), the load client
//! (`planner-load` in `rp-load`) and the tests, so that "N = 32, K = 100"
//! means the same scene everywhere. `rp-proto`'s own unit tests compile
//! this same file (`#[path]`), which is why it names the crate
//! `rp_proto` (inside `rp-proto`, `extern crate self as rp_proto`).

use rp_proto::*;

/// Deterministic xorshift stream for scene generation.
pub struct Rng(u64);

impl Rng {
    /// A stream from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// Lane spacing of the generated highway, m.
pub const LANE_WIDTH: f32 = 3.7;

fn vehicle(id: u32, x: f32, y: f32, v: f32, length: f32) -> Agent {
    Agent {
        id,
        class: AgentClass::Vehicle,
        length,
        width: 2.0,
        predictions: Vec::new(),
        history: (0..5)
            .map(|i| {
                let back = (4 - i) as f32 * 0.1;
                PoseSpec {
                    t: -(back as f64),
                    x: x - v * back,
                    y,
                    heading: 0.0,
                    speed: v,
                }
            })
            .collect(),
    }
}

/// Comfortable deceleration (m/s²) a follower may need to match its
/// leader's speed in [`highway_scene`].
const BENCH_BRAKE: f32 = 3.0;
/// Bumper-to-bumper gap (m) left after that braking.
const BENCH_MIN_GAP: f32 = 2.0;

/// The engine's bench scene: `n` actors spread over four lanes
/// within ±60 m of the ego (±120 m for n > 32) at 15–30 m/s, the ego in
/// lane 1 at 22 m/s with a lane goal, seeded. Each lane has its own speed
/// (drawn in 15–30 m/s) and each actor its speed within ±2 m/s of it.
/// Traffic is physically possible: actors never start within 8 m of
/// another vehicle in the same lane, nor so close behind a slower one that
/// braking at 3 m/s² would not stop the closing with 2 m to spare. (Speeds
/// drawn independently per actor put a 30 m/s car 8 m behind a 15 m/s one:
/// pairs whose every sample pair collides, crashes no plan can avoid,
/// which also kept loopy BP from converging.)
pub fn highway_scene(n: usize, seed: u64) -> Scene {
    let mut rng = Rng::new(seed);
    let half = if n > 32 { 120.0 } else { 60.0 };
    let lane_speed: [f32; 4] = std::array::from_fn(|_| rng.range(15.0, 30.0));
    // (x, lane, speed, length) of every vehicle placed, the ego first.
    let mut placed: Vec<(f32, usize, f32, f32)> = vec![(0.0, 1, 22.0, 4.6)];
    let mut actors = Vec::with_capacity(n);
    let mut tries = 0;
    while actors.len() < n && tries < 100_000 {
        tries += 1;
        let lane = (rng.unit() * 4.0) as usize % 4;
        let x = rng.range(-half, half);
        let v = (lane_speed[lane] + rng.range(-2.0, 2.0)).clamp(15.0, 30.0);
        let len = rng.range(4.2, 5.5);
        let clash = placed.iter().any(|&(px, pl, pv, plen)| {
            if pl != lane {
                return false;
            }
            // Follower f behind leader l: gap and closing speed.
            let (gap, closing) = if x < px {
                (px - x - 0.5 * (len + plen), v - pv)
            } else {
                (x - px - 0.5 * (len + plen), pv - v)
            };
            let need = BENCH_MIN_GAP + closing.max(0.0).powi(2) / (2.0 * BENCH_BRAKE);
            (px - x).abs() < 8.0 || gap < need
        });
        if clash {
            continue;
        }
        placed.push((x, lane, v, len));
        actors.push(vehicle(
            actors.len() as u32 + 1,
            x,
            lane as f32 * LANE_WIDTH,
            v,
            len,
        ));
    }
    Scene {
        seq: 0,
        client_id: 0,
        flags: 0,
        ego: vehicle(0, 0.0, LANE_WIDTH, 22.0, 4.6),
        actors,
        goal: GoalSpec::Lane {
            points: vec![[-500.0, LANE_WIDTH], [3000.0, LANE_WIDTH]],
        },
        lanes: (0..4)
            .map(|l| {
                LaneSpec::new(
                    31.0,
                    vec![
                        [-500.0, l as f32 * LANE_WIDTH],
                        [3000.0, l as f32 * LANE_WIDTH],
                    ],
                )
            })
            .collect(),
        obstacles: vec![],
        params: ParamOverrides::default(),
        prev_plan: vec![],
        ..Default::default()
    }
}

/// The scene with objective mode and K set.
pub fn with_mode(mut s: Scene, mode: &str, k: u16) -> Scene {
    s.params.mode = Some(mode.to_string());
    s.params.samples = Some(k);
    s
}

/// [`highway_scene`] filled towards capacity, for validation benches and
/// tests: every history has [`MAX_HISTORY`] poses (0.1 s apart), every lane
/// and the goal lane [`MAX_LANE_POINTS`] points, plus 4 obstacles beside the
/// road and a 30-waypoint previous plan.
pub fn dense_scene(n: usize, seed: u64) -> Scene {
    let mut s = highway_scene(n, seed);
    for a in std::iter::once(&mut s.ego).chain(s.actors.iter_mut()) {
        let now = *a.history.last().expect("generated agents have a history");
        a.history = (0..MAX_HISTORY)
            .map(|i| {
                let back = (MAX_HISTORY - 1 - i) as f32 * 0.1;
                PoseSpec {
                    t: -(back as f64),
                    x: now.x - now.speed * back,
                    ..now
                }
            })
            .collect();
    }
    let polyline = |y: f32| -> Vec<[f32; 2]> {
        (0..MAX_LANE_POINTS)
            .map(|i| [-500.0 + 3500.0 * i as f32 / (MAX_LANE_POINTS - 1) as f32, y])
            .collect()
    };
    for (l, lane) in s.lanes.iter_mut().enumerate() {
        lane.points = polyline(l as f32 * LANE_WIDTH);
    }
    s.goal = GoalSpec::Lane {
        points: polyline(LANE_WIDTH),
    };
    s.obstacles = (0..4)
        .map(|i| ObstacleSpec {
            x: -60.0 + 40.0 * i as f32,
            y: -2.0 * LANE_WIDTH,
            heading: 0.0,
            length: 6.0,
            width: 1.0,
        })
        .collect();
    s.prev_plan = (1..=30)
        .map(|k| {
            let t = k as f32 * 0.1;
            Waypoint {
                t,
                x: 22.0 * t,
                y: LANE_WIDTH,
                heading: 0.0,
                speed: 22.0,
                accel: 0.0,
                curvature: 0.0,
            }
        })
        .collect();
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bench scene is full and physically possible: every actor is
    /// placed, speeds stay in 15–30 m/s, and no follower starts closer to
    /// a same-lane leader than 3 m/s² braking needs.
    #[test]
    fn highway_scene_is_full_and_possible() {
        for n in [8, 32, 64] {
            for seed in 1..20 {
                let s = highway_scene(n, seed);
                assert_eq!(s.actors.len(), n, "n {n} seed {seed}");
                let mut all: Vec<&Agent> = s.actors.iter().collect();
                all.push(&s.ego);
                let now = |a: &Agent| *a.history.last().unwrap();
                for a in &s.actors {
                    assert!((15.0..=30.0).contains(&now(a).speed));
                }
                for (i, f) in all.iter().enumerate() {
                    for l in &all[i + 1..] {
                        let (pf, pl) = (now(f), now(l));
                        if (pf.y - pl.y).abs() > 0.1 {
                            continue;
                        }
                        let (f, l, pf, pl) = if pf.x < pl.x {
                            (f, l, pf, pl)
                        } else {
                            (l, f, pl, pf)
                        };
                        let gap = pl.x - pf.x - 0.5 * (f.length + l.length);
                        let closing = (pf.speed - pl.speed).max(0.0);
                        assert!(
                            gap >= BENCH_MIN_GAP + closing * closing / (2.0 * BENCH_BRAKE) - 1e-3,
                            "n {n} seed {seed}: gap {gap} closing {closing}"
                        );
                    }
                }
            }
        }
    }
}
