//! Prints the seeded bench scene as JSON (for `plannerd plan`, the load
//! client, or inspection): `bench_scene N [SEED] [K]`.

fn main() {
    let mut a = std::env::args().skip(1);
    let n: usize = a.next().and_then(|s| s.parse().ok()).unwrap_or(32);
    let seed: u64 = a.next().and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut scene = rp_bench::highway_scene(n, seed);
    if let Some(k) = a.next().and_then(|s| s.parse().ok()) {
        scene.params.samples = Some(k);
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&scene).expect("serialise")
    );
}
