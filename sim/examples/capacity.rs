//! The largest number of lanes and boundary pieces the simulator sends in
//! one scene, over a set's split (every step of every episode, the IDM
//! baseline ego driving its route; the scene is the one a reactive
//! planner would get):
//! `cargo run --release -p rp-sim --example capacity -- [SET] [SPLIT]`
//! (default `map test`; `TRAFFIC=idm-mobil` etc. for another actor
//! population). The wire carries 48 lanes and 64 boundaries.

use rp_sim::episode::{run_episode_observed, SimOptions, Variant, Watch};
use rp_sim::scenario::{builtin_set, scenario_for_seed, set_split_seeds};
use rp_sim::world::World;
use std::collections::BTreeMap;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let set = a.first().map_or("map", |s| s.as_str());
    let split = a.get(1).map_or("test", |s| s.as_str());
    let tpl = builtin_set(set).expect("set is classic or map");
    let seeds = set_split_seeds(set, split).expect("split is val or test");
    let opts = SimOptions::default();
    let traffic = rp_sim::traffic::Traffic::from_env().expect("TRAFFIC");
    // template → (max lanes, max boundaries, scenes)
    let mut per: BTreeMap<String, (usize, usize, usize)> = BTreeMap::new();
    for seed in seeds.clone() {
        let sc = scenario_for_seed(&tpl, seed).with_traffic(traffic);
        let e = per.entry(sc.template.clone()).or_default();
        let mut obs = |_: &World, s: Option<&rp_proto::Scene>| {
            if let Some(s) = s {
                e.0 = e.0.max(s.lanes.len());
                e.1 = e.1.max(s.boundaries.len());
                e.2 += 1;
            }
        };
        run_episode_observed(
            &sc,
            Variant::BaselineIdm,
            None,
            &opts,
            Watch {
                frames: None,
                observer: Some(&mut obs),
                past_end_steps: 0,
            },
        )
        .expect("episode runs");
    }
    println!("{set} {split} (seeds {seeds:?}): largest scene per template");
    println!(
        "{:<22} {:>6} {:>11} {:>7}",
        "template", "lanes", "boundaries", "scenes"
    );
    let (mut l, mut b) = (0, 0);
    for (t, (ml, mb, n)) in &per {
        println!("{t:<22} {ml:>6} {mb:>11} {n:>7}");
        l = l.max(*ml);
        b = b.max(*mb);
    }
    println!(
        "all: {l} lanes (cap {}), {b} boundary pieces (cap {})",
        rp_proto::MAX_LANES,
        rp_proto::MAX_BOUNDARIES
    );
}
