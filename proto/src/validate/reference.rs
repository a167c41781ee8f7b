//! The validator as it was before the fast path (commit 142759c), kept
//! verbatim as the oracle: the property test in `super::tests` and the
//! `validate` bench compare [`validate`] here with [`super::validate`].
//! Do not optimise or "fix" this copy; it defines the expected answers.

use super::{
    field, reason, Rejection, MAX_ABS_HEADING, MAX_AGENT_LENGTH_M, MAX_AGENT_WIDTH_M, MAX_COORD_M,
    MAX_OBSTACLE_EXTENT_M, MAX_SPEED_MPS, MAX_WEIGHT, MIN_SAMPLES,
};
use crate::wire::*;

type Check = Result<(), Rejection>;

fn finite_in(v: f32, lo: f32, hi: f32, field: u16, index: usize, detail: &'static str) -> Check {
    if !v.is_finite() {
        return Err(Rejection::new(reason::NON_FINITE, field, index, detail));
    }
    if v < lo || v > hi {
        return Err(Rejection::new(reason::OUT_OF_RANGE, field, index, detail));
    }
    Ok(())
}

fn size_ok(v: f32, hi: f32, field: u16, index: usize, detail: &'static str) -> Check {
    finite_in(v, 0.0, hi, field, index, detail)?;
    if v <= 0.0 {
        return Err(Rejection::new(reason::OUT_OF_RANGE, field, index, detail));
    }
    Ok(())
}

fn point_ok(p: &Point2, field: u16, index: usize) -> Check {
    const D: &str = "coordinates must be finite with |x|,|y| <= 10 km";
    finite_in(p.x, -MAX_COORD_M, MAX_COORD_M, field, index, D)?;
    finite_in(p.y, -MAX_COORD_M, MAX_COORD_M, field, index, D)
}

/// Field codes of one agent (the ego's or an actor's).
struct AgentFields {
    class: u16,
    history_len: u16,
    length: u16,
    width: u16,
    stamp: u16,
    x: u16,
    y: u16,
    heading: u16,
    speed: u16,
    /// Index of the agent in its array (0 for the ego).
    agent: usize,
    /// Multiplier that turns (agent, pose) into a pose-field index.
    pose_stride: usize,
}

const EGO_FIELDS: AgentFields = AgentFields {
    class: field::EGO_CLASS,
    history_len: field::EGO_HISTORY_LEN,
    length: field::EGO_LENGTH,
    width: field::EGO_WIDTH,
    stamp: field::EGO_POSE_STAMP,
    x: field::EGO_POSE_X,
    y: field::EGO_POSE_Y,
    heading: field::EGO_POSE_HEADING,
    speed: field::EGO_POSE_SPEED,
    agent: 0,
    pose_stride: 0,
};

fn actor_fields(i: usize) -> AgentFields {
    AgentFields {
        class: field::ACTOR_CLASS,
        history_len: field::ACTOR_HISTORY_LEN,
        length: field::ACTOR_LENGTH,
        width: field::ACTOR_WIDTH,
        stamp: field::ACTOR_POSE_STAMP,
        x: field::ACTOR_POSE_X,
        y: field::ACTOR_POSE_Y,
        heading: field::ACTOR_POSE_HEADING,
        speed: field::ACTOR_POSE_SPEED,
        agent: i,
        pose_stride: MAX_HISTORY,
    }
}

fn agent_ok(a: &AgentState, stamp_ns: u64, f: &AgentFields) -> Check {
    if class::name(a.class).is_none() {
        return Err(Rejection::new(
            reason::UNKNOWN_CODE,
            f.class,
            f.agent,
            "class must be 0 (vehicle), 1 (cyclist) or 2 (pedestrian)",
        ));
    }
    let n = a.history_len as usize;
    if n == 0 {
        return Err(Rejection::new(
            reason::TOO_FEW,
            f.history_len,
            f.agent,
            "history must hold at least the current pose",
        ));
    }
    if n > MAX_HISTORY {
        return Err(Rejection::new(
            reason::OVER_CAPACITY,
            f.history_len,
            f.agent,
            "history_len must be <= 10",
        ));
    }
    size_ok(
        a.length,
        MAX_AGENT_LENGTH_M,
        f.length,
        f.agent,
        "length must be in (0, 30] m",
    )?;
    size_ok(
        a.width,
        MAX_AGENT_WIDTH_M,
        f.width,
        f.agent,
        "width must be in (0, 10] m",
    )?;
    let mut prev: Option<u64> = None;
    for (j, p) in a.history[..n].iter().enumerate() {
        let idx = f.agent * f.pose_stride + j;
        const C: &str = "coordinates must be finite with |x|,|y| <= 10 km";
        finite_in(p.x, -MAX_COORD_M, MAX_COORD_M, f.x, idx, C)?;
        finite_in(p.y, -MAX_COORD_M, MAX_COORD_M, f.y, idx, C)?;
        finite_in(
            p.heading,
            -MAX_ABS_HEADING,
            MAX_ABS_HEADING,
            f.heading,
            idx,
            "heading must be finite radians with |heading| <= 100",
        )?;
        finite_in(
            p.speed,
            0.0,
            MAX_SPEED_MPS,
            f.speed,
            idx,
            "speed must be in [0, 100] m/s",
        )?;
        if prev.is_some_and(|q| p.stamp_ns <= q) {
            return Err(Rejection::new(
                reason::NON_MONOTONIC,
                f.stamp,
                idx,
                "history stamps must strictly increase",
            ));
        }
        if p.stamp_ns > stamp_ns {
            return Err(Rejection::new(
                reason::NON_MONOTONIC,
                f.stamp,
                idx,
                "history stamps must not be after the snapshot stamp",
            ));
        }
        prev = Some(p.stamp_ns);
    }
    Ok(())
}

fn weight_ok(v: f32, field: u16) -> Check {
    finite_in(v, 0.0, MAX_WEIGHT, field, 0, "weights must be in [0, 1e4]")
}

/// Checks the header (magic, version, deadline, flags, counts).
pub fn validate_header(h: &SceneHeader) -> Check {
    if h.magic != SCENE_MAGIC {
        return Err(Rejection::new(
            reason::BAD_MAGIC,
            field::HEADER_MAGIC,
            0,
            "magic must be \"RPSS\"",
        ));
    }
    if h.version != WIRE_VERSION {
        return Err(Rejection::new(
            reason::BAD_VERSION,
            field::HEADER_VERSION,
            0,
            "wire version must be 1",
        ));
    }
    if h.deadline_ns <= h.stamp_ns {
        return Err(Rejection::new(
            reason::DEADLINE_BEFORE_STAMP,
            field::HEADER_DEADLINE,
            0,
            "deadline_ns must be after stamp_ns",
        ));
    }
    if h.flags & !flags::ALL != 0 {
        return Err(Rejection::new(
            reason::UNKNOWN_CODE,
            field::HEADER_FLAGS,
            0,
            "unknown flag bits set",
        ));
    }
    if h.num_actors as usize > MAX_ACTORS {
        return Err(Rejection::new(
            reason::OVER_CAPACITY,
            field::HEADER_NUM_ACTORS,
            h.num_actors as usize,
            "num_actors must be <= 64",
        ));
    }
    if h.num_lanes as usize > MAX_LANES {
        return Err(Rejection::new(
            reason::OVER_CAPACITY,
            field::HEADER_NUM_LANES,
            h.num_lanes as usize,
            "num_lanes must be <= 8",
        ));
    }
    if h.num_obstacles as usize > MAX_OBSTACLES {
        return Err(Rejection::new(
            reason::OVER_CAPACITY,
            field::HEADER_NUM_OBSTACLES,
            h.num_obstacles as usize,
            "num_obstacles must be <= 16",
        ));
    }
    Ok(())
}

/// Checks the parameter overrides.
pub fn validate_params(p: &PlanParams) -> Check {
    if p.override_mask & !overrides::ALL != 0 {
        return Err(Rejection::new(
            reason::UNKNOWN_CODE,
            field::PARAMS_OVERRIDE_MASK,
            0,
            "unknown override bits set",
        ));
    }
    match p.mode {
        mode::REACTIVE | mode::NONREACTIVE | mode::INTERPOLATED => {}
        mode::EXACT => {
            return Err(Rejection::new(
                reason::UNSUPPORTED,
                field::PARAMS_MODE,
                0,
                "mode 3 (exact) is reserved and not implemented yet",
            ))
        }
        _ => {
            return Err(Rejection::new(
                reason::UNKNOWN_CODE,
                field::PARAMS_MODE,
                0,
                "mode must be 0 (reactive), 1 (nonreactive) or 2 (interpolated)",
            ))
        }
    }
    let k = p.num_samples as usize;
    let k_set = p.override_mask & overrides::NUM_SAMPLES != 0;
    if (k != 0 || k_set) && !(MIN_SAMPLES..=MAX_SAMPLES).contains(&k) {
        return Err(Rejection::new(
            reason::OUT_OF_RANGE,
            field::PARAMS_NUM_SAMPLES,
            0,
            "num_samples must be in [3, 128] (0 = default)",
        ));
    }
    let t = p.horizon as usize;
    let t_set = p.override_mask & overrides::HORIZON != 0;
    if (t != 0 || t_set) && !(1..=MAX_WAYPOINTS).contains(&t) {
        return Err(Rejection::new(
            reason::OUT_OF_RANGE,
            field::PARAMS_HORIZON,
            0,
            "horizon must be in [1, 50] steps (0 = default)",
        ));
    }
    let kc = p.k_cond as usize;
    let kc_set = p.override_mask & overrides::K_COND != 0;
    if (kc != 0 || kc_set) && !(1..=MAX_SAMPLES).contains(&kc) {
        return Err(Rejection::new(
            reason::OUT_OF_RANGE,
            field::PARAMS_K_COND,
            0,
            "k_cond must be in [1, K] (0 = default)",
        ));
    }
    if k != 0 && kc > k {
        return Err(Rejection::new(
            reason::OUT_OF_RANGE,
            field::PARAMS_K_COND,
            0,
            "k_cond must not exceed num_samples",
        ));
    }
    weight_ok(p.lambda_b, field::PARAMS_LAMBDA_B)?;
    weight_ok(p.lambda_c, field::PARAMS_LAMBDA_C)?;
    weight_ok(p.lambda_d, field::PARAMS_LAMBDA_D)?;
    weight_ok(p.w_goal, field::PARAMS_W_GOAL)?;
    Ok(())
}

/// Validates a whole snapshot. Reads every field at most once per check and
/// never panics, whatever the bytes.
pub fn validate(s: &SceneSnapshot) -> Check {
    let h = &s.header;
    validate_header(h)?;
    validate_params(&s.params)?;
    agent_ok(&s.ego, h.stamp_ns, &EGO_FIELDS)?;
    for (i, a) in s.actors[..h.num_actors as usize].iter().enumerate() {
        agent_ok(a, h.stamp_ns, &actor_fields(i))?;
    }
    let g = &s.goal;
    let gn = g.num_points as usize;
    match g.kind {
        goal_kind::NONE => {}
        goal_kind::POINT | goal_kind::LANE => {
            let min = if g.kind == goal_kind::POINT { 1 } else { 2 };
            if gn > MAX_GOAL_POINTS {
                return Err(Rejection::new(
                    reason::OVER_CAPACITY,
                    field::GOAL_NUM_POINTS,
                    gn,
                    "goal num_points must be <= 32",
                ));
            }
            if gn < min {
                return Err(Rejection::new(
                    reason::TOO_FEW,
                    field::GOAL_NUM_POINTS,
                    gn,
                    "a point goal needs 1 point, a lane goal at least 2",
                ));
            }
            for (j, p) in g.points[..gn].iter().enumerate() {
                point_ok(p, field::GOAL_POINT, j)?;
            }
        }
        _ => {
            return Err(Rejection::new(
                reason::UNKNOWN_CODE,
                field::GOAL_KIND,
                0,
                "goal kind must be 0 (none), 1 (point) or 2 (lane)",
            ))
        }
    }
    for (i, l) in s.lanes[..h.num_lanes as usize].iter().enumerate() {
        let n = l.num_points as usize;
        if n > MAX_LANE_POINTS {
            return Err(Rejection::new(
                reason::OVER_CAPACITY,
                field::LANE_NUM_POINTS,
                i,
                "lane num_points must be <= 32",
            ));
        }
        if n < 2 {
            return Err(Rejection::new(
                reason::TOO_FEW,
                field::LANE_NUM_POINTS,
                i,
                "a lane needs at least 2 points",
            ));
        }
        finite_in(
            l.speed_limit,
            0.0,
            MAX_SPEED_MPS,
            field::LANE_SPEED_LIMIT,
            i,
            "speed_limit must be in (0, 100] m/s",
        )?;
        if l.speed_limit <= 0.0 {
            return Err(Rejection::new(
                reason::OUT_OF_RANGE,
                field::LANE_SPEED_LIMIT,
                i,
                "speed_limit must be in (0, 100] m/s",
            ));
        }
        for (j, p) in l.points[..n].iter().enumerate() {
            point_ok(p, field::LANE_POINT, i * MAX_LANE_POINTS + j)?;
        }
    }
    for (i, o) in s.obstacles[..h.num_obstacles as usize].iter().enumerate() {
        point_ok(&Point2 { x: o.x, y: o.y }, field::OBSTACLE_POSE, i)?;
        finite_in(
            o.heading,
            -MAX_ABS_HEADING,
            MAX_ABS_HEADING,
            field::OBSTACLE_POSE,
            i,
            "heading must be finite radians with |heading| <= 100",
        )?;
        const D: &str = "obstacle length and width must be in (0, 200] m";
        size_ok(o.length, MAX_OBSTACLE_EXTENT_M, field::OBSTACLE_SIZE, i, D)?;
        size_ok(o.width, MAX_OBSTACLE_EXTENT_M, field::OBSTACLE_SIZE, i, D)?;
    }
    let pn = s.prev_plan.num_waypoints as usize;
    if pn > MAX_WAYPOINTS {
        return Err(Rejection::new(
            reason::OVER_CAPACITY,
            field::PREV_PLAN_NUM_WAYPOINTS,
            pn,
            "prev_plan num_waypoints must be <= 50",
        ));
    }
    for (j, w) in s.prev_plan.waypoints[..pn].iter().enumerate() {
        const D: &str = "waypoint values must be finite and in range";
        let f = field::PREV_PLAN_WAYPOINT;
        finite_in(w.t, -60.0, 60.0, f, j, D)?;
        finite_in(w.x, -MAX_COORD_M, MAX_COORD_M, f, j, D)?;
        finite_in(w.y, -MAX_COORD_M, MAX_COORD_M, f, j, D)?;
        finite_in(w.heading, -MAX_ABS_HEADING, MAX_ABS_HEADING, f, j, D)?;
        finite_in(w.speed, 0.0, MAX_SPEED_MPS, f, j, D)?;
        finite_in(w.accel, -100.0, 100.0, f, j, D)?;
        finite_in(w.curvature, -100.0, 100.0, f, j, D)?;
    }
    Ok(())
}
