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
            gamma: Some(rp_planner::ModelParams::default().gamma),
            w_s: Some(rp_planner::ModelParams::default().w_s),
            plan_gamma: Some(rp_planner::ModelParams::default().gamma),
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
