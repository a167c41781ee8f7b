"""ctypes mirrors of the rp-proto wire types (layout v1).

The layout is a public contract: ``tests/test_layout.py`` checks every
struct's size, alignment and field offsets against the JSON a Rust test
writes from the real types, so these mirrors cannot drift silently.
"""

import ctypes

SCENE_MAGIC = int.from_bytes(b"RPSS", "little")
PLAN_MAGIC = int.from_bytes(b"RPPL", "little")
WIRE_VERSION = 1
SCENE_TYPE_NAME = "rp::SceneSnapshot::v1"
PLAN_TYPE_NAME = "rp::PlanResponse::v1"

MAX_ACTORS = 64
MAX_HISTORY = 10
MAX_WAYPOINTS = 50
MAX_LANES = 8
MAX_LANE_POINTS = 32
MAX_GOAL_POINTS = 32
MAX_OBSTACLES = 16
TOP_PREDICTIONS = 3
NUM_TIMING_SLOTS = 12

FLAG_ECHO = 1 << 0

STATUS_OK = 0
STATUS_REJECTED = 1
STATUS_EXPIRED = 2
STATUS_ECHO = 3
STATUS_UNAVAILABLE = 4
STATUS_NAMES = {0: "ok", 1: "rejected", 2: "expired", 3: "echo", 4: "unavailable"}

CLASS_CODES = {"vehicle": 0, "cyclist": 1, "pedestrian": 2}
GOAL_NONE, GOAL_POINT, GOAL_LANE = 0, 1, 2
MODE_NAMES = {0: "reactive", 1: "nonreactive", 2: "interpolated", 3: "exact"}
STOP_REASON_NAMES = {0: "not_run", 1: "converged", 2: "cap", 3: "deadline", 4: "exact_tree"}

u8, u16, u32, u64 = ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_uint64
f32 = ctypes.c_float


class Pose(ctypes.Structure):
    """One observed pose (box centre)."""

    _fields_ = [("stamp_ns", u64), ("x", f32), ("y", f32), ("heading", f32), ("speed", f32)]


class AgentState(ctypes.Structure):
    """The ego or an actor."""

    _fields_ = [
        ("id", u32),
        ("class_", u8),
        ("history_len", u8),
        ("_pad", u8 * 2),
        ("length", f32),
        ("width", f32),
        ("history", Pose * MAX_HISTORY),
    ]


class Point2(ctypes.Structure):
    """A 2-D point, m."""

    _fields_ = [("x", f32), ("y", f32)]


class Lane(ctypes.Structure):
    """A lane centreline with its speed limit."""

    _fields_ = [
        ("num_points", u16),
        ("_pad", u8 * 2),
        ("speed_limit", f32),
        ("points", Point2 * MAX_LANE_POINTS),
    ]


class Obstacle(ctypes.Structure):
    """A static obstacle box."""

    _fields_ = [("x", f32), ("y", f32), ("heading", f32), ("length", f32), ("width", f32)]


class Goal(ctypes.Structure):
    """The ego's goal."""

    _fields_ = [
        ("kind", u8),
        ("_pad", u8),
        ("num_points", u16),
        ("points", Point2 * MAX_GOAL_POINTS),
    ]


class PlanParams(ctypes.Structure):
    """Per-request parameter overrides (0 with bit clear = daemon default)."""

    _fields_ = [
        ("override_mask", u32),
        ("mode", u8),
        ("_pad", u8),
        ("k_cond", u16),
        ("num_samples", u16),
        ("horizon", u16),
        ("lambda_b", f32),
        ("lambda_c", f32),
        ("lambda_d", f32),
        ("w_goal", f32),
        ("_pad2", u32),
        ("seed", u64),
    ]


class Waypoint(ctypes.Structure):
    """One plan waypoint."""

    _fields_ = [
        ("t", f32),
        ("x", f32),
        ("y", f32),
        ("heading", f32),
        ("speed", f32),
        ("accel", f32),
        ("curvature", f32),
    ]


class PreviousPlan(ctypes.Structure):
    """The previous plan (optional)."""

    _fields_ = [("num_waypoints", u16), ("_pad", u8 * 2), ("waypoints", Waypoint * MAX_WAYPOINTS)]


class SceneHeader(ctypes.Structure):
    """Header of a request."""

    _fields_ = [
        ("magic", u32),
        ("version", u32),
        ("seq", u64),
        ("client_id", u64),
        ("stamp_ns", u64),
        ("deadline_ns", u64),
        ("flags", u32),
        ("num_actors", u16),
        ("num_lanes", u8),
        ("num_obstacles", u8),
    ]


class SceneSnapshot(ctypes.Structure):
    """A request (iceoryx2 type name ``rp::SceneSnapshot::v1``)."""

    _fields_ = [
        ("header", SceneHeader),
        ("params", PlanParams),
        ("ego", AgentState),
        ("actors", AgentState * MAX_ACTORS),
        ("goal", Goal),
        ("lanes", Lane * MAX_LANES),
        ("obstacles", Obstacle * MAX_OBSTACLES),
        ("prev_plan", PreviousPlan),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name; must equal the Rust ``type_name``."""
        return SCENE_TYPE_NAME


class CostBreakdown(ctypes.Structure):
    """The chosen plan's cost terms."""

    _fields_ = [
        ("unary", f32),
        ("goal", f32),
        ("interaction", f32),
        ("actor", f32),
        ("actor_actor", f32),
        ("total", f32),
    ]


class ActorPrediction(ctypes.Structure):
    """One actor's most likely trajectories under the chosen plan."""

    _fields_ = [
        ("id", u32),
        ("num_trajectories", u8),
        ("_pad", u8),
        ("num_steps", u16),
        ("sample_index", u16 * TOP_PREDICTIONS),
        ("_pad2", u16),
        ("probability", f32 * TOP_PREDICTIONS),
        ("trajectories", (Point2 * MAX_WAYPOINTS) * TOP_PREDICTIONS),
    ]


class PlanResponse(ctypes.Structure):
    """A response (iceoryx2 type name ``rp::PlanResponse::v1``)."""

    _fields_ = [
        ("magic", u32),
        ("version", u32),
        ("seq", u64),
        ("client_id", u64),
        ("status", u8),
        ("stage", u8),
        ("stop_reason", u8),
        ("mode", u8),
        ("reject_reason", u16),
        ("reject_field", u16),
        ("reject_index", u16),
        ("chosen_index", u16),
        ("num_waypoints", u16),
        ("num_predictions", u16),
        ("lbp_iterations", u32),
        ("lbp_residual", f32),
        ("edges_kept", u32),
        ("edges_total", u32),
        ("ego_edges", u32),
        ("num_samples", u16),
        ("k_cond", u16),
        ("stamp_ns", u64),
        ("recv_ns", u64),
        ("dequeue_ns", u64),
        ("send_ns", u64),
        ("stage_ns", u64 * NUM_TIMING_SLOTS),
        ("cost", CostBreakdown),
        ("waypoints", Waypoint * MAX_WAYPOINTS),
        ("predictions", ActorPrediction * MAX_ACTORS),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name; must equal the Rust ``type_name``."""
        return PLAN_TYPE_NAME


# Rust field name -> Python attribute, where Python needs another spelling.
RENAMED_FIELDS = {("AgentState", "class"): "class_"}

STRUCTS = {
    c.__name__: c
    for c in (
        Pose,
        AgentState,
        Point2,
        Lane,
        Obstacle,
        Goal,
        PlanParams,
        Waypoint,
        PreviousPlan,
        SceneHeader,
        SceneSnapshot,
        CostBreakdown,
        ActorPrediction,
        PlanResponse,
    )
}
