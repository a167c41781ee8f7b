//! The shared-memory wire types: `#[repr(C)]`, fixed capacity, no pointers.
//!
//! The layout is a public contract (pinned by `tests/layout.rs` and mirrored
//! by the Python package). Changing any field bumps [`WIRE_VERSION`] and the
//! `type_name`s.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Magic word of a [`SceneSnapshot`] ("RPSS" little endian).
pub const SCENE_MAGIC: u32 = u32::from_le_bytes(*b"RPSS");
/// Magic word of a [`PlanResponse`] ("RPPL" little endian).
pub const PLAN_MAGIC: u32 = u32::from_le_bytes(*b"RPPL");
/// Version of the wire layout; both sides must agree.
pub const WIRE_VERSION: u32 = 3;

/// iceoryx2 type name of [`SceneSnapshot`] (carries the version).
pub const SCENE_TYPE_NAME: &str = "rp::SceneSnapshot::v3";
/// iceoryx2 type name of [`PlanResponse`] (carries the version).
pub const PLAN_TYPE_NAME: &str = "rp::PlanResponse::v3";

/// Most actors (besides the ego) in one snapshot.
pub const MAX_ACTORS: usize = 64;
/// Most history poses per agent (oldest first, last = current pose).
pub const MAX_HISTORY: usize = 10;
/// Most future steps of a plan or prediction (horizon T cap).
pub const MAX_WAYPOINTS: usize = 50;
/// Most lanes per snapshot (a signalised four-arm junction with two
/// approach lanes per arm and a connector per movement needs about 40 in
/// an 80 m window).
pub const MAX_LANES: usize = 48;
/// Most points per lane centreline polyline (a 20 m ring at 2 m spacing
/// is 63 points; longer lanes are split into successors).
pub const MAX_LANE_POINTS: usize = 64;
/// Most successors (and most predecessors) of one lane.
pub const MAX_LANE_LINKS: usize = 4;
/// Most drivable-area boundaries (road edges, kerbs, lane ends, islands;
/// a single-lane roundabout cut to an 80 m disc has about 40 pieces).
pub const MAX_BOUNDARIES: usize = 64;
/// Most points per boundary polyline or polygon.
pub const MAX_BOUNDARY_POINTS: usize = 64;
/// Most lanes in the ego's route.
pub const MAX_ROUTE_LANES: usize = 16;
/// Most points of a goal lane polyline.
pub const MAX_GOAL_POINTS: usize = 64;
/// Most static obstacles (boxes) per snapshot.
pub const MAX_OBSTACLES: usize = 16;
/// Most candidate trajectories per agent (K cap).
pub const MAX_SAMPLES: usize = 128;
/// Predicted trajectories reported per actor.
pub const TOP_PREDICTIONS: usize = 3;
/// Most lanes a lane yields to ([`Lane::yield_to`]).
pub const MAX_YIELD_LINKS: usize = 4;
/// Most predicted modes (the stack's own forecasts) per snapshot, over all
/// actors ([`SceneSnapshot::modes`]).
pub const MAX_PREDICTED_MODES: usize = 128;
/// Most predicted modes of one actor.
pub const MAX_MODES_PER_ACTOR: usize = 6;
/// Slots of [`PlanResponse::stage_ns`].
pub const NUM_TIMING_SLOTS: usize = 12;

/// Request flag bits ([`SceneHeader::flags`]).
pub mod flags {
    /// Answer immediately without planning (measures the pure IPC round trip).
    pub const ECHO: u32 = 1 << 0;
    /// Every defined flag bit; others are rejected.
    pub const ALL: u32 = ECHO;
}

/// Override-mask bits ([`PlanParams::override_mask`]): with a bit set the
/// field is used even when it is 0; with it clear a 0 field means "daemon
/// default" and a non-zero field is still used.
pub mod overrides {
    /// [`super::PlanParams::mode`].
    pub const MODE: u32 = 1 << 0;
    /// [`super::PlanParams::k_cond`].
    pub const K_COND: u32 = 1 << 1;
    /// [`super::PlanParams::lambda_b`].
    pub const LAMBDA_B: u32 = 1 << 2;
    /// [`super::PlanParams::lambda_c`].
    pub const LAMBDA_C: u32 = 1 << 3;
    /// [`super::PlanParams::num_samples`].
    pub const NUM_SAMPLES: u32 = 1 << 4;
    /// [`super::PlanParams::horizon`].
    pub const HORIZON: u32 = 1 << 5;
    /// [`super::PlanParams::seed`].
    pub const SEED: u32 = 1 << 6;
    /// Reserved: bit 7 set the removed `lambda_d` (the weight of an
    /// actor–actor term in the objective, which the objective leaves out as
    /// the paper does); a request that sets it is rejected `unsupported`.
    pub const RESERVED_LAMBDA_D: u32 = 1 << 7;
    /// [`super::PlanParams::w_goal`].
    pub const W_GOAL: u32 = 1 << 8;
    /// [`super::PlanParams::prune_mass`].
    pub const PRUNE_MASS: u32 = 1 << 9;
    /// [`super::PlanParams::lbp_stop`].
    pub const LBP_STOP: u32 = 1 << 10;
    /// Every defined bit; others (and the reserved bit 7) are rejected.
    pub const ALL: u32 = ((1 << 11) - 1) & !RESERVED_LAMBDA_D;
}

/// Objective mode codes ([`PlanParams::mode`]).
pub mod mode {
    /// The paper's reactive objective (conditional predictions).
    pub const REACTIVE: u8 = 0;
    /// Baseline: predictions from the marginals, independent of the plan.
    pub const NONREACTIVE: u8 = 1;
    /// Conditioning on the k nearest ego samples.
    pub const INTERPOLATED: u8 = 2;
    /// Reserved: exact-conditional refinement (stage 3).
    pub const EXACT: u8 = 3;
    /// The rule-based planner alone (stage 0: IDM proposals along the
    /// lane path scored against constant-velocity forecasts).
    pub const RULE: u8 = 4;

    /// Text name of a mode code, `None` for unknown codes.
    pub fn name(code: u8) -> Option<&'static str> {
        match code {
            REACTIVE => Some("reactive"),
            NONREACTIVE => Some("nonreactive"),
            INTERPOLATED => Some("interpolated"),
            EXACT => Some("exact"),
            RULE => Some("rule"),
            _ => None,
        }
    }

    /// Mode code of a text name.
    pub fn from_name(name: &str) -> Option<u8> {
        match name {
            "reactive" => Some(REACTIVE),
            "nonreactive" => Some(NONREACTIVE),
            "interpolated" => Some(INTERPOLATED),
            "exact" => Some(EXACT),
            "rule" => Some(RULE),
            _ => None,
        }
    }
}

/// LBP stop rule codes ([`PlanParams::lbp_stop`]).
pub mod lbp_stop {
    /// Sweep until the residual is below the tolerance (or the cap): the
    /// exact fixed point.
    pub const CONVERGED: u8 = 0;
    /// Approximate: also stop once the chosen plan is the same and the cost
    /// gaps of the best candidates moved by less than a settle tolerance
    /// between two checks of the objective.
    pub const SETTLED: u8 = 1;

    /// Text name of a stop rule.
    pub fn name(code: u8) -> Option<&'static str> {
        match code {
            CONVERGED => Some("converged"),
            SETTLED => Some("settled"),
            _ => None,
        }
    }

    /// Stop rule code of a text name.
    pub fn from_name(name: &str) -> Option<u8> {
        match name {
            "converged" => Some(CONVERGED),
            "settled" => Some(SETTLED),
            _ => None,
        }
    }
}

/// Agent class codes ([`AgentState::class`]).
pub mod class {
    /// A car, van or truck.
    pub const VEHICLE: u8 = 0;
    /// A cyclist.
    pub const CYCLIST: u8 = 1;
    /// A pedestrian.
    pub const PEDESTRIAN: u8 = 2;
    /// Number of classes.
    pub const COUNT: usize = 3;

    /// Text name of a class code.
    pub fn name(code: u8) -> Option<&'static str> {
        match code {
            VEHICLE => Some("vehicle"),
            CYCLIST => Some("cyclist"),
            PEDESTRIAN => Some("pedestrian"),
            _ => None,
        }
    }
}

/// Goal kind codes ([`Goal::kind`]).
pub mod goal_kind {
    /// No goal: the goal energy is 0.
    pub const NONE: u8 = 0;
    /// `points[0]` is a target position (distance of the final waypoint).
    pub const POINT: u8 = 1;
    /// `points[..num_points]` is a lane centreline (mean waypoint distance).
    pub const LANE: u8 = 2;
    /// Follow the snapshot's [`super::Route`]: progress is measured along
    /// the route's joined centrelines, the offset from them is charged.
    pub const ROUTE: u8 = 3;
}

/// Boundary kind codes ([`Boundary::kind`]). Every kind is a line the
/// ego's box must not touch; the kind is informative (dumps, rendering).
pub mod boundary_kind {
    /// Edge of the paved road.
    pub const ROAD_EDGE: u8 = 0;
    /// A kerb (raised edge, e.g. of a median or a refuge).
    pub const KERB: u8 = 1;
    /// The end of a lane that may not be driven past (a dropped lane).
    pub const LANE_END: u8 = 2;
    /// The outline of a traffic island (usually `closed`).
    pub const ISLAND: u8 = 3;
    /// Number of kinds.
    pub const COUNT: u8 = 4;

    /// Text name of a boundary kind.
    pub fn name(code: u8) -> Option<&'static str> {
        match code {
            ROAD_EDGE => Some("road_edge"),
            KERB => Some("kerb"),
            LANE_END => Some("lane_end"),
            ISLAND => Some("island"),
            _ => None,
        }
    }

    /// Kind code of a text name.
    pub fn from_name(name: &str) -> Option<u8> {
        (0..COUNT).find(|&c| self::name(c) == Some(name))
    }
}

/// What a lane's stop line is ([`Lane::stop_kind`]): where a lane must
/// stop or give way, at arc length [`Lane::stop_s`] along its centreline.
pub mod stop_kind {
    /// No line on this lane.
    pub const NONE: u8 = 0;
    /// A stop line (stop sign): stop, then proceed when the lanes it
    /// yields to are clear.
    pub const STOP: u8 = 1;
    /// A give-way line: proceed without stopping only when the lanes it
    /// yields to are clear.
    pub const YIELD: u8 = 2;
    /// A traffic light's stop line; its state is [`Lane::signal`].
    pub const SIGNAL: u8 = 3;
    /// Number of kinds.
    pub const COUNT: u8 = 4;

    /// Text name of a stop-line kind.
    pub fn name(code: u8) -> Option<&'static str> {
        match code {
            NONE => Some("none"),
            STOP => Some("stop"),
            YIELD => Some("yield"),
            SIGNAL => Some("signal"),
            _ => None,
        }
    }

    /// Kind code of a text name.
    pub fn from_name(name: &str) -> Option<u8> {
        (0..COUNT).find(|&c| self::name(c) == Some(name))
    }
}

/// Traffic-light states ([`Lane::signal`]).
pub mod signal {
    /// No traffic light (the lane's stop line is not a signal's).
    pub const NONE: u8 = 0;
    /// A traffic light whose state is not known (occluded, flashing,
    /// out of order): treated as a stop line.
    pub const UNKNOWN: u8 = 1;
    /// Red: do not pass the stop line.
    pub const RED: u8 = 2;
    /// Amber: stop unless the line cannot be reached at a comfortable
    /// deceleration.
    pub const AMBER: u8 = 3;
    /// Green: proceed, still giving way where the lane yields.
    pub const GREEN: u8 = 4;
    /// Number of codes.
    pub const COUNT: u8 = 5;

    /// Text name of a signal state.
    pub fn name(code: u8) -> Option<&'static str> {
        match code {
            NONE => Some("none"),
            UNKNOWN => Some("unknown"),
            RED => Some("red"),
            AMBER => Some("amber"),
            GREEN => Some("green"),
            _ => None,
        }
    }

    /// State code of a text name.
    pub fn from_name(name: &str) -> Option<u8> {
        (0..COUNT).find(|&c| self::name(c) == Some(name))
    }
}

/// The validator's verdict on an answer ([`PlanResponse::validator`]).
pub mod validator {
    /// Not checked (no plan in the response: echo, rejected, expired).
    pub const NOT_RUN: u8 = 0;
    /// The planner's choice kept every safety rule and was sent.
    pub const PASSED: u8 = 1;
    /// The planner's choice broke a rule ([`PlanResponse::validator_rule`])
    /// and was replaced by the best rule-planner proposal that keeps them.
    pub const REPLACED: u8 = 2;
    /// No proposal kept every rule: the proposal with the latest first
    /// violation was sent ([`PlanResponse::violations`] says which rules it
    /// breaks).
    pub const NO_SAFE_PLAN: u8 = 3;

    /// Text name of a verdict.
    pub fn name(code: u8) -> &'static str {
        match code {
            NOT_RUN => "not_run",
            PASSED => "passed",
            REPLACED => "replaced",
            NO_SAFE_PLAN => "no_safe_plan",
            _ => "unknown",
        }
    }
}

/// The safety rules every answer is checked against; bit `1 << code` in
/// [`PlanResponse::violations`], code in [`PlanResponse::validator_rule`].
pub mod safety_rule {
    /// No rule broken.
    pub const NONE: u8 = 0;
    /// The ego's box overlaps an actor's constant-velocity or
    /// lane-following forecast, or a static obstacle.
    pub const COLLISION: u8 = 1;
    /// Closer to the vehicle ahead in its path than the distance it needs
    /// to stop if that vehicle brakes hard.
    pub const FOLLOWING_DISTANCE: u8 = 2;
    /// Closer than the standstill gap to a vehicle ahead while slow.
    pub const STANDSTILL_GAP: u8 = 3;
    /// Enters a conflict zone that a vehicle with right of way reaches
    /// within its gap.
    pub const RIGHT_OF_WAY: u8 = 4;
    /// Passes a red (or amber, where it could stop) signal's stop line, or
    /// a stop line without stopping.
    pub const STOP_LINE: u8 = 5;
    /// Leaves the route.
    pub const ROUTE: u8 = 6;
    /// Above the lateral-acceleration limit.
    pub const LATERAL_ACCEL: u8 = 7;
    /// The box touches a drivable-area boundary.
    pub const BOUNDARY: u8 = 8;
    /// Above the speed limit (and not slowing down).
    pub const SPEED_LIMIT: u8 = 9;
    /// Stops inside a junction's conflict zone.
    pub const STOPS_IN_JUNCTION: u8 = 10;
    /// Number of codes.
    pub const COUNT: u8 = 11;

    /// Text name of a rule.
    pub fn name(code: u8) -> &'static str {
        match code {
            NONE => "none",
            COLLISION => "collision",
            FOLLOWING_DISTANCE => "following_distance",
            STANDSTILL_GAP => "standstill_gap",
            RIGHT_OF_WAY => "right_of_way",
            STOP_LINE => "stop_line",
            ROUTE => "route",
            LATERAL_ACCEL => "lateral_accel",
            BOUNDARY => "boundary",
            SPEED_LIMIT => "speed_limit",
            STOPS_IN_JUNCTION => "stops_in_junction",
            _ => "unknown",
        }
    }
}

/// Why a plan is degraded ([`PlanResponse::degrade_reason`]).
pub mod degrade_reason {
    /// Not degraded (stage 2, LBP not cut by the deadline).
    pub const NONE: u8 = 0;
    /// Stage 1 was skipped: its estimate did not fit before the deadline.
    pub const STAGE1_SKIPPED: u8 = 1;
    /// Stage 2 was skipped: its estimate did not fit before the deadline.
    pub const STAGE2_SKIPPED: u8 = 2;
    /// LBP was stopped by the deadline.
    pub const LBP_DEADLINE: u8 = 3;

    /// Text name of a degrade reason.
    pub fn name(code: u8) -> &'static str {
        match code {
            NONE => "none",
            STAGE1_SKIPPED => "stage1_skipped_for_time",
            STAGE2_SKIPPED => "stage2_skipped_for_time",
            LBP_DEADLINE => "lbp_cut_by_deadline",
            _ => "unknown",
        }
    }
}

/// Response status codes ([`PlanResponse::status`]).
pub mod status {
    /// A plan is in the response.
    pub const OK: u8 = 0;
    /// The request was invalid; see `reject_reason` / `reject_field`.
    pub const REJECTED: u8 = 1;
    /// The deadline had passed before planning could start.
    pub const EXPIRED: u8 = 2;
    /// Echo request answered without planning.
    pub const ECHO: u8 = 3;
    /// The daemon could not plan (overload, shutdown); nothing was computed.
    pub const UNAVAILABLE: u8 = 4;

    /// Text name of a status code.
    pub fn name(code: u8) -> &'static str {
        match code {
            OK => "ok",
            REJECTED => "rejected",
            EXPIRED => "expired",
            ECHO => "echo",
            UNAVAILABLE => "unavailable",
            _ => "unknown",
        }
    }
}

/// LBP stop reasons ([`PlanResponse::stop_reason`]).
pub mod stop_reason {
    /// LBP did not run (stage < 2, or no edges to pass messages on).
    pub const NOT_RUN: u8 = 0;
    /// Residual fell below the tolerance.
    pub const CONVERGED: u8 = 1;
    /// The iteration cap was reached.
    pub const CAP: u8 = 2;
    /// The next iteration would have passed the deadline.
    pub const DEADLINE: u8 = 3;
    /// Tree-structured graph solved exactly by a two-pass schedule.
    pub const EXACT_TREE: u8 = 4;
    /// Approximate stop ([`super::lbp_stop::SETTLED`]): the chosen plan and
    /// the cost gaps of the best candidates stopped moving before the
    /// residual reached the tolerance.
    pub const SETTLED: u8 = 5;

    /// Text name of a stop reason.
    pub fn name(code: u8) -> &'static str {
        match code {
            NOT_RUN => "not_run",
            CONVERGED => "converged",
            CAP => "cap",
            DEADLINE => "deadline",
            EXACT_TREE => "exact_tree",
            SETTLED => "settled",
            _ => "unknown",
        }
    }
}

/// Slot indices of [`PlanResponse::stage_ns`] (nanoseconds spent).
pub mod timing {
    /// Copy out of shared memory and validation (filled by the daemon).
    pub const VALIDATE: usize = 0;
    /// Stage 0: fallback candidates against extrapolations.
    pub const STAGE0: usize = 1;
    /// Trajectory sampling of every agent.
    pub const SAMPLE: usize = 2;
    /// Actor-specific (unary) energies.
    pub const UNARY: usize = 3;
    /// Ego–actor interaction energies.
    pub const EGO_EDGES: usize = 4;
    /// Actor–actor interaction energies.
    pub const ACTOR_EDGES: usize = 5;
    /// Loopy belief propagation.
    pub const LBP: usize = 6;
    /// Conditional marginals and objective evaluation.
    pub const OBJECTIVE: usize = 7;
    /// Writing plan and predictions into the response.
    pub const OUTPUT: usize = 8;
    /// Whole engine call.
    pub const TOTAL: usize = 9;
    /// Time the request waited in the daemon queue.
    pub const QUEUE: usize = 10;
    /// Slot names, index = slot.
    pub const NAMES: [&str; super::NUM_TIMING_SLOTS] = [
        "validate",
        "stage0",
        "sample",
        "unary",
        "ego_edges",
        "actor_edges",
        "lbp",
        "objective",
        "output",
        "total",
        "queue",
        "reserved",
    ];
}

/// One observed pose of an agent (box centre).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("rp::Pose::v1")]
pub struct Pose {
    /// CLOCK_MONOTONIC time of the observation, ns.
    pub stamp_ns: u64,
    /// Position x, m.
    pub x: f32,
    /// Position y, m.
    pub y: f32,
    /// Heading, rad CCW from +x.
    pub heading: f32,
    /// Speed along the heading, m/s (≥ 0).
    pub speed: f32,
}

/// The ego or another agent: box and recent history.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::AgentState::v1")]
pub struct AgentState {
    /// Caller's track id (echoed in predictions).
    pub id: u32,
    /// Agent class code ([`class`]).
    pub class: u8,
    /// Valid entries of `history` (1..=MAX_HISTORY).
    pub history_len: u8,
    /// Explicit padding (write 0).
    pub _pad: [u8; 2],
    /// Box length (along heading), m.
    pub length: f32,
    /// Box width, m.
    pub width: f32,
    /// Poses oldest → newest; the last is the current pose at the stamp.
    pub history: [Pose; MAX_HISTORY],
}

/// A 2-D point, m.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("rp::Point2::v1")]
pub struct Point2 {
    /// x, m.
    pub x: f32,
    /// y, m.
    pub y: f32,
}

/// A lane: centreline in driving order (the order is the direction of
/// travel), speed limit, width, its links in the lane graph, the lanes it
/// yields to, and its stop line with the traffic light's state.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::Lane::v3")]
pub struct Lane {
    /// Valid entries of `points` (2..=MAX_LANE_POINTS).
    pub num_points: u16,
    /// Valid entries of `successors` (0..=MAX_LANE_LINKS).
    pub num_successors: u8,
    /// Valid entries of `predecessors` (0..=MAX_LANE_LINKS).
    pub num_predecessors: u8,
    /// Speed limit, m/s (> 0).
    pub speed_limit: f32,
    /// Lane width, m (> 0).
    pub width: f32,
    /// Indices (into the snapshot's lanes) of the lanes this one leads to.
    pub successors: [u8; MAX_LANE_LINKS],
    /// Indices of the lanes that lead into this one.
    pub predecessors: [u8; MAX_LANE_LINKS],
    /// Indices of the lanes that have right of way over this one where
    /// they cross or merge (Lanelet2's right-of-way element: this lane is
    /// a yield lanelet of theirs; a roundabout's entries yield to the ring).
    pub yield_to: [u8; MAX_YIELD_LINKS],
    /// Valid entries of `yield_to` (0..=MAX_YIELD_LINKS).
    pub num_yield_to: u8,
    /// Stop-line kind code ([`stop_kind`]).
    pub stop_kind: u8,
    /// Traffic-light state code ([`signal`]); `NONE` unless `stop_kind` is
    /// `SIGNAL`.
    pub signal: u8,
    /// Explicit padding (write 0).
    pub _pad: u8,
    /// Arc length of the stop line along the centreline from its first
    /// point, m (ignored when `stop_kind` is `NONE`).
    pub stop_s: f32,
    /// How long before the snapshot's stamp the signal state was
    /// observed, s (in [0, 10]; 0 when `signal` is `NONE`).
    pub signal_age_s: f32,
    /// Centreline points in driving order.
    pub points: [Point2; MAX_LANE_POINTS],
}

/// One of the stack's own predicted trajectories (a mode) of an actor:
/// positions on a time grid starting one step after the snapshot's stamp,
/// with the mode's probability and optionally a per-point position
/// standard deviation.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::PredictedMode::v1")]
pub struct PredictedMode {
    /// Index of the actor (into [`SceneSnapshot::actors`]).
    pub actor: u16,
    /// Valid entries of `points` (1..=MAX_WAYPOINTS).
    pub num_points: u16,
    /// Probability of the mode, in [0, 1]; an actor's modes sum to ≤ 1.
    pub probability: f32,
    /// Time between points, s (point k at `stamp + (k + 1)·dt`), (0, 1].
    pub dt: f32,
    /// 1: `std` holds a standard deviation per point; 0: none given.
    pub has_std: u8,
    /// Explicit padding (write 0).
    pub _pad: [u8; 3],
    /// Box-centre positions.
    pub points: [Point2; MAX_WAYPOINTS],
    /// Position standard deviation per point, m (≥ 0; read when `has_std`).
    pub std: [f32; MAX_WAYPOINTS],
}

/// A drivable-area boundary: a polyline (or, `closed`, a polygon) that no
/// box may touch: road edges, kerbs, the end of a dropped lane, islands.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::Boundary::v2")]
pub struct Boundary {
    /// Kind code ([`boundary_kind`]).
    pub kind: u8,
    /// 1: the last point joins the first (a polygon, ≥ 3 points); 0: open.
    pub closed: u8,
    /// Valid entries of `points` (2..=MAX_BOUNDARY_POINTS).
    pub num_points: u16,
    /// The points.
    pub points: [Point2; MAX_BOUNDARY_POINTS],
}

/// The ego's intended lane sequence: indices into the snapshot's lanes, in
/// driving order. Consecutive lanes are joined end to start (normally a
/// lane and one of its successors, or a lane change to a neighbour).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("rp::Route::v2")]
pub struct Route {
    /// Valid entries of `lanes` (0 = no route).
    pub num_lanes: u8,
    /// Explicit padding.
    pub _pad: [u8; 3],
    /// Lane indices.
    pub lanes: [u8; MAX_ROUTE_LANES],
}

/// A static obstacle box.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("rp::Obstacle::v1")]
pub struct Obstacle {
    /// Centre x, m.
    pub x: f32,
    /// Centre y, m.
    pub y: f32,
    /// Heading of the length axis, rad.
    pub heading: f32,
    /// Length, m.
    pub length: f32,
    /// Width, m.
    pub width: f32,
}

/// The ego's goal: none, a point, a lane polyline, or the route.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::Goal::v2")]
pub struct Goal {
    /// Kind code ([`goal_kind`]).
    pub kind: u8,
    /// Explicit padding.
    pub _pad: u8,
    /// Valid entries of `points` (1 for a point, 2.. for a lane).
    pub num_points: u16,
    /// The point (index 0) or the polyline.
    pub points: [Point2; MAX_GOAL_POINTS],
}

/// Per-request model parameters; 0 (with its override bit clear) means the
/// daemon default.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("rp::PlanParams::v1")]
pub struct PlanParams {
    /// Bits of [`overrides`] forcing a field to be used even when 0.
    pub override_mask: u32,
    /// Objective mode code ([`mode`]).
    pub mode: u8,
    /// LBP stop rule code ([`lbp_stop`]); was padding (0 = daemon default).
    pub lbp_stop: u8,
    /// Conditioning-set size k of the interpolated objective (1..=K).
    pub k_cond: u16,
    /// Samples per agent K (1..=MAX_SAMPLES; ≥ 3).
    pub num_samples: u16,
    /// Horizon T in steps (1..=MAX_WAYPOINTS).
    pub horizon: u16,
    /// Weight λ_b of the ego–actor interaction term.
    pub lambda_b: f32,
    /// Weight λ_c of the actors' own energies.
    pub lambda_c: f32,
    /// Reserved, must be 0: the slot of the removed `lambda_d` (the weight
    /// of an actor–actor term in the objective, which the objective leaves
    /// out as the paper does), kept so the layout stays v1 (docs/wire.md).
    /// A non-zero value is rejected `unsupported`.
    pub _reserved_lambda_d: f32,
    /// Weight of the goal energy.
    pub w_goal: f32,
    /// Approximate mode: per actor, the unary mass outside the kept samples
    /// (`[0, 0.5)`; 0 = exact). Was padding (0 = daemon default).
    pub prune_mass: f32,
    /// Sampler seed.
    pub seed: u64,
}

/// One waypoint of a plan (also used for the optional previous plan).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("rp::Waypoint::v1")]
pub struct Waypoint {
    /// Seconds since the snapshot stamp.
    pub t: f32,
    /// x, m.
    pub x: f32,
    /// y, m.
    pub y: f32,
    /// Heading, rad.
    pub heading: f32,
    /// Speed, m/s.
    pub speed: f32,
    /// Longitudinal acceleration, m/s².
    pub accel: f32,
    /// Curvature, 1/m.
    pub curvature: f32,
}

/// The previous plan the stack is following (optional): the planner
/// charges a deviation from it over the overlapping horizon.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::PreviousPlan::v2")]
pub struct PreviousPlan {
    /// CLOCK_MONOTONIC stamp of the snapshot the plan was made for, ns
    /// (≤ the request's stamp, at most 10 s before it).
    pub stamp_ns: u64,
    /// Valid entries of `waypoints` (0 = none).
    pub num_waypoints: u16,
    /// Explicit padding.
    pub _pad: [u8; 6],
    /// Waypoints; `t` relative to the plan's own stamp.
    pub waypoints: [Waypoint; MAX_WAYPOINTS],
}

/// Header of a request.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("rp::SceneHeader::v3")]
pub struct SceneHeader {
    /// Must be [`SCENE_MAGIC`].
    pub magic: u32,
    /// Must be [`WIRE_VERSION`].
    pub version: u32,
    /// Caller's sequence number, echoed.
    pub seq: u64,
    /// Caller's id, echoed.
    pub client_id: u64,
    /// CLOCK_MONOTONIC time the snapshot describes, ns.
    pub stamp_ns: u64,
    /// Absolute CLOCK_MONOTONIC deadline for the answer, ns (> stamp).
    pub deadline_ns: u64,
    /// Bits of [`flags`].
    pub flags: u32,
    /// Valid entries of [`SceneSnapshot::actors`].
    pub num_actors: u16,
    /// Valid entries of [`SceneSnapshot::lanes`].
    pub num_lanes: u8,
    /// Valid entries of [`SceneSnapshot::obstacles`].
    pub num_obstacles: u8,
    /// Valid entries of [`SceneSnapshot::boundaries`].
    pub num_boundaries: u8,
    /// Explicit padding.
    pub _pad: u8,
    /// Valid entries of [`SceneSnapshot::modes`].
    pub num_modes: u16,
    /// Explicit padding.
    pub _pad2: [u8; 4],
    /// The client's episode (or sequence) id: snapshots of one stream of
    /// consecutive scenes share it, and track ids are only comparable
    /// within one episode. 0: not given.
    pub episode: u64,
    /// The time the snapshot describes on the client's own clock (for a
    /// simulator, simulation time), ns; 0: the same as `stamp_ns`. Carried
    /// into recordings; deadlines and ages use `stamp_ns`.
    pub scene_time_ns: u64,
}

/// A request: everything the planner needs for one cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::SceneSnapshot::v3")]
pub struct SceneSnapshot {
    /// Header.
    pub header: SceneHeader,
    /// Parameter overrides.
    pub params: PlanParams,
    /// The ego vehicle.
    pub ego: AgentState,
    /// Other agents; `header.num_actors` valid.
    pub actors: [AgentState; MAX_ACTORS],
    /// The ego's goal.
    pub goal: Goal,
    /// Lanes; `header.num_lanes` valid.
    pub lanes: [Lane; MAX_LANES],
    /// Static obstacles; `header.num_obstacles` valid.
    pub obstacles: [Obstacle; MAX_OBSTACLES],
    /// Drivable-area boundaries; `header.num_boundaries` valid.
    pub boundaries: [Boundary; MAX_BOUNDARIES],
    /// The ego's route (lane indices).
    pub route: Route,
    /// Optional previous plan.
    pub prev_plan: PreviousPlan,
    /// The stack's predicted modes of its actors; `header.num_modes` valid.
    pub modes: [PredictedMode; MAX_PREDICTED_MODES],
}

/// The chosen plan's cost terms.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("rp::CostBreakdown::v1")]
pub struct CostBreakdown {
    /// U_0: the ego's own energy.
    pub unary: f32,
    /// w_goal · G.
    pub goal: f32,
    /// λ_b term (expected ego–actor interaction).
    pub interaction: f32,
    /// λ_c term (expected actor energies).
    pub actor: f32,
    /// Reserved, always 0: the slot of the removed actor–actor term of the
    /// objective (left out as in the paper), kept so the layout stays v1
    /// (docs/wire.md). Not in the JSON form.
    #[serde(skip)]
    pub _reserved_actor_actor: f32,
    /// Sum of the above.
    pub total: f32,
}

/// One actor's most likely trajectories under the chosen plan.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::ActorPrediction::v2")]
pub struct ActorPrediction {
    /// Track id of the actor.
    pub id: u32,
    /// Valid trajectories (≤ TOP_PREDICTIONS).
    pub num_trajectories: u8,
    /// Bit i set: trajectory i is one of the stack's predicted modes
    /// ([`PredictedMode`]), not one of the planner's own samples.
    pub from_stack: u8,
    /// Valid steps per trajectory (= plan waypoints).
    pub num_steps: u16,
    /// Sample index of each trajectory.
    pub sample_index: [u16; TOP_PREDICTIONS],
    /// Explicit padding.
    pub _pad2: u16,
    /// Probability of each trajectory.
    pub probability: [f32; TOP_PREDICTIONS],
    /// Box-centre positions at `stamp + k·dt`, k = 1..=num_steps.
    pub trajectories: [[Point2; MAX_WAYPOINTS]; TOP_PREDICTIONS],
}

/// A response: the plan, how it was obtained, and predictions.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rp::PlanResponse::v3")]
pub struct PlanResponse {
    /// [`PLAN_MAGIC`].
    pub magic: u32,
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Echo of the request's seq.
    pub seq: u64,
    /// Echo of the request's client id.
    pub client_id: u64,
    /// Status code ([`status`]).
    pub status: u8,
    /// Highest stage that completed (0, 1, 2).
    pub stage: u8,
    /// LBP stop reason ([`stop_reason`]).
    pub stop_reason: u8,
    /// Effective objective mode code.
    pub mode: u8,
    /// Reject reason code (`crate::reason`), 0 if not rejected.
    pub reject_reason: u16,
    /// Field code of the offending field (`crate::field`).
    pub reject_field: u16,
    /// Element index of the offending field (actor, pose, point...).
    pub reject_index: u16,
    /// Chosen ego sample index.
    pub chosen_index: u16,
    /// Valid entries of `waypoints`.
    pub num_waypoints: u16,
    /// Valid entries of `predictions`.
    pub num_predictions: u16,
    /// LBP iterations run.
    pub lbp_iterations: u32,
    /// Last LBP residual (max change of a normalised message).
    pub lbp_residual: f32,
    /// Interaction edges kept after culling.
    pub edges_kept: u32,
    /// Interaction edges considered (all pairs).
    pub edges_total: u32,
    /// Kept edges touching the ego.
    pub ego_edges: u32,
    /// Effective K.
    pub num_samples: u16,
    /// Effective k of the interpolated objective.
    pub k_cond: u16,
    /// Why the plan is degraded ([`degrade_reason`]); 0 when it is not.
    pub degrade_reason: u8,
    /// The validator's verdict ([`validator`]).
    pub validator: u8,
    /// With `REPLACED` or `NO_SAFE_PLAN`: the first rule ([`safety_rule`])
    /// the planner's own choice broke.
    pub validator_rule: u8,
    /// Explicit padding.
    pub _pad: u8,
    /// Rules the sent plan breaks, bit `1 << code` of [`safety_rule`]
    /// (0 unless `validator` is `NO_SAFE_PLAN`).
    pub violations: u32,
    /// With a skipped stage: the estimate of its time that did not fit, ns.
    pub skipped_estimate_ns: u64,
    /// Echo of the request's stamp, ns.
    pub stamp_ns: u64,
    /// When the daemon received the request, ns (monotonic).
    pub recv_ns: u64,
    /// When the request left the queue, ns.
    pub dequeue_ns: u64,
    /// When the response was sent, ns.
    pub send_ns: u64,
    /// Time per stage, ns; slots in [`timing`].
    pub stage_ns: [u64; NUM_TIMING_SLOTS],
    /// Cost terms of the chosen plan.
    pub cost: CostBreakdown,
    /// The plan at `stamp + k·dt`, k = 1..=num_waypoints.
    pub waypoints: [Waypoint; MAX_WAYPOINTS],
    /// Per actor (in request order), its predicted reaction.
    pub predictions: [ActorPrediction; MAX_ACTORS],
}

/// Types whose all-zero bit pattern is a valid value (plain numbers and
/// arrays of them), so [`boxed_zeroed`] may allocate them zero-filled.
///
/// # Safety
///
/// Implement only for types for which every byte being zero is a valid
/// value: no references, `NonZero*`, `bool`-like enums without a zero
/// variant, or other niches.
pub unsafe trait Zeroable: Sized {}

macro_rules! zeroed_impl {
    ($($t:ty),*) => {$(
        // SAFETY: the type is repr(C) made only of integers, floats and
        // arrays of them; the all-zero bit pattern is a valid value.
        unsafe impl Zeroable for $t {}

        impl $t {
            /// All-zero value (every field is plain data, so this is valid).
            pub fn zeroed() -> Self {
                // SAFETY: the type is repr(C) made only of integers, floats and
                // arrays of them; the all-zero bit pattern is a valid value.
                unsafe { core::mem::zeroed() }
            }
        }
    )*};
}
zeroed_impl!(
    AgentState,
    Lane,
    PredictedMode,
    Boundary,
    Goal,
    PreviousPlan,
    SceneSnapshot,
    ActorPrediction,
    PlanResponse
);

// SAFETY: `()` has no bytes.
unsafe impl Zeroable for () {}

impl SceneSnapshot {
    /// A zeroed snapshot with magic and version set, allocated on the heap
    /// (it is too large to move around on small stacks carelessly).
    pub fn new_boxed() -> Box<Self> {
        let mut b = boxed_zeroed::<Self>();
        b.header.magic = SCENE_MAGIC;
        b.header.version = WIRE_VERSION;
        b
    }

    /// Actors in use (count clamped to capacity).
    pub fn actors(&self) -> &[AgentState] {
        &self.actors[..(self.header.num_actors as usize).min(MAX_ACTORS)]
    }

    /// Lanes in use (count clamped to capacity).
    pub fn lanes(&self) -> &[Lane] {
        &self.lanes[..(self.header.num_lanes as usize).min(MAX_LANES)]
    }

    /// Predicted modes in use (count clamped to capacity).
    pub fn modes(&self) -> &[PredictedMode] {
        &self.modes[..(self.header.num_modes as usize).min(MAX_PREDICTED_MODES)]
    }

    /// Boundaries in use (count clamped to capacity).
    pub fn boundaries(&self) -> &[Boundary] {
        &self.boundaries[..(self.header.num_boundaries as usize).min(MAX_BOUNDARIES)]
    }

    /// Route lane indices in use (count clamped to capacity).
    pub fn route_lanes(&self) -> &[u8] {
        &self.route.lanes[..(self.route.num_lanes as usize).min(MAX_ROUTE_LANES)]
    }
}

impl PlanResponse {
    /// A zeroed response on the heap.
    pub fn new_boxed() -> Box<Self> {
        boxed_zeroed::<Self>()
    }

    /// Resets the response to an empty answer to `req`: header echoed,
    /// everything else zero. Touches only the header part, so it is cheap.
    pub fn reset_for(&mut self, header: &SceneHeader) {
        self.magic = PLAN_MAGIC;
        self.version = WIRE_VERSION;
        self.seq = header.seq;
        self.client_id = header.client_id;
        self.stamp_ns = header.stamp_ns;
        self.status = status::OK;
        self.stage = 0;
        self.stop_reason = stop_reason::NOT_RUN;
        self.mode = 0;
        self.reject_reason = 0;
        self.reject_field = 0;
        self.reject_index = 0;
        self.chosen_index = 0;
        self.num_waypoints = 0;
        self.num_predictions = 0;
        self.lbp_iterations = 0;
        self.lbp_residual = 0.0;
        self.edges_kept = 0;
        self.edges_total = 0;
        self.ego_edges = 0;
        self.num_samples = 0;
        self.k_cond = 0;
        self.degrade_reason = degrade_reason::NONE;
        self.validator = validator::NOT_RUN;
        self.validator_rule = safety_rule::NONE;
        self._pad = 0;
        self.violations = 0;
        self.skipped_estimate_ns = 0;
        self.recv_ns = 0;
        self.dequeue_ns = 0;
        self.send_ns = 0;
        self.stage_ns = [0; NUM_TIMING_SLOTS];
        self.cost = CostBreakdown::default();
    }

    /// Waypoints in use.
    pub fn waypoints(&self) -> &[Waypoint] {
        &self.waypoints[..(self.num_waypoints as usize).min(MAX_WAYPOINTS)]
    }

    /// Predictions in use.
    pub fn predictions(&self) -> &[ActorPrediction] {
        &self.predictions[..(self.num_predictions as usize).min(MAX_ACTORS)]
    }
}

/// Allocates a zeroed `T` directly on the heap (no large stack temporary).
/// Zero-sized types allocate nothing (a dangling, aligned pointer, as
/// `Box::new` does for them).
pub fn boxed_zeroed<T: Zeroable>() -> Box<T> {
    let layout = std::alloc::Layout::new::<T>();
    if layout.size() == 0 {
        // SAFETY: for a zero-sized T, a non-null aligned dangling pointer
        // is a valid Box (Box never deallocates zero-sized values), and the
        // value has no bytes, so it is the all-zero value `Zeroable`
        // promises is valid.
        return unsafe { Box::from_raw(std::ptr::NonNull::<T>::dangling().as_ptr()) };
    }
    // SAFETY: layout has a non-zero size, as alloc_zeroed requires. T is
    // Zeroable, so all-zero memory is a valid T; the pointer comes from the
    // global allocator with T's layout, as Box::from_raw requires.
    unsafe {
        let p = std::alloc::alloc_zeroed(layout) as *mut T;
        if p.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        Box::from_raw(p)
    }
}

/// iceoryx2 type name of [`DaemonStatus`].
pub const STATUS_TYPE_NAME: &str = "rp::DaemonStatus::v5";

/// Kinds of a rejected weights reload ([`DaemonStatus::weights_error_kind`]).
pub mod weights_error {
    /// No reload was rejected.
    pub const NONE: u8 = 0;
    /// The file cannot be read (missing, a directory, no permission).
    pub const UNREADABLE: u8 = 1;
    /// Not a weights file this build reads: bad JSON, an unknown or
    /// missing field, a value of the wrong type, another version.
    pub const UNPARSABLE: u8 = 2;
    /// A value out of its range: a weight negative or not finite, or the
    /// model parameters with the file's γ / w_s / λ_c fail their check.
    pub const INVALID: u8 = 3;

    /// Text name of a kind.
    pub fn name(code: u8) -> &'static str {
        match code {
            NONE => "none",
            UNREADABLE => "unreadable",
            UNPARSABLE => "unparsable",
            INVALID => "invalid",
            _ => "unknown",
        }
    }
}

/// Bytes of a [`StatusText`].
pub const STATUS_TEXT_LEN: usize = 128;

/// A short UTF-8 text in a fixed buffer, NUL-padded, for the status topic
/// (JSON: a string). Longer texts are cut at a character boundary.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rp::StatusText::v1")]
pub struct StatusText {
    /// The text's bytes, then zeros.
    pub bytes: [u8; STATUS_TEXT_LEN],
}

impl Default for StatusText {
    fn default() -> Self {
        StatusText {
            bytes: [0; STATUS_TEXT_LEN],
        }
    }
}

impl StatusText {
    /// `text`, cut to [`STATUS_TEXT_LEN`] bytes at a character boundary.
    pub fn new(text: &str) -> StatusText {
        let mut end = text.len().min(STATUS_TEXT_LEN);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut t = StatusText::default();
        t.bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        t
    }

    /// The text (up to the first NUL; invalid UTF-8 from a foreign writer
    /// is cut at its first bad byte).
    pub fn as_str(&self) -> &str {
        let n = self
            .bytes
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(STATUS_TEXT_LEN);
        match std::str::from_utf8(&self.bytes[..n]) {
            Ok(s) => s,
            Err(e) => std::str::from_utf8(&self.bytes[..e.valid_up_to()]).unwrap_or(""),
        }
    }

    /// True when the text is empty.
    pub fn is_empty(&self) -> bool {
        self.bytes[0] == 0
    }
}

impl std::fmt::Debug for StatusText {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(self.as_str(), f)
    }
}

impl serde::Serialize for StatusText {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// One sample of the daemon's status topic (`names::status`). Counters are
/// totals since start; latency fields describe the requests answered in the
/// last window (receive → send, ns).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize)]
#[type_name("rp::DaemonStatus::v5")]
pub struct DaemonStatus {
    /// Process id of the daemon.
    pub pid: u32,
    /// 1 when the daemon busy-polls.
    pub spin: u8,
    /// 1 when the daemon answers everything as echo.
    pub echo: u8,
    /// 1 once a shutdown was requested.
    pub shutting_down: u8,
    /// Explicit padding.
    pub _pad: u8,
    /// Daemon start, ns (monotonic).
    pub started_ns: u64,
    /// When this sample was taken, ns (monotonic).
    pub now_ns: u64,
    /// Requests received.
    pub received: u64,
    /// Answered with a plan (`ok`).
    pub served: u64,
    /// Answered `echo`.
    pub echoed: u64,
    /// Answered `rejected`.
    pub rejected: u64,
    /// Answered `expired`.
    pub expired: u64,
    /// Answered `unavailable` (queue full or shutdown).
    pub unavailable: u64,
    /// Plans that were degraded (stage < 2 or LBP cut by the deadline).
    pub degraded: u64,
    /// Requests dropped because their client disconnected first.
    pub dropped: u64,
    /// Responses that could not be loaned or sent.
    pub send_failures: u64,
    /// Requests queued now.
    pub queue_len: u32,
    /// Most requests queued at once.
    pub queue_peak: u32,
    /// Length of the last window, ns.
    pub window_ns: u64,
    /// Requests answered in the last window.
    pub window_count: u64,
    /// Median receive → send latency of the window, ns.
    pub p50_ns: u64,
    /// 90th percentile, ns.
    pub p90_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// Maximum, ns.
    pub max_ns: u64,
    /// Engine estimate of stage 1, ns per (node · K · T), as the next
    /// request's stage decision would use it.
    pub est_stage1_unit_ns: f64,
    /// Engine estimate of actor–actor energies, ns per pair per K².
    pub est_pair_unit_ns: f64,
    /// Engine estimate of objective + output, ns.
    pub est_finish_ns: f64,
    /// Requests whose stage 1 was skipped because its estimate did not fit.
    pub stage1_skips: u64,
    /// Requests whose stage 2 was skipped because its estimate did not fit.
    pub stage2_skips: u64,
    /// Answers whose planned choice the validator replaced.
    pub validator_replacements: u64,
    /// Answers for which no proposal kept every safety rule.
    pub validator_no_safe_plan: u64,
    /// Online calibration: clients (snapshot streams) with a state.
    pub online_streams: u32,
    /// Online calibration: actor tracks followed over all streams.
    pub online_tracks: u32,
    /// Online calibration: tracks with at least 0.5 s of telling
    /// observations (ones where responding to the ego and ignoring it
    /// predicted different positions).
    pub online_calibrated: u32,
    /// Online calibration: mean estimated responsiveness of the calibrated
    /// tracks, in (0, 1) (NaN: none).
    pub online_mean_responds: f32,
    /// Online calibration: predictions checked against what the actor did.
    pub online_updates: u64,
    /// Online calibration: stream resets (new episode, time jump).
    pub online_resets: u64,
    /// Weights reload: SIGHUPs taken in, also those that found no weights
    /// file to reload (built-in weights).
    pub weights_signals: u64,
    /// Weights reload: reloads applied (the file read, parsed and checked
    /// as at start-up, the engine rebuilt with it).
    pub weights_reloads: u64,
    /// Weights reload: reloads rejected (the weights in use were kept).
    pub weights_rejects: u64,
    /// Fingerprint of the weights in use: FNV-1a (64 bit) of their
    /// canonical JSON (the same values give the same fingerprint however
    /// the file is formatted).
    pub weights_fingerprint: u64,
    /// When the weights in use were loaded (start-up or the last applied
    /// reload), ns (monotonic).
    pub weights_loaded_ns: u64,
    /// 1 when the daemon serves a weights file (`weights_file`), 0 for the
    /// built-in weights.
    pub weights_from_file: u8,
    /// Kind of the last rejected reload ([`weights_error`]; 0: none yet).
    pub weights_error_kind: u8,
    /// Explicit padding.
    #[serde(skip)]
    pub _pad_weights: [u8; 6],
    /// The last rejected reload's problem (the file is `weights_file`; cut
    /// to fit; empty: none yet). Kept after a later reload applies.
    pub weights_error: StatusText,
}

impl PlanResponse {
    /// Zeroes the waypoints and predictions the counts in this response
    /// cover, and the counts themselves. A responder reusing a buffer that
    /// held another request's answer calls this before writing, so nothing
    /// of that answer survives past the new counts: if every answer writes
    /// only inside its own counts (the engine and `reset_for` do), every
    /// byte beyond the counts is zero. Costs the previous answer's size
    /// (counts clamped to capacity), not the buffer's.
    pub fn clear_counted_entries(&mut self) {
        let nw = (self.num_waypoints as usize).min(MAX_WAYPOINTS);
        let np = (self.num_predictions as usize).min(MAX_ACTORS);
        for w in &mut self.waypoints[..nw] {
            *w = Waypoint::default();
        }
        for p in &mut self.predictions[..np] {
            *p = ActorPrediction::zeroed();
        }
        self.num_waypoints = 0;
        self.num_predictions = 0;
    }

    /// True when every waypoint and prediction beyond the counts is all
    /// zero bytes (what [`PlanResponse::clear_counted_entries`] guarantees).
    pub fn beyond_counts_is_zero(&self) -> bool {
        fn zero<T>(s: &[T]) -> bool {
            // SAFETY: a slice of plain-data wire values (no padding bytes:
            // every wire type spells its padding out as fields) viewed as
            // bytes, for reading only.
            let b = unsafe {
                core::slice::from_raw_parts(s.as_ptr() as *const u8, core::mem::size_of_val(s))
            };
            // OR of every byte: branch-free, so it vectorises (and costs
            // fuzzers no coverage callback per byte).
            b.iter().fold(0u8, |a, &x| a | x) == 0
        }
        let nw = (self.num_waypoints as usize).min(MAX_WAYPOINTS);
        let np = (self.num_predictions as usize).min(MAX_ACTORS);
        zero(&self.waypoints[nw..]) && zero(&self.predictions[np..])
    }
}

#[cfg(test)]
mod boxed_zeroed_tests {
    use super::*;

    /// A zero-sized plain type.
    #[derive(Debug, PartialEq)]
    struct Empty;
    // SAFETY: no bytes, so the all-zero value is the value.
    unsafe impl Zeroable for Empty {}

    /// A zero-sized type with a large alignment.
    #[repr(align(4096))]
    struct AlignedEmpty;
    // SAFETY: as above.
    unsafe impl Zeroable for AlignedEmpty {}

    /// A small plain type.
    #[repr(C)]
    struct Small {
        a: u64,
        b: [f32; 3],
    }
    // SAFETY: integers and floats only.
    unsafe impl Zeroable for Small {}

    #[test]
    fn zero_sized_types_allocate_nothing_and_drop() {
        let b = boxed_zeroed::<Empty>();
        assert_eq!(*b, Empty);
        let many: Vec<Box<Empty>> = (0..1000).map(|_| boxed_zeroed()).collect();
        drop(many);
        let a = boxed_zeroed::<AlignedEmpty>();
        assert_eq!((&*a as *const AlignedEmpty as usize) % 4096, 0);
        drop(a);
        assert_eq!(std::mem::size_of_val(&*boxed_zeroed::<()>()), 0);
    }

    #[test]
    fn sized_types_come_zeroed() {
        let s = boxed_zeroed::<Small>();
        assert_eq!((s.a, s.b), (0, [0.0; 3]));
        let r = boxed_zeroed::<PlanResponse>();
        // SAFETY: PlanResponse is plain data; reading it as bytes is valid.
        let bytes = unsafe {
            std::slice::from_raw_parts(
                &*r as *const PlanResponse as *const u8,
                std::mem::size_of::<PlanResponse>(),
            )
        };
        assert!(bytes.iter().all(|&b| b == 0));
    }
}

#[cfg(test)]
mod status_text_tests {
    use super::*;

    #[test]
    fn short_text_round_trips_and_long_text_is_cut_at_a_character() {
        let t = StatusText::new("weights.json: missing");
        assert_eq!(t.as_str(), "weights.json: missing");
        assert!(!t.is_empty() && StatusText::default().is_empty());
        assert_eq!(
            serde_json::to_string(&t).unwrap(),
            "\"weights.json: missing\""
        );
        // 127 ASCII bytes then a 2-byte character: it does not fit whole.
        let long = format!("{}é and more", "x".repeat(STATUS_TEXT_LEN - 1));
        let t = StatusText::new(&long);
        assert_eq!(t.as_str(), "x".repeat(STATUS_TEXT_LEN - 1));
        // Bytes a foreign writer left invalid are cut, not trusted.
        let mut t = StatusText::new("ok");
        t.bytes[2] = 0xff;
        t.bytes[3] = b'!';
        assert_eq!(t.as_str(), "ok");
    }
}
