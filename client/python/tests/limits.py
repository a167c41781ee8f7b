"""Typed errors of the Python client at iceoryx2's limits: too many
clients, too many held replies, incompatible service, invalid name.
Run against a daemon started with ``--max-clients 2``."""

import argparse
import ctypes
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import iceoryx2 as iox2  # noqa: E402

import reactive_planner as rp  # noqa: E402


class Other(ctypes.Structure):
    """A wire type the daemon does not use."""

    _fields_ = [("x", ctypes.c_uint64)]

    @staticmethod
    def type_name() -> str:
        return "rp-test::Other"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--service", required=True)
    args = ap.parse_args()
    rp.init_logging()

    # Holding replies: the iceoryx2 borrow limit is a typed error, and
    # after releasing them the client receives again.
    a = rp.PlannerClient(args.service)
    held = []
    try:
        for _ in range(64):
            held.append(a.echo(5.0))
        raise SystemExit("no borrow limit reached")
    except rp.TooManyHeldReplies:
        pass
    for r in held:
        r.release()
    a.echo(5.0).release()

    # The third client of a --max-clients 2 daemon.
    b = rp.PlannerClient(args.service)
    try:
        rp.PlannerClient(args.service)
        raise SystemExit("a third client was admitted")
    except rp.TooManyClients as e:
        assert isinstance(e, rp.ConnectError)
    del b
    import gc

    gc.collect()
    rp.PlannerClient(args.service).echo(5.0).release()

    # A service of that name with other types.
    node = (
        iox2.NodeBuilder.new()
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    other = args.service + "/other"
    _svc = (
        node.service_builder(iox2.ServiceName.new(rp.names.request_response(other)))
        .request_response(Other, Other)
        .create()
    )
    try:
        rp.PlannerClient(other)
        raise SystemExit("connected to a service of other types")
    except rp.Incompatible:
        pass

    try:
        rp.PlannerClient("")
        raise SystemExit("the empty service name was accepted")
    except rp.InvalidServiceName:
        pass
    print("limits ok")


if __name__ == "__main__":
    main()
