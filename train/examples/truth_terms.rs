//! Which unary terms a model charges the recorded true futures, against the
//! sample it finds most likely: per term, the mean energy of each actor's
//! truth and of its lowest-energy sample.
//!
//! ```sh
//! cargo run --release -p rp-train --example truth_terms -- rec/eval [W.json] [EVERY]
//! ```
//!
//! (default: the built-in weights, every 64th frame).

use rp_planner::{ModelParams, Weights};
use rp_train::{fit, table};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = args
        .next()
        .ok_or_else(|| anyhow::anyhow!("usage: truth_terms DIR [W.json] [EVERY]"))?;
    let weights = match args.next() {
        Some(p) => Weights::from_json(&std::fs::read_to_string(&p)?)
            .map_err(|e| anyhow::anyhow!("{p}: {e}"))?,
        None => Weights::default(),
    };
    let every: usize = args.next().map_or(Ok(64), |s| s.parse())?;
    let w = table::materialise(&weights, &ModelParams::default());
    let problems = fit::load(std::path::Path::new(&dir), every, 3, &w, false)?;
    let theta = table::read(&w);
    let s = table::unary_slots();
    let mut names: Vec<String> = table::UNARY.iter().map(|u| u.name.to_string()).collect();
    names.extend(
        table::UNARY_SHARED
            .iter()
            .map(|(n, _)| format!("{n} (hard terms)")),
    );
    let (mut truth, mut best) = (vec![0.0f64; s], vec![0.0f64; s]);
    let (mut actors, mut above_50) = (0usize, 0usize);
    for (_, p) in &problems {
        let Some(g) = p.gt else { continue };
        for node in 1..p.nodes {
            let c = p.group[node];
            let term = |a: usize, f: usize| {
                let x = p.ux[(node * p.k + a) * s + f] as f64;
                let th = match f.checked_sub(table::UNARY.len()) {
                    None => theta[table::unary_index(c, f)],
                    Some(j) => theta[table::pair_index_of(table::UNARY_SHARED[j].0)],
                };
                th * x
            };
            let total = |a: usize| (0..s).map(|f| term(a, f)).sum::<f64>();
            let b = (0..p.k)
                .filter(|&a| a != g)
                .min_by(|&a, &b| total(a).total_cmp(&total(b)))
                .unwrap_or(0);
            for f in 0..s {
                truth[f] += term(g, f);
                best[f] += term(b, f);
            }
            above_50 += (total(g) > 50.0) as usize;
            actors += 1;
        }
    }
    let n = actors.max(1) as f64;
    println!("{actors} actors, {above_50} whose truth's unary energy exceeds 50 nats");
    println!("{:<22} {:>12} {:>12}", "term", "truth", "best sample");
    for f in 0..s {
        println!(
            "{:<22} {:>12.3} {:>12.3}",
            names[f],
            truth[f] / n,
            best[f] / n
        );
    }
    Ok(())
}
