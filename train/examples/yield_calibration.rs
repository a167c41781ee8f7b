//! How calibrated the ego-conditioned marginals p(y_i | y_0 = a*) are about
//! slowing down: the reactive objective counts on an actor yielding when
//! the conditional moves its mass to slower samples.
//!
//! ```sh
//! cargo run --release -p rp-train --example yield_calibration -- rec/eval [W.json] [EVERY] [DELTA]
//! ```
//!
//! (default: the built-in weights, every 8th frame, δ = 1 m/s). Over the
//! actors with an ego edge, on the K samples the planner sees (no truth
//! inserted) and with a* the ego sample nearest the ego's true future:
//! v̄ is a sample's mean speed over the horizon, m the actor's marginal
//! mode, "slow" a sample with v̄ < v̄_m − δ; P_cond = p(slow | a*), P_marg =
//! b_i(slow), and the truth slowed when its v̄ < v̄_m − δ. Prints the
//! reliability of P_cond and P_marg (bins: mean prediction against the
//! observed rate), the actors whose conditional puts most mass on slow
//! samples where the marginal does not (the yields the reactive planner
//! relies on), and the predicted mean-speed shift E_cond[v̄] − E_marg[v̄]
//! binned against the true v̄ − E_marg[v̄]. Recordings with seeds below
//! 31000 count as the classic set, the others as the map set.

use rp_planner::{ModelParams, Weights};
use rp_train::bp::{self, BpConfig, BpGraph};
use rp_train::{fit, table};

/// One actor with an ego edge.
struct Row {
    map: bool,
    p_cond: f64,
    p_marg: f64,
    slowed: bool,
    shift_pred: f64,
    shift_true: f64,
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = args
        .next()
        .ok_or_else(|| anyhow::anyhow!("usage: yield_calibration DIR [W.json] [EVERY] [DELTA]"))?;
    let weights = match args.next() {
        Some(p) if p != "-" => Weights::from_json(&std::fs::read_to_string(&p)?)
            .map_err(|e| anyhow::anyhow!("{p}: {e}"))?,
        _ => Weights::default(),
    };
    let every: usize = args.next().map_or(Ok(8), |s| s.parse())?;
    let delta: f64 = args.next().map_or(Ok(1.0), |s| s.parse())?;
    let w = table::materialise(&weights, &ModelParams::default());
    let problems = fit::load(std::path::Path::new(&dir), every, 3, &w, false)?;
    let theta = table::read(&w);
    let cfg = BpConfig::default();
    let mut rows = Vec::new();
    for (seed, pb) in &problems {
        let Some(gt) = pb.gt else { continue };
        let q = pb.without_gt();
        let k = q.k;
        let (mut u, mut en) = (Vec::new(), Vec::new());
        q.unary_energies(&theta, &mut u);
        q.pair_energies(&theta, &mut en);
        let g = BpGraph::new(k, q.nodes, &q.edges);
        let tape = bp::forward(&g, &u, &en, &cfg);
        let a0 = q.nearest[0] as usize;
        for (e, &(i, n)) in q.edges.iter().enumerate() {
            if i != 0 {
                continue;
            }
            let lb = &tape.logb[n * k..(n + 1) * k];
            let v = &q.mean_speed[n * k..(n + 1) * k];
            let mode = (0..k).max_by(|&a, &b| lb[a].total_cmp(&lb[b])).unwrap_or(0);
            let bar = v[mode] as f64 - delta;
            let c = bp::conditional(&g, &u, &en, &tape, e, a0);
            let (mut p_cond, mut p_marg, mut e_cond, mut e_marg) = (0.0, 0.0, 0.0, 0.0);
            for b in 0..k {
                let (pc, pm, vb) = (c[b].exp(), lb[b].exp(), v[b] as f64);
                if vb < bar {
                    p_cond += pc;
                    p_marg += pm;
                }
                e_cond += pc * vb;
                e_marg += pm * vb;
            }
            let v_true = pb.mean_speed[n * pb.k + gt] as f64;
            rows.push(Row {
                map: *seed >= 31000,
                p_cond,
                p_marg,
                slowed: v_true < bar,
                shift_pred: e_cond - e_marg,
                shift_true: v_true - e_marg,
            });
        }
    }
    for (name, pick) in [("all", None), ("classic", Some(false)), ("map", Some(true))] {
        let r: Vec<&Row> = rows
            .iter()
            .filter(|r| pick.is_none_or(|m| r.map == m))
            .collect();
        report(name, &r, delta);
    }
    Ok(())
}

fn report(name: &str, rows: &[&Row], delta: f64) {
    let n = rows.len();
    println!("== {name}: {n} actors with an ego edge, slow = mean speed < the marginal mode's − {delta} m/s");
    let slowed = rows.iter().filter(|r| r.slowed).count();
    let mean = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / n.max(1) as f64;
    println!(
        "truth slowed {:.1} %; mean P_cond {:.1} %, mean P_marg {:.1} %",
        100.0 * slowed as f64 / n.max(1) as f64,
        100.0 * mean(&|r| r.p_cond),
        100.0 * mean(&|r| r.p_marg)
    );
    let edges = [0.0, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 1.0001];
    for (label, get) in [
        ("P_cond", (|r: &Row| r.p_cond) as fn(&Row) -> f64),
        ("P_marg", |r: &Row| r.p_marg),
    ] {
        println!("  {label:<7} bin      actors   mean prediction   truth slowed");
        for w in edges.windows(2) {
            let b: Vec<&&Row> = rows
                .iter()
                .filter(|r| get(r) >= w[0] && get(r) < w[1])
                .collect();
            if b.is_empty() {
                continue;
            }
            let m = b.iter().map(|r| get(r)).sum::<f64>() / b.len() as f64;
            let s = b.iter().filter(|r| r.slowed).count() as f64 / b.len() as f64;
            println!(
                "  [{:.2}, {:.2})  {:>8}   {:>14.1} %   {:>10.1} %",
                w[0],
                w[1].min(1.0),
                b.len(),
                100.0 * m,
                100.0 * s
            );
        }
    }
    let induced: Vec<&&Row> = rows
        .iter()
        .filter(|r| r.p_cond >= 0.5 && r.p_marg < 0.5)
        .collect();
    let ni = induced.len().max(1) as f64;
    println!(
        "  yields the ego induces (P_cond ≥ 0.5, P_marg < 0.5): {} actors, mean P_cond {:.1} %, mean P_marg {:.1} %, truth slowed {:.1} %",
        induced.len(),
        100.0 * induced.iter().map(|r| r.p_cond).sum::<f64>() / ni,
        100.0 * induced.iter().map(|r| r.p_marg).sum::<f64>() / ni,
        100.0 * induced.iter().filter(|r| r.slowed).count() as f64 / ni
    );
    println!("  predicted shift E_cond[v] − E_marg[v], m/s: actors, mean predicted, mean true v − E_marg[v]");
    let bins = [-100.0, -2.0, -1.0, -0.5, -0.1, 0.1, 0.5, 100.0];
    for w in bins.windows(2) {
        let b: Vec<&&Row> = rows
            .iter()
            .filter(|r| r.shift_pred >= w[0] && r.shift_pred < w[1])
            .collect();
        if b.is_empty() {
            continue;
        }
        let nb = b.len() as f64;
        println!(
            "  [{:>6.1}, {:>6.1})  {:>8}   {:>8.2}   {:>8.2}",
            w[0],
            w[1],
            b.len(),
            b.iter().map(|r| r.shift_pred).sum::<f64>() / nb,
            b.iter().map(|r| r.shift_true).sum::<f64>() / nb
        );
    }
}
