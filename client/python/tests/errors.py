"""Typed errors of the Python client against a running daemon."""

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import reactive_planner as rp  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--service", required=True)
    ap.add_argument("--scene", required=True)
    args = ap.parse_args()
    rp.init_logging()
    with open(args.scene) as f:
        scene = json.load(f)
    client = rp.PlannerClient(args.service)

    # NaN -> rejected (reason 1 = non_finite), daemon keeps serving.
    loan = client.loan()
    now = rp.monotonic_ns()
    rp.write_snapshot(scene, now, now + 5_000_000_000, loan.snapshot)
    loan.snapshot.ego.history[0].x = math.nan
    try:
        loan.send().wait(5.0)
        raise SystemExit("NaN was not rejected")
    except rp.Rejected as e:
        assert e.reason == 1, e.reason

    # Wrong magic -> rejected (reason 7 = bad_magic).
    loan = client.loan()
    rp.write_snapshot(scene, now, now + 5_000_000_000, loan.snapshot)
    loan.snapshot.header.magic = 0
    try:
        loan.send().wait(5.0)
        raise SystemExit("bad magic was not rejected")
    except rp.Rejected as e:
        assert e.reason == 7, e.reason

    # Deadline in the past -> expired.
    loan = client.loan()
    now = rp.monotonic_ns()
    rp.write_snapshot(scene, now - 20_000_000, now - 10_000_000, loan.snapshot)
    try:
        loan.send().wait(5.0)
        raise SystemExit("past deadline was not expired")
    except rp.Expired:
        pass

    # Still serving; echo works.
    assert client.plan(scene, 5.0)["status"] == "ok"
    r = client.echo(5.0)
    assert r.response.status == rp.wire.STATUS_ECHO
    r.release()

    # No daemon on another name.
    try:
        rp.PlannerClient(args.service + "/nobody")
        raise SystemExit("connect to nothing succeeded")
    except rp.DaemonAbsent:
        pass
    print("errors ok")


if __name__ == "__main__":
    main()
