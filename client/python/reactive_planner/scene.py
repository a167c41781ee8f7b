"""Scenes as plain dicts (the JSON format of ``rp_proto::Scene``) written
into a :class:`~reactive_planner.wire.SceneSnapshot`, the same way
``Scene::write_snapshot`` does in Rust."""

import ctypes
import math
from typing import Any, Dict, Sequence

from . import wire

#: Lane width when a scene leaves it out, m (``rp_proto::DEFAULT_LANE_WIDTH_M``).
DEFAULT_LANE_WIDTH_M = wire.DEFAULT_LANE_WIDTH_M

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
    ("prune_mass", "prune_mass", 1 << 9),
]
_MODES = {v: k for k, v in wire.MODE_NAMES.items()}
_LBP_STOPS = {v: k for k, v in wire.LBP_STOP_NAMES.items()}


class SceneError(ValueError):
    """The scene does not fit the wire capacities."""


def _round_half_away(x: float) -> int:
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def _agent(a: Dict[str, Any], stamp_ns: int, out: wire.AgentState) -> None:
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


def _points(pts: Sequence[Sequence[float]], cap: int, what: str, out) -> int:
    if len(pts) > cap:
        raise SceneError(f"{what} holds at most {cap} points")
    for k, (x, y) in enumerate(pts):
        out[k].x, out[k].y = x, y
    return len(pts)


def write_snapshot(scene: Dict[str, Any], stamp_ns: int, deadline_ns: int,
                   out: wire.SceneSnapshot) -> None:
    """Writes ``scene`` stamped at ``stamp_ns`` with absolute ``deadline_ns``
    into ``out`` (typically a loaned snapshot in shared memory), as
    ``Scene::write_snapshot`` does in Rust. The daemon validates it; this
    only enforces the capacities (:class:`SceneError` otherwise).

    Keys (all but ``ego`` optional): ``seq``, ``client_id``, ``flags``,
    ``ego``, ``actors``, ``goal`` (``{"kind": "none" | "point" | "lane" |
    "route"}``), ``lanes`` (``speed_limit``, ``points``, ``width`` (default
    3.5 m), ``successors``, ``predecessors``), ``obstacles``, ``boundaries``
    (``kind``, ``closed``, ``points``), ``route`` (lane indices), ``params``,
    ``prev_plan`` (waypoint dicts) and ``prev_plan_t`` (its stamp, s relative
    to ``stamp_ns``, <= 0)."""
    actors = scene.get("actors", [])
    lanes = scene.get("lanes", [])
    obstacles = scene.get("obstacles", [])
    boundaries = scene.get("boundaries", [])
    route = scene.get("route", [])
    prev = scene.get("prev_plan", [])
    if len(actors) > wire.MAX_ACTORS:
        raise SceneError(f"at most {wire.MAX_ACTORS} actors")
    if len(lanes) > wire.MAX_LANES:
        raise SceneError(f"at most {wire.MAX_LANES} lanes")
    if len(obstacles) > wire.MAX_OBSTACLES:
        raise SceneError(f"at most {wire.MAX_OBSTACLES} obstacles")
    if len(boundaries) > wire.MAX_BOUNDARIES:
        raise SceneError(f"at most {wire.MAX_BOUNDARIES} boundaries")
    if len(route) > wire.MAX_ROUTE_LANES:
        raise SceneError(f"a route holds at most {wire.MAX_ROUTE_LANES} lanes")
    if len(prev) > wire.MAX_WAYPOINTS:
        raise SceneError(f"at most {wire.MAX_WAYPOINTS} previous waypoints")
    h = out.header
    ctypes_zero(h)
    h.magic, h.version = wire.SCENE_MAGIC, wire.WIRE_VERSION
    h.seq = scene.get("seq", 0)
    h.client_id = scene.get("client_id", 0)
    h.stamp_ns, h.deadline_ns = stamp_ns, deadline_ns
    h.flags = scene.get("flags", 0)
    h.num_actors, h.num_lanes, h.num_obstacles = len(actors), len(lanes), len(obstacles)
    h.num_boundaries = len(boundaries)

    ctypes_zero(out.params)
    params = scene.get("params", {})
    if "mode" in params:
        out.params.mode = _MODES.get(params["mode"], 255)
        out.params.override_mask |= 1 << 0
    if "lbp_stop" in params:
        out.params.lbp_stop = _LBP_STOPS.get(params["lbp_stop"], 255)
        out.params.override_mask |= 1 << 10
    for key, fld, bit in _OVERRIDES:
        if key in params:
            setattr(out.params, fld, params[key])
            out.params.override_mask |= bit

    _agent(scene["ego"], stamp_ns, out.ego)
    for i, a in enumerate(actors):
        _agent(a, stamp_ns, out.actors[i])

    ctypes_zero(out.goal)
    goal = scene.get("goal", {"kind": "none"})
    kind = goal.get("kind", "none")
    if kind == "point":
        out.goal.kind, out.goal.num_points = wire.GOAL_POINT, 1
        out.goal.points[0].x, out.goal.points[0].y = goal["x"], goal["y"]
    elif kind == "lane":
        out.goal.kind = wire.GOAL_LANE
        out.goal.num_points = _points(goal["points"], wire.MAX_GOAL_POINTS, "a goal lane", out.goal.points)
    elif kind == "route":
        out.goal.kind = wire.GOAL_ROUTE
    elif kind != "none":
        raise SceneError(f"unknown goal kind {kind!r} (none, point, lane or route)")

    for i, lane in enumerate(lanes):
        d = out.lanes[i]
        ctypes_zero(d)
        succ, pred = lane.get("successors", []), lane.get("predecessors", [])
        if len(succ) > wire.MAX_LANE_LINKS or len(pred) > wire.MAX_LANE_LINKS:
            raise SceneError(f"a lane has at most {wire.MAX_LANE_LINKS} successors and "
                             f"{wire.MAX_LANE_LINKS} predecessors")
        d.num_points = _points(lane["points"], wire.MAX_LANE_POINTS, "a lane", d.points)
        d.speed_limit = lane["speed_limit"]
        d.width = lane.get("width", DEFAULT_LANE_WIDTH_M)
        d.num_successors, d.num_predecessors = len(succ), len(pred)
        for k, j in enumerate(succ):
            d.successors[k] = j
        for k, j in enumerate(pred):
            d.predecessors[k] = j

    for i, o in enumerate(obstacles):
        d = out.obstacles[i]
        d.x, d.y, d.heading = o["x"], o["y"], o.get("heading", 0.0)
        d.length, d.width = o["length"], o["width"]

    for i, b in enumerate(boundaries):
        d = out.boundaries[i]
        ctypes_zero(d)
        kind = b.get("kind", "road_edge")
        if kind not in wire.BOUNDARY_KIND_CODES:
            raise SceneError(f"unknown boundary kind {kind!r} ({', '.join(wire.BOUNDARY_KIND_CODES)})")
        d.kind = wire.BOUNDARY_KIND_CODES[kind]
        d.closed = 1 if b.get("closed", False) else 0
        d.num_points = _points(b["points"], wire.MAX_BOUNDARY_POINTS, "a boundary", d.points)

    ctypes_zero(out.route)
    out.route.num_lanes = len(route)
    for k, j in enumerate(route):
        out.route.lanes[k] = j

    pp = out.prev_plan
    pp.num_waypoints = len(prev)
    for k in range(6):
        pp._pad[k] = 0
    if not prev:
        pp.stamp_ns = 0
    else:
        rel = scene.get("prev_plan_t", 0.0) * 1e9
        stamp = stamp_ns + _round_half_away(rel) if math.isfinite(rel) else 2**64 - 1
        pp.stamp_ns = min(max(stamp, 0), 2**64 - 1)
    for k, w in enumerate(prev):
        d = pp.waypoints[k]
        for f in ("t", "x", "y", "heading", "speed", "accel", "curvature"):
            setattr(d, f, w[f])


def ctypes_zero(s: ctypes.Structure) -> None:
    """Zeroes a ctypes structure in place."""
    ctypes.memset(ctypes.addressof(s), 0, ctypes.sizeof(s))
