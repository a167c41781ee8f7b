//! Stable part of the fuzzing (CI has no nightly): every seed, every file
//! of the stored corpus and every regression input through the harness,
//! then a bounded random campaign of structured mutations.
//!
//! * `RP_FUZZ_ITERS` (default 20 000): mutations in the campaign.
//! * `RP_FUZZ_SEED` (default 1): its PRNG seed.
//! * `RP_FUZZ_WRITE_SEEDS=DIR`: also write the seed inputs to DIR (the
//!   cargo-fuzz corpus is seeded from them, see docs/reliability.md).

use rp_proto::{Scene, SceneSnapshot};
use rp_tests::fuzz::{seed_from_scene, Harness, Outcome};
use std::path::Path;

fn seeds() -> Vec<(String, Vec<u8>)> {
    let root = rp_tests::workspace_root();
    let mut out = Vec::new();
    for dir in ["examples/scenes", "tests/fixtures"] {
        let mut files: Vec<_> = std::fs::read_dir(root.join(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        files.sort();
        for p in files {
            let Ok(scene) = Scene::read_json_file(&p) else {
                continue;
            };
            if let Some(b) = seed_from_scene(&scene) {
                out.push((p.file_name().unwrap().to_string_lossy().into_owned(), b));
            }
        }
    }
    for n in [0, 1, 8, 32, 64] {
        let s = rp_testkit::scene::highway_scene(n, 7);
        out.push((format!("highway_{n}"), seed_from_scene(&s).unwrap()));
    }
    out
}

fn files_in(dir: &Path) -> Vec<std::path::PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<_> = rd
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && p.extension().is_none_or(|x| x != "md"))
        .collect();
    v.sort();
    v
}

/// xorshift64*: a small deterministic PRNG.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const SPECIAL_F32: [f32; 10] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    0.0,
    -0.0,
    f32::MAX,
    f32::MIN_POSITIVE,
    1e-30,
    -1e30,
    1.0,
];

/// One structured mutation of a full-size `buf` (aligned words, special
/// floats, counts, bit flips, splices).
fn mutate(rng: &mut Rng, buf: &mut [u8], other: &[u8]) {
    let len = buf.len();
    match rng.below(7) {
        0 => {
            let i = rng.below(len);
            buf[i] ^= 1 << rng.below(8);
        }
        1 => {
            let i = rng.below(len);
            buf[i] = rng.next() as u8;
        }
        2 => {
            let i = rng.below(len / 4) * 4;
            let v = SPECIAL_F32[rng.below(SPECIAL_F32.len())];
            buf[i..i + 4].copy_from_slice(&v.to_le_bytes());
        }
        3 => {
            // Small integers where counts and codes live.
            let i = rng.below(len / 2) * 2;
            let v = [
                0u16,
                1,
                2,
                3,
                7,
                31,
                32,
                49,
                50,
                51,
                63,
                64,
                65,
                127,
                128,
                129,
                u16::MAX,
            ][rng.below(17)];
            buf[i..i + 2].copy_from_slice(&v.to_le_bytes());
        }
        4 => {
            // The header (first 64 bytes): counts, flags, stamps.
            let i = rng.below(64);
            buf[i] = rng.next() as u8;
        }
        5 => {
            let i = rng.below(len / 8) * 8;
            let v = [0u64, 1, u64::MAX, u64::MAX / 2, 1 << 63][rng.below(5)];
            buf[i..i + 8].copy_from_slice(&v.to_le_bytes());
        }
        _ => {
            let a = rng.below(len);
            let n = rng
                .below(512)
                .min(len - a)
                .min(other.len().saturating_sub(a));
            buf[a..a + n].copy_from_slice(&other[a..a + n]);
        }
    }
}

#[test]
fn fuzz_seeds_corpus_and_bounded_campaign() {
    let seeds = seeds();
    assert!(seeds.len() >= 8, "seeds from the example scenes");
    if let Ok(dir) = std::env::var("RP_FUZZ_WRITE_SEEDS") {
        std::fs::create_dir_all(&dir).unwrap();
        for (name, b) in &seeds {
            std::fs::write(Path::new(&dir).join(format!("seed_{name}")), b).unwrap();
        }
    }
    let mut h = Harness::new();
    for (name, b) in &seeds {
        let o = h.run(b);
        assert!(matches!(o, Outcome::Planned(_)), "seed {name}: {o:?}");
    }
    // Stored corpus and regression inputs (raw bytes: a layout change makes
    // them arbitrary bytes, which the harness must still survive).
    let root = rp_tests::workspace_root();
    let mut replayed = 0;
    for dir in ["fuzz/corpus/snapshot", "fuzz/regressions/snapshot"] {
        for p in files_in(&root.join(dir)) {
            h.run(&std::fs::read(&p).unwrap());
            replayed += 1;
        }
    }
    let iters: u64 = std::env::var("RP_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000);
    let seed: u64 = std::env::var("RP_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let mut rng = Rng(seed.max(1) * 0x9E37_79B9_7F4A_7C15);
    let (mut rejected, mut planned, mut other) = (0u64, 0u64, 0u64);
    let mut buf = Vec::with_capacity(std::mem::size_of::<SceneSnapshot>());
    for _ in 0..iters {
        let (_, base) = &seeds[rng.below(seeds.len())];
        let (_, other_seed) = &seeds[rng.below(seeds.len())];
        buf.clear();
        buf.extend_from_slice(base);
        for _ in 0..1 + rng.below(4) {
            mutate(&mut rng, &mut buf, other_seed);
        }
        if rng.below(16) == 0 {
            let n = rng.below(buf.len());
            buf.truncate(n);
        }
        match h.run(&buf) {
            Outcome::Rejected => rejected += 1,
            Outcome::Planned(_) => planned += 1,
            _ => other += 1,
        }
    }
    eprintln!(
        "fuzz replay: {} seeds, {replayed} stored inputs, {iters} mutations: \
         {rejected} rejected, {planned} planned, {other} expired/echo",
        seeds.len()
    );
    if iters >= 1000 {
        assert!(rejected > 0 && planned > 0, "a vacuous campaign");
    }
}
