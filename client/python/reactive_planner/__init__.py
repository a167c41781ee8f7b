"""Python client of ``plannerd``, the reactive planner daemon.

Talks to the daemon over iceoryx2 shared memory with ctypes mirrors of the
wire types::

    from reactive_planner import PlannerClient
    client = PlannerClient("rp/plan")
    plan = client.plan(scene_dict, budget=0.05)

Zero copy: ``loan = client.loan()``; fill ``loan.snapshot`` (or use
``write_snapshot``); ``reply = loan.send().wait(timeout)``;
``reply.response`` is the PlanResponse in shared memory.
"""

from . import codes, names, wire
from .client import (
    Busy,
    ConnectError,
    DaemonAbsent,
    DaemonGone,
    Expired,
    Incompatible,
    InvalidServiceName,
    IpcError,
    Loan,
    PendingPlan,
    PlanError,
    PlannerClient,
    Rejected,
    Reply,
    ResourcesError,
    Timeout,
    TooManyClients,
    TooManyHeldReplies,
    Unavailable,
    cost_dict,
    lbp_dict,
    monotonic_ns,
    summary_dict,
    timings_ns,
    validator_dict,
    violations_list,
)
from .codes import Field, Reason, field_name, reason_name
from .scene import SceneError, lane_length, write_snapshot
from .wire import PlanResponse, SceneSnapshot

__all__ = [
    "Busy", "ConnectError", "DaemonAbsent", "DaemonGone", "Expired", "Incompatible", "Loan",
    "PendingPlan", "PlanError", "PlannerClient", "Rejected", "Reply", "Timeout", "Unavailable",
    "InvalidServiceName", "IpcError", "ResourcesError", "TooManyClients", "TooManyHeldReplies",
    "monotonic_ns", "cost_dict", "lbp_dict", "summary_dict", "timings_ns", "validator_dict",
    "violations_list",
    "Field", "Reason", "field_name", "reason_name",
    "SceneError", "lane_length", "write_snapshot", "PlanResponse", "SceneSnapshot", "codes", "names", "wire",
    "__version__",
]

__version__ = "0.2.0"


def init_logging() -> None:
    """Sets the iceoryx2 log level from ``IOX2_LOG_LEVEL``, else Error."""
    import iceoryx2 as iox2

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
