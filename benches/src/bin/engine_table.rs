//! Engine latency table: per configuration, R plans of the seeded bench
//! scene; median, p99, max, max/median and each stage's share of the
//! median plan. Writes `target/bench/engine.md` and prints it.
//! `cargo run --release -p rp-bench --bin engine_table -- [REPS]`

use rp_bench::{highway_scene, with_mode};
use rp_planner::{Engine, EngineConfig};
use rp_proto::*;
use std::fmt::Write;

fn pct(v: &[u64], q: f64) -> u64 {
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("REPS"))
        .unwrap_or(30);
    let mut md = String::new();
    writeln!(md, "| N | K | mode | threads | median ms | p99 ms | max ms | max/median | kept edges | LBP iters | stage shares (sample/unary/ego/actor/lbp/objective) |").unwrap();
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|").unwrap();
    for threads in [1usize, 2] {
        let mut engine = Engine::new(EngineConfig {
            threads,
            ..Default::default()
        })
        .unwrap();
        for n in [8usize, 32, 64] {
            for k in [50u16, 100] {
                for mode in ["nonreactive", "reactive"] {
                    let snap = with_mode(highway_scene(n, 1), mode, k)
                        .to_snapshot(FILE_STAMP_NS, u64::MAX / 2)
                        .unwrap();
                    let mut out = PlanResponse::new_boxed();
                    engine.plan(&snap, &mut out);
                    let mut totals = Vec::with_capacity(reps);
                    let mut shares = [0u64; 6];
                    for _ in 0..reps {
                        let t0 = monotonic_ns();
                        engine.plan(&snap, &mut out);
                        totals.push(monotonic_ns() - t0);
                        for (s, slot) in shares.iter_mut().zip([
                            timing::SAMPLE,
                            timing::UNARY,
                            timing::EGO_EDGES,
                            timing::ACTOR_EDGES,
                            timing::LBP,
                            timing::OBJECTIVE,
                        ]) {
                            *s += out.stage_ns[slot];
                        }
                    }
                    totals.sort_unstable();
                    let med = pct(&totals, 0.5);
                    let sum: u64 = shares.iter().sum::<u64>().max(1);
                    let sh: Vec<String> = shares
                        .iter()
                        .map(|s| format!("{:.0}%", 100.0 * *s as f64 / sum as f64))
                        .collect();
                    writeln!(
                        md,
                        "| {n} | {k} | {mode} | {threads} | {:.2} | {:.2} | {:.2} | {:.2} | {}/{} | {} ({}) | {} |",
                        med as f64 / 1e6,
                        pct(&totals, 0.99) as f64 / 1e6,
                        *totals.last().unwrap() as f64 / 1e6,
                        *totals.last().unwrap() as f64 / med as f64,
                        out.edges_kept,
                        out.edges_total,
                        out.lbp_iterations,
                        stop_reason::name(out.stop_reason),
                        sh.join("/")
                    )
                    .unwrap();
                    eprintln!("done N{n} K{k} {mode} t{threads}");
                }
            }
        }
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("engine.md"), &md).unwrap();
    print!("{md}");
}
