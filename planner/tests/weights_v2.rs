//! Weights file version 2: version 1 loads with the new terms off, other
//! versions are refused with a clear error,
//! the interaction section's defaults reproduce the symmetric model bit for
//! bit, and a non-zero "who reacts to whom" weight changes the energies.

mod common;

use rp_planner::{Engine, EngineConfig, InteractionWeights, Weights};

#[test]
fn versions_other_than_1_and_2_are_refused() {
    // A version-1 file: no map terms, no interaction section.
    let mut v1: serde_json::Value = serde_json::to_value(Weights::default()).unwrap();
    v1["version"] = 1.into();
    v1.as_object_mut().unwrap().remove("interaction");
    for class in ["ego", "vehicle", "cyclist", "pedestrian"] {
        let c = v1[class].as_object_mut().unwrap();
        for k in [
            "offroad",
            "boundary",
            "boundary_clearance",
            "speed_hard",
            "out_of_lane",
            "consistency",
        ] {
            c.remove(k);
        }
    }
    let w1 = Weights::from_json(&v1.to_string()).expect("version 1 loads");
    assert_eq!(
        (w1.ego.offroad, w1.vehicle.out_of_lane, w1.ego.consistency),
        (0.0, 0.0, 0.0)
    );
    assert!(w1.interaction.features_off());
    let mut v: serde_json::Value = serde_json::to_value(Weights::default()).unwrap();
    v["version"] = 0.into();
    let e = Weights::from_json(&v.to_string()).unwrap_err();
    assert_eq!(e.field, "version");
    assert!(e.problem.contains("version 0 is not 1 or 2"), "{e}");
    v["version"] = 3.into();
    v["new_section"] = 1.into();
    let e = Weights::from_json(&v.to_string()).unwrap_err();
    assert_eq!(
        e.field, "version",
        "a newer file gets the version error first: {e}"
    );
    v = serde_json::to_value(Weights::default()).unwrap();
    v["interaction"]["collision_behind"] = (-1.0).into();
    assert_eq!(
        Weights::from_json(&v.to_string()).unwrap_err().field,
        "interaction"
    );
    let handset = include_str!("../../weights/handset.json");
    let w = Weights::from_json(handset).expect("shipped hand-set file loads");
    assert_eq!(w, Weights::handset());
    let learned =
        Weights::from_json(include_str!("../../weights/learned.json")).expect("learned file loads");
    // The built-in default is the learned file, not the hand-set model.
    assert_eq!(learned, Weights::default());
    assert_ne!(learned, Weights::handset());
    // Its fitted γ shapes the predictions; the planner keeps γ = 100.
    assert_eq!(learned.interaction.plan_gamma, Some(100.0));
}

fn plan_with(w: Weights) -> (rp_proto::Plan, rp_planner::Explanation) {
    let mut e = Engine::new(EngineConfig {
        weights: w,
        ..EngineConfig::default()
    })
    .unwrap();
    e.explain(&common::example("lane_merge.json")).unwrap()
}

#[test]
fn defaults_are_bit_identical_and_features_act() {
    // γ / w_s given explicitly at the configuration's values, and a
    // planning γ equal to the model's, change nothing.
    let base = plan_with(Weights::handset());
    let explicit = plan_with(Weights {
        interaction: InteractionWeights {
            gamma: Some(rp_planner::ModelParams::default().model.gamma),
            w_s: Some(rp_planner::ModelParams::default().model.w_s),
            plan_gamma: Some(rp_planner::ModelParams::default().model.gamma),
            ..Default::default()
        },
        ..Weights::handset()
    });
    assert_eq!(base.0.waypoints, explicit.0.waypoints);
    assert_eq!(
        serde_json::to_string(&base.1).unwrap(),
        serde_json::to_string(&explicit.1).unwrap()
    );
    let on = plan_with(Weights {
        interaction: InteractionWeights {
            safety_behind: 0.5,
            safety_ahead: 0.5,
            closing_speed: 2.0,
            ..Default::default()
        },
        ..Weights::handset()
    });
    assert_ne!(
        serde_json::to_string(&base.1).unwrap(),
        serde_json::to_string(&on.1).unwrap(),
        "non-zero feature weights must change the model"
    );
}

/// The planning λ_c a weights file carries is the engine's default λ_c:
/// the built-in learned weights plan at the file's value, the hand-set
/// ones at theirs, weights without one at the configuration's, and a
/// request's λ_c wins over all of them.
#[test]
fn the_default_lambda_c_is_the_weights() {
    let v: serde_json::Value =
        serde_json::from_str(include_str!("../../weights/learned.json")).unwrap();
    let file_lc = v["lambda_c"]
        .as_f64()
        .expect("learned.json carries lambda_c") as f32;
    assert_eq!(file_lc, 12.0);
    let engine = |w: Weights| {
        Engine::new(EngineConfig {
            weights: w,
            ..EngineConfig::default()
        })
        .unwrap()
    };
    let lc = |w: Weights| engine(w).config().params.objective.lambda_c;
    assert_eq!(
        Engine::new(EngineConfig::default())
            .unwrap()
            .config()
            .params
            .objective
            .lambda_c,
        file_lc
    );
    assert_eq!(lc(Weights::handset()), 16.0);
    let without = Weights {
        lambda_c: None,
        ..Weights::default()
    };
    assert_eq!(
        lc(without),
        rp_planner::ModelParams::default().objective.lambda_c
    );
    assert_ne!(lc(without), file_lc);
    // What the plans use (the explain dump's effective parameters), and
    // the objective's actor term: the default plans as an explicit 12.
    let mut e = engine(Weights::default());
    let s = common::example("lane_merge.json");
    let with = |lc: Option<f32>| {
        let mut r = s.clone();
        r.params.lambda_c = lc;
        r
    };
    let (p_default, x_default) = e.explain(&with(None)).unwrap();
    assert_eq!(x_default.params.lambda_c, file_lc);
    let (p_12, _) = e.explain(&with(Some(12.0))).unwrap();
    assert_eq!(p_default.cost, p_12.cost);
    assert_eq!(p_default.chosen_index, p_12.chosen_index);
    let (p_1, x_1) = e.explain(&with(Some(1.0))).unwrap();
    assert_eq!(x_1.params.lambda_c, 1.0);
    assert_ne!(p_default.cost.actor, p_1.cost.actor);
    // A bad value in a file is refused by name.
    let mut bad: serde_json::Value = serde_json::to_value(Weights::default()).unwrap();
    bad["lambda_c"] = (-1.0).into();
    assert_eq!(
        Weights::from_json(&bad.to_string()).unwrap_err().field,
        "lambda_c"
    );
}
