"""Scenes as plain dicts (the JSON format of ``rp_proto::Scene``) written
into a :class:`~reactive_planner.wire.SceneSnapshot`, the same way
``Scene::write_snapshot`` does in Rust."""

import math

from . import wire

_OVERRIDES = [
    # (json key, wire field, bit)
    ("k", "k_cond", 1 << 1),
    ("lambda_b", "lambda_b", 1 << 2),
    ("lambda_c", "lambda_c", 1 << 3),
    ("samples", "num_samples", 1 << 4),
    ("horizon", "horizon", 1 << 5),
    ("seed", "seed", 1 << 6),
    ("lambda_d", "lambda_d", 1 << 7),
    ("w_goal", "w_goal", 1 << 8),
]
_MODES = {v: k for k, v in wire.MODE_NAMES.items()}


class SceneError(ValueError):
    """The scene does not fit the wire capacities."""


def _round_half_away(x: float) -> int:
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def _agent(a: dict, stamp_ns: int, out: wire.AgentState) -> None:
    hist = a["history"]
    if len(hist) > wire.MAX_HISTORY:
        raise SceneError(f"history holds at most {wire.MAX_HISTORY} poses")
    out.id = a.get("id", 0)
    out.class_ = wire.CLASS_CODES[a.get("class", "vehicle")]
    out.history_len = len(hist)
    out._pad[0] = out._pad[1] = 0
    out.length = a["length"]
    out.width = a["width"]
    for k in range(wire.MAX_HISTORY):
        p = out.history[k]
        if k < len(hist):
            h = hist[k]
            rel = h.get("t", 0.0) * 1e9
            stamp = stamp_ns + _round_half_away(rel) if math.isfinite(rel) else 2**64 - 1
            p.stamp_ns = min(max(stamp, 0), 2**64 - 1)
            p.x, p.y, p.heading, p.speed = h["x"], h["y"], h["heading"], h["speed"]
        else:
            p.stamp_ns, p.x, p.y, p.heading, p.speed = 0, 0.0, 0.0, 0.0, 0.0


def write_snapshot(scene: dict, stamp_ns: int, deadline_ns: int, out: wire.SceneSnapshot) -> None:
    """Writes ``scene`` stamped at ``stamp_ns`` with absolute ``deadline_ns``
    into ``out`` (typically a loaned snapshot in shared memory). The daemon
    validates it; this only enforces the capacities."""
    actors = scene.get("actors", [])
    lanes = scene.get("lanes", [])
    obstacles = scene.get("obstacles", [])
    prev = scene.get("prev_plan", [])
    if len(actors) > wire.MAX_ACTORS:
        raise SceneError(f"at most {wire.MAX_ACTORS} actors")
    if len(lanes) > wire.MAX_LANES:
        raise SceneError(f"at most {wire.MAX_LANES} lanes")
    if len(obstacles) > wire.MAX_OBSTACLES:
        raise SceneError(f"at most {wire.MAX_OBSTACLES} obstacles")
    if len(prev) > wire.MAX_WAYPOINTS:
        raise SceneError(f"at most {wire.MAX_WAYPOINTS} previous waypoints")
    h = out.header
    h.magic, h.version = wire.SCENE_MAGIC, wire.WIRE_VERSION
    h.seq = scene.get("seq", 0)
    h.client_id = scene.get("client_id", 0)
    h.stamp_ns, h.deadline_ns = stamp_ns, deadline_ns
    h.flags = scene.get("flags", 0)
    h.num_actors, h.num_lanes, h.num_obstacles = len(actors), len(lanes), len(obstacles)

    ctypes_zero(out.params)
    params = scene.get("params", {})
    if "mode" in params:
        out.params.mode = _MODES.get(params["mode"], 255)
        out.params.override_mask |= 1 << 0
    for key, fld, bit in _OVERRIDES:
        if key in params:
            setattr(out.params, fld, params[key])
            out.params.override_mask |= bit

    _agent(scene["ego"], stamp_ns, out.ego)
    for i, a in enumerate(actors):
        _agent(a, stamp_ns, out.actors[i])

    ctypes_zero(out.goal)
    goal = scene.get("goal", {"kind": "none"})
    if goal.get("kind") == "point":
        out.goal.kind, out.goal.num_points = wire.GOAL_POINT, 1
        out.goal.points[0].x, out.goal.points[0].y = goal["x"], goal["y"]
    elif goal.get("kind") == "lane":
        pts = goal["points"]
        if len(pts) > wire.MAX_GOAL_POINTS:
            raise SceneError(f"a goal lane holds at most {wire.MAX_GOAL_POINTS} points")
        out.goal.kind, out.goal.num_points = wire.GOAL_LANE, len(pts)
        for k, (x, y) in enumerate(pts):
            out.goal.points[k].x, out.goal.points[k].y = x, y

    for i, lane in enumerate(lanes):
        pts = lane["points"]
        if len(pts) > wire.MAX_LANE_POINTS:
            raise SceneError(f"a lane holds at most {wire.MAX_LANE_POINTS} points")
        d = out.lanes[i]
        ctypes_zero(d)
        d.num_points, d.speed_limit = len(pts), lane["speed_limit"]
        for k, (x, y) in enumerate(pts):
            d.points[k].x, d.points[k].y = x, y

    for i, o in enumerate(obstacles):
        d = out.obstacles[i]
        d.x, d.y, d.heading = o["x"], o["y"], o.get("heading", 0.0)
        d.length, d.width = o["length"], o["width"]

    out.prev_plan.num_waypoints = len(prev)
    out.prev_plan._pad[0] = out.prev_plan._pad[1] = 0
    for k, w in enumerate(prev):
        d = out.prev_plan.waypoints[k]
        for f in ("t", "x", "y", "heading", "speed", "accel", "curvature"):
            setattr(d, f, w[f])


def ctypes_zero(s) -> None:
    """Zeroes a ctypes structure in place."""
    import ctypes

    ctypes.memset(ctypes.addressof(s), 0, ctypes.sizeof(s))
