//! The fuzz harness: raw snapshot bytes through the daemon's intake and the
//! engine, with the invariants every answer must keep. Shared by the
//! coverage-guided target (`fuzz/`, cargo-fuzz on nightly) and the stable
//! replay and random campaign (`tests/tests/fuzz_replay.rs`).
//!
//! The bytes are a `SceneSnapshot` (shorter input: the rest is zero; longer:
//! ignored). Times are rebased so an input stamped at [`FILE_STAMP_NS`]
//! (the example scenes) lands at the current clock: every stamp in the
//! input (header, deadline, pose stamps, the previous plan's) is shifted by
//! the same amount, so
//! the fuzzer controls all relative times.

use rp_planner::Engine;
use rp_proto::*;

/// Longest the engine may plan one input, ns (keeps executions fast; the
/// daemon's own budget cap does the same).
pub const FUZZ_BUDGET_NS: u64 = 1_000_000;

/// Largest K an input is planned with: larger in-range values are lowered
/// to this (out-of-range ones still reach validation), so one execution
/// costs well under a millisecond; the code paths are the same for any K.
pub const FUZZ_MAX_SAMPLES: u16 = 8;

/// Largest horizon an input is planned with (as [`FUZZ_MAX_SAMPLES`]).
pub const FUZZ_MAX_HORIZON: u16 = 8;

/// What one input came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Refused by validation or the clock check.
    Rejected,
    /// Its deadline had passed at intake.
    Expired,
    /// Answered `echo`.
    Echo,
    /// Planned; the stage reached.
    Planned(u8),
}

/// Reusable state of the harness (the engine and the buffers).
pub struct Harness {
    engine: Engine,
    raw: Box<SceneSnapshot>,
    copy: Box<SceneSnapshot>,
    out: Box<PlanResponse>,
}

impl Default for Harness {
    fn default() -> Self {
        Self::new()
    }
}

/// Views a wire value as bytes (plain data, no implicit padding).
fn bytes_mut<T: Copy>(v: &mut T) -> &mut [u8] {
    // SAFETY: T is a plain-number wire type; any byte pattern is valid.
    unsafe { std::slice::from_raw_parts_mut(v as *mut T as *mut u8, std::mem::size_of::<T>()) }
}

/// The bytes of a snapshot (for writing seeds).
pub fn snapshot_bytes(s: &SceneSnapshot) -> Vec<u8> {
    // SAFETY: as in `bytes_mut`, read only.
    unsafe {
        std::slice::from_raw_parts(
            s as *const SceneSnapshot as *const u8,
            std::mem::size_of::<SceneSnapshot>(),
        )
    }
    .to_vec()
}

/// A seed input from a scene: stamped at [`FILE_STAMP_NS`], deadline 50 ms later.
pub fn seed_from_scene(scene: &Scene) -> Option<Vec<u8>> {
    let s = scene
        .to_snapshot(FILE_STAMP_NS, FILE_STAMP_NS + 50_000_000)
        .ok()?;
    Some(snapshot_bytes(&s))
}

impl Harness {
    /// A harness with the daemon's default engine (margin 0).
    pub fn new() -> Harness {
        let mut cfg = rp_planner::EngineConfig {
            margin_ns: 0,
            ..Default::default()
        };
        cfg.params.model.num_samples = cfg.params.model.num_samples.min(FUZZ_MAX_SAMPLES);
        cfg.params.model.horizon = cfg.params.model.horizon.min(FUZZ_MAX_HORIZON);
        cfg.params.objective.k_cond = cfg
            .params
            .objective
            .k_cond
            .min(cfg.params.model.num_samples);
        Harness {
            engine: Engine::new(cfg).expect("default engine"),
            raw: SceneSnapshot::new_boxed(),
            copy: SceneSnapshot::new_boxed(),
            out: PlanResponse::new_boxed(),
        }
    }

    /// Runs one input; panics when an invariant breaks (that is the bug
    /// the fuzzer reports).
    pub fn run(&mut self, data: &[u8]) -> Outcome {
        let raw = bytes_mut(&mut *self.raw);
        let n = data.len().min(raw.len());
        raw[..n].copy_from_slice(&data[..n]);
        raw[n..].fill(0);
        let now = monotonic_ns();
        let shift = now.wrapping_sub(FILE_STAMP_NS);
        {
            let s = &mut *self.raw;
            s.header.stamp_ns = s.header.stamp_ns.wrapping_add(shift);
            s.header.deadline_ns = s.header.deadline_ns.wrapping_add(shift);
            for p in s.ego.history.iter_mut() {
                p.stamp_ns = p.stamp_ns.wrapping_add(shift);
            }
            for a in s.actors.iter_mut() {
                for p in a.history.iter_mut() {
                    p.stamp_ns = p.stamp_ns.wrapping_add(shift);
                }
            }
            s.prev_plan.stamp_ns = s.prev_plan.stamp_ns.wrapping_add(shift);
            let p = &mut s.params;
            if (FUZZ_MAX_SAMPLES + 1..=MAX_SAMPLES as u16).contains(&p.num_samples) {
                p.num_samples = FUZZ_MAX_SAMPLES;
            }
            if (FUZZ_MAX_HORIZON + 1..=MAX_WAYPOINTS as u16).contains(&p.horizon) {
                p.horizon = FUZZ_MAX_HORIZON;
            }
        }
        // Intake: the one validating copy must agree with `validate`.
        let verdict = copy_validated(&self.raw, &mut self.copy);
        assert_eq!(
            verdict.map_err(|r| (r.reason, r.field, r.index)),
            validate(&self.raw).map_err(|r| (r.reason, r.field, r.index)),
            "copy_validated and validate disagree"
        );
        if verdict.is_ok() {
            assert_eq!(
                validate(&self.copy),
                Ok(()),
                "the validated copy is itself invalid"
            );
        }
        // The answer buffer keeps the previous answer, as a reused chunk.
        self.out.clear_counted_entries();
        let h = self.copy.header;
        let outcome = match verdict.and_then(|_| check_stamp_near(h.stamp_ns, now)) {
            Err(r) => {
                assert_ne!(r.reason, 0);
                assert!(reason::name(r.reason) != "unknown", "{r:?}");
                self.out.reset_for(&h);
                Outcome::Rejected
            }
            Ok(()) if h.flags & flags::ECHO != 0 => {
                self.out.reset_for(&h);
                Outcome::Echo
            }
            Ok(()) if h.deadline_ns <= now => {
                self.out.reset_for(&h);
                Outcome::Expired
            }
            Ok(()) => {
                self.copy.header.deadline_ns = h.deadline_ns.min(now + FUZZ_BUDGET_NS);
                self.engine.plan_validated(&self.copy, &mut self.out);
                self.check_answer();
                match self.out.status {
                    status::OK => Outcome::Planned(self.out.stage),
                    status::EXPIRED => Outcome::Expired,
                    s => panic!("a validated request answered {}", status::name(s)),
                }
            }
        };
        assert!(
            self.out.beyond_counts_is_zero(),
            "stale data past the counts"
        );
        outcome
    }

    fn check_answer(&self) {
        let r = &*self.out;
        if r.status != status::OK {
            return;
        }
        assert!(r.stage <= 2);
        assert!(r.num_waypoints as usize <= MAX_WAYPOINTS);
        assert!(r.num_waypoints > 0, "a plan without waypoints");
        // One prediction per actor, except in the hard-stop answer sent
        // when not even stage 0 fits the deadline (stage 0, none).
        let fallback = r.stage == 0 && r.num_predictions == 0;
        assert!(
            fallback || r.num_predictions == self.copy.header.num_actors,
            "one prediction per actor: {} for {}",
            r.num_predictions,
            self.copy.header.num_actors
        );
        for w in r.waypoints() {
            for v in [w.t, w.x, w.y, w.heading, w.speed, w.accel, w.curvature] {
                assert!(v.is_finite(), "non-finite waypoint {w:?}");
            }
        }
        for p in r.predictions() {
            assert!(p.num_trajectories as usize <= TOP_PREDICTIONS);
            assert!(p.num_steps <= r.num_waypoints);
            for k in 0..p.num_trajectories as usize {
                let pr = p.probability[k];
                assert!((0.0..=1.0 + 1e-4).contains(&pr), "probability {pr}");
                for q in &p.trajectories[k][..p.num_steps as usize] {
                    assert!(q.x.is_finite() && q.y.is_finite(), "non-finite prediction");
                }
            }
        }
        let c = r.cost;
        assert!(
            [c.unary, c.goal, c.interaction, c.actor, c.total]
                .iter()
                .all(|v| !v.is_nan()),
            "NaN cost {c:?}"
        );
    }
}
