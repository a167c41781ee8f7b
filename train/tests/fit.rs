//! Fitting on real recordings (two short simulated episodes): learning
//! rate 0 returns the defaults exactly, a few steps lower the loss, and a
//! run is deterministic for a seed whatever the thread count.

use rp_planner::{ModelParams, Weights};
use rp_proto::record::{RecordWriter, KIND_FUTURES};
use rp_sim::episode::{SimOptions, Variant};
use rp_sim::record::{record_episode, RecordSpec};
use rp_sim::scenario::{builtin_templates, scenario_for_seed};
use rp_train::bp::{BpConfig, LossKind};
use rp_train::fit::{self, FitOptions, LossOptions};
use rp_train::problem::Problem;
use rp_train::table;

fn recordings() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rp-train-fit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tpl = builtin_templates();
    for seed in [10_001u64, 10_004] {
        let sc = scenario_for_seed(&tpl, seed);
        let (_, frames) = record_episode(
            &sc,
            Variant::BaselineIdm,
            None,
            &SimOptions::default(),
            RecordSpec {
                horizon: 30,
                stride: 10,
                episode: seed,
            },
        )
        .unwrap();
        let mut w =
            RecordWriter::create(&dir.join(format!("ep-{seed}.rprec")), KIND_FUTURES).unwrap();
        for f in &frames {
            w.write(f).unwrap();
        }
        w.finish().unwrap();
    }
    dir
}

fn opts(lr: f64) -> FitOptions {
    FitOptions {
        loss: LossOptions {
            kind: LossKind::Ignore,
            pair_weight: 1.0,
            bp: BpConfig::default(),
        },
        lr,
        epochs: 2,
        batch: 4,
        seed: 3,
        freeze: vec![],
        progress: false,
    }
}

#[test]
fn fit_on_recordings() {
    let dir = recordings();
    let params = ModelParams::default();
    let base = table::materialise(&Weights::handset(), &params);
    let data = fit::load(&dir, 1, 3, &base, false).unwrap();
    assert!(data.len() >= 8, "{} problems", data.len());
    let pbs: Vec<&Problem> = data.iter().map(|p| &p.1).collect();
    let (train, held) = pbs.split_at(pbs.len() * 3 / 4);
    let theta0 = table::read(&base);

    // Learning rate 0: the file is the defaults.
    let (t0, curve0) = fit::fit(train, held, &theta0, &opts(0.0));
    let w0 = fit::weights_for(&Weights::handset(), &params, &t0);
    assert_eq!(w0, Weights::handset());
    let json = serde_json::to_string_pretty(&w0).unwrap();
    assert_eq!(Weights::from_json(&json).unwrap(), Weights::handset());
    assert_eq!(
        json + "\n",
        include_str!("../../weights/handset.json"),
        "the file of an unchanged model is the shipped hand-set file"
    );
    assert_eq!(curve0.len(), 3);

    // A few steps lower the training loss.
    let (t1, curve) = fit::fit(train, held, &theta0, &opts(0.05));
    assert_ne!(t1, theta0);
    assert!(curve[2].train < curve[0].train, "{curve:?}");
    assert!(t1.iter().all(|&x| x >= 0.0));
    Weights::from_json(
        &serde_json::to_string(&fit::weights_for(&Weights::handset(), &params, &t1)).unwrap(),
    )
    .expect("learned weights load");

    // Deterministic for a seed on one or two threads.
    let run = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| fit::fit(train, held, &theta0, &opts(0.05)))
    };
    assert_eq!(run(1), run(2));
    std::fs::remove_dir_all(&dir).unwrap();
}
