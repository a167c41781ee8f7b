//! The learnable parameter vector θ: one table entry per weight of the
//! [`Weights`] file, with the feature it multiplies. The energies are
//! linear in θ: `U_n(a) = Σ_p θ_p·X_p(n, a)` and `E_ij(a, b) = Σ_p θ_p·X_p(i, j, a, b)`.
//!
//! Adding a weight is one line: a unary weight in [`UNARY`] (it is learned
//! for every class of [`CLASSES`]), an interaction weight in [`PAIR`].

use rp_planner::details::energy::UnaryFeatures;
use rp_planner::details::interaction::PairFeatures;
use rp_planner::{ModelParams, UnaryWeights, Weights};

/// One unary weight: name, read, write, the feature it multiplies and the
/// scale of its optimisation steps when it starts at 0.
pub struct UnaryEntry {
    /// Field name.
    pub name: &'static str,
    /// Reads the weight.
    pub get: fn(&UnaryWeights) -> f32,
    /// Writes the weight.
    pub set: fn(&mut UnaryWeights, f32),
    /// The feature it multiplies.
    pub feature: fn(&UnaryFeatures) -> f32,
    /// Smallest step scale (a weight's own magnitude is used when larger).
    pub floor: f32,
}

/// Every learnable unary weight (`obstacle_clearance` and
/// `boundary_clearance` are distances inside features, not weights, and
/// stay fixed; `offroad` and `speed_hard` scale γ-charged hard terms and
/// stay fixed too, see [`UNARY_SHARED`]).
pub const UNARY: &[UnaryEntry] = &[
    UnaryEntry {
        name: "deviation",
        get: |w| w.deviation,
        set: |w, v| w.deviation = v,
        feature: |f| f.deviation,
        floor: 0.01,
    },
    UnaryEntry {
        name: "accel",
        get: |w| w.accel,
        set: |w, v| w.accel = v,
        feature: |f| f.accel,
        floor: 0.01,
    },
    UnaryEntry {
        name: "jerk",
        get: |w| w.jerk,
        set: |w, v| w.jerk = v,
        feature: |f| f.jerk,
        floor: 0.001,
    },
    UnaryEntry {
        name: "lat_accel",
        get: |w| w.lat_accel,
        set: |w, v| w.lat_accel = v,
        feature: |f| f.lat_accel,
        floor: 0.01,
    },
    UnaryEntry {
        name: "overspeed",
        get: |w| w.overspeed,
        set: |w, v| w.overspeed = v,
        feature: |f| f.overspeed,
        floor: 0.01,
    },
    UnaryEntry {
        name: "underspeed",
        get: |w| w.underspeed,
        set: |w, v| w.underspeed = v,
        feature: |f| f.underspeed,
        floor: 0.01,
    },
    UnaryEntry {
        name: "lane_offset",
        get: |w| w.lane_offset,
        set: |w, v| w.lane_offset = v,
        feature: |f| f.lane_offset,
        floor: 0.01,
    },
    UnaryEntry {
        name: "obstacle",
        get: |w| w.obstacle,
        set: |w, v| w.obstacle = v,
        feature: |f| f.obstacle,
        floor: 0.1,
    },
    UnaryEntry {
        name: "boundary",
        get: |w| w.boundary,
        set: |w, v| w.boundary = v,
        feature: |f| f.boundary,
        floor: 0.1,
    },
    UnaryEntry {
        name: "out_of_lane",
        get: |w| w.out_of_lane,
        set: |w, v| w.out_of_lane = v,
        feature: |f| f.out_of_lane,
        floor: 0.1,
    },
    UnaryEntry {
        name: "consistency",
        get: |w| w.consistency,
        set: |w, v| w.consistency = v,
        feature: |f| f.consistency,
        floor: 0.01,
    },
];

/// A class's weights in the file: name, read, write.
pub type ClassEntry = (
    &'static str,
    fn(&Weights) -> &UnaryWeights,
    fn(&mut Weights) -> &mut UnaryWeights,
);

/// The weight sets: the ego, then one per agent class (index = the class
/// group of [`class_group`]).
pub const CLASSES: &[ClassEntry] = &[
    ("ego", |w| &w.ego, |w| &mut w.ego),
    ("vehicle", |w| &w.vehicle, |w| &mut w.vehicle),
    ("cyclist", |w| &w.cyclist, |w| &mut w.cyclist),
    ("pedestrian", |w| &w.pedestrian, |w| &mut w.pedestrian),
];

/// Index into [`CLASSES`] of node `n` with class code `class`.
pub fn class_group(n: usize, class: u8) -> usize {
    match (n, class) {
        (0, _) => 0,
        (_, rp_proto::class::CYCLIST) => 2,
        (_, rp_proto::class::PEDESTRIAN) => 3,
        _ => 1,
    }
}

/// One interaction weight: name, read, write (over a [`Weights`] whose
/// `gamma` / `w_s` are set, see [`materialise`]), the feature it
/// multiplies (`true` on ego edges) and its step-scale floor.
pub struct PairEntry {
    /// Name in the file's `interaction` section.
    pub name: &'static str,
    /// Reads the weight.
    pub get: fn(&Weights) -> f32,
    /// Writes the weight.
    pub set: fn(&mut Weights, f32),
    /// The feature it multiplies.
    pub feature: fn(&PairFeatures, bool) -> f32,
    /// Smallest step scale.
    pub floor: f32,
}

fn mean_or(ego: bool, own: f32, other: f32) -> f32 {
    if ego {
        own
    } else {
        0.5 * (own + other)
    }
}

/// Every learnable interaction weight. On actor–actor edges the
/// behind/ahead pairs enter with their mean ([`rp_planner::details::interaction`]).
pub const PAIR: &[PairEntry] = &[
    PairEntry {
        name: "gamma",
        get: |w| w.interaction.gamma.unwrap_or(0.0),
        set: |w, v| w.interaction.gamma = Some(v),
        feature: |f, _| f.collision,
        floor: 1.0,
    },
    PairEntry {
        name: "w_s",
        get: |w| w.interaction.w_s.unwrap_or(0.0),
        set: |w, v| w.interaction.w_s = Some(v),
        feature: |f, _| f.safety,
        floor: 0.01,
    },
    PairEntry {
        name: "collision_behind",
        get: |w| w.interaction.collision_behind,
        set: |w, v| w.interaction.collision_behind = v,
        feature: |f, e| mean_or(e, f.collision_behind, f.collision_ahead),
        floor: 1.0,
    },
    PairEntry {
        name: "collision_ahead",
        get: |w| w.interaction.collision_ahead,
        set: |w, v| w.interaction.collision_ahead = v,
        feature: |f, e| mean_or(e, f.collision_ahead, f.collision_behind),
        floor: 1.0,
    },
    PairEntry {
        name: "safety_behind",
        get: |w| w.interaction.safety_behind,
        set: |w, v| w.interaction.safety_behind = v,
        feature: |f, e| mean_or(e, f.safety_behind, f.safety_ahead),
        floor: 0.01,
    },
    PairEntry {
        name: "safety_ahead",
        get: |w| w.interaction.safety_ahead,
        set: |w, v| w.interaction.safety_ahead = v,
        feature: |f, e| mean_or(e, f.safety_ahead, f.safety_behind),
        floor: 0.01,
    },
    PairEntry {
        name: "conflict_time",
        get: |w| w.interaction.conflict_time,
        set: |w, v| w.interaction.conflict_time = v,
        feature: |f, _| f.conflict_time,
        floor: 1.0,
    },
    PairEntry {
        name: "closing_speed",
        get: |w| w.interaction.closing_speed,
        set: |w, v| w.interaction.closing_speed = v,
        feature: |f, _| f.closing_speed,
        floor: 0.1,
    },
];

/// A unary feature charged with an interaction weight: its name and the
/// feature (given the node's own class weights).
pub type SharedEntry = (&'static str, fn(&UnaryFeatures, &UnaryWeights) -> f32);

/// The unary features that share an interaction weight: the obstacle hit,
/// the boundary contact and the hard speed limit cost γ, the latter two
/// times their (fixed) weights, as in [`UnaryFeatures::energy`].
pub const UNARY_SHARED: &[SharedEntry] = &[("gamma", |f, w| {
    f.obstacle_hit + w.offroad * f.offroad + w.speed_hard * f.speed_hard
})];

/// Number of unary feature slots per sample ([`UNARY`] then [`UNARY_SHARED`]).
pub fn unary_slots() -> usize {
    UNARY.len() + UNARY_SHARED.len()
}

/// Length of θ.
pub fn num_params() -> usize {
    CLASSES.len() * UNARY.len() + PAIR.len()
}

/// Index in θ of unary weight `f` of class group `c`.
pub fn unary_index(c: usize, f: usize) -> usize {
    c * UNARY.len() + f
}

/// Index in θ of interaction weight `p`.
pub fn pair_index(p: usize) -> usize {
    CLASSES.len() * UNARY.len() + p
}

/// Index in θ of the interaction weight named `name`.
pub fn pair_index_of(name: &str) -> usize {
    pair_index(
        PAIR.iter()
            .position(|e| e.name == name)
            .expect("known weight"),
    )
}

/// The weights with `gamma` / `w_s` set from `params` where the file
/// leaves them to the configuration.
pub fn materialise(w: &Weights, params: &ModelParams) -> Weights {
    let mut w = *w;
    w.interaction.gamma.get_or_insert(params.model.gamma);
    w.interaction.w_s.get_or_insert(params.model.w_s);
    w
}

/// Names of θ's entries (`ego.accel`, …, `interaction.gamma`, …).
pub fn names() -> Vec<String> {
    let mut v = Vec::with_capacity(num_params());
    for (c, _, _) in CLASSES {
        for u in UNARY {
            v.push(format!("{c}.{}", u.name));
        }
    }
    for p in PAIR {
        v.push(format!("interaction.{}", p.name));
    }
    v
}

/// θ read from (materialised) weights.
pub fn read(w: &Weights) -> Vec<f64> {
    let mut v = Vec::with_capacity(num_params());
    for (_, get, _) in CLASSES {
        for u in UNARY {
            v.push((u.get)(get(w)) as f64);
        }
    }
    for p in PAIR {
        v.push((p.get)(w) as f64);
    }
    v
}

/// θ written into a copy of `base`.
pub fn write(base: &Weights, theta: &[f64]) -> Weights {
    let mut w = *base;
    for (c, (_, _, get_mut)) in CLASSES.iter().enumerate() {
        for (f, u) in UNARY.iter().enumerate() {
            (u.set)(get_mut(&mut w), theta[unary_index(c, f)] as f32);
        }
    }
    for (p, e) in PAIR.iter().enumerate() {
        (e.set)(&mut w, theta[pair_index(p)] as f32);
    }
    w
}

/// Step scale of each entry of θ: its magnitude, at least its floor.
pub fn scales(theta: &[f64]) -> Vec<f64> {
    let mut v = Vec::with_capacity(theta.len());
    for _ in CLASSES {
        for u in UNARY {
            v.push(u.floor as f64);
        }
    }
    for p in PAIR {
        v.push(p.floor as f64);
    }
    v.iter().zip(theta).map(|(f, t)| f.max(t.abs())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_write_round_trip() {
        let w = materialise(&Weights::handset(), &ModelParams::default());
        let t = read(&w);
        assert_eq!(t.len(), num_params());
        assert_eq!(names().len(), num_params());
        assert_eq!(write(&w, &t), w);
        assert_eq!(t[pair_index_of("gamma")], 100.0);
        let mut t2 = t.clone();
        t2[unary_index(1, 1)] = 0.5;
        assert_eq!(write(&w, &t2).vehicle.accel, 0.5);
    }
}
