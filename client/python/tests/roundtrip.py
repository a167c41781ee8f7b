"""Round trip used by the Rust test ``python_plan_equals_in_process_engine``:
plans a scene file through the Python client and prints one JSON line with
the exact request and response bytes, so the Rust side can replan the same
snapshot in-process and compare."""

import argparse
import ctypes
import json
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
    loan = client.loan()
    now = rp.monotonic_ns()
    rp.write_snapshot(scene, now, now + 30_000_000_000, loan.snapshot)
    pending = loan.send()
    # The request as sent (seq and client_id stamped by send).
    snap = loan.snapshot
    request = ctypes.string_at(ctypes.addressof(snap), ctypes.sizeof(snap))
    reply = pending.wait(30.0)
    assert reply.response.seq == pending.seq
    out = reply.to_dict()
    out["summary"] = reply.summary()
    assert out["cost"] == reply.cost() and out["lbp"] == reply.lbp()
    out["request_hex"] = request.hex()
    out["response_hex"] = reply.raw_bytes().hex()
    reply.release()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
