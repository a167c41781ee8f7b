"""Wire v3 parts through the Python client against a running daemon: a
scene with predicted modes, stop lines, a traffic light and right of way
is written as the Rust writer writes it and planned; invalid modes, stop
lines and a version-2 header are rejected naming the field; what does not
fit the wire is refused locally (``SceneError``).

Run: ``python tests/v3.py --service NAME --scene tests/fixtures/merge_v3.json``."""

import argparse
import copy
import json
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import reactive_planner as rp  # noqa: E402


def expect_rejected(client, scene, reason, field_name, index, poke=None):
    """Plans ``scene`` (after ``poke(snapshot)``) and checks the rejection."""
    loan = client.loan()
    now = rp.monotonic_ns()
    rp.write_snapshot(scene, now, now + 5_000_000_000, loan.snapshot)
    if poke is not None:
        poke(loan.snapshot)
    try:
        loan.send().wait(5.0)
    except rp.Rejected as e:
        got = (e.reason, e.field_name, e.index)
        assert got == (reason, field_name, index), f"{got} != {(reason, field_name, index)}: {e}"
        return e
    raise SystemExit(f"not rejected: expected {rp.reason_name(reason)} in {field_name}[{index}]")


def expect_scene_error(scene, words):
    try:
        rp.write_snapshot(scene, 1, 2, rp.SceneSnapshot())
    except rp.SceneError as e:
        assert words in str(e), f"{words!r} not in {e}"
        return
    raise SystemExit(f"accepted a scene that does not fit ({words})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--service", required=True)
    ap.add_argument("--scene", required=True)
    args = ap.parse_args()
    rp.init_logging()
    with open(args.scene) as f:
        scene = json.load(f)
    assert any(a.get("predictions") for a in scene["actors"]), "the scene has predicted modes"
    assert any(lane.get("stop_line") for lane in scene["lanes"]), "the scene has stop lines"
    client = rp.PlannerClient(args.service)

    # The snapshot as written: modes in actor order, stop lines, the light.
    loan = client.loan()
    now = rp.monotonic_ns()
    rp.write_snapshot(scene, now, now + 5_000_000_000, loan.snapshot)
    s = loan.snapshot
    h = s.header
    assert (h.version, h.num_modes, h.episode, h.scene_time_ns) == (3, 3, 4242, 37_500_000_000), (
        h.version, h.num_modes, h.episode, h.scene_time_ns)
    m0, m1, m2 = s.modes[0], s.modes[1], s.modes[2]
    assert (m0.actor, m0.num_points, m0.has_std) == (0, 4, 1)
    assert abs(m0.dt - rp.wire.DEFAULT_MODE_DT_S) < 1e-7 and abs(m0.std[3] - 0.45) < 1e-6
    assert (m1.actor, m1.num_points, m1.has_std) == (0, 3, 0) and abs(m1.dt - 0.2) < 1e-7
    assert (m2.actor, m2.num_points, m2.has_std, m2.probability) == (1, 2, 1, 1.0)
    l0, l1, l2 = s.lanes[0], s.lanes[1], s.lanes[2]
    assert (l0.stop_kind, l0.signal, l0.stop_s) == (rp.wire.STOP_KIND_SIGNAL, rp.wire.SIGNAL_GREEN, 85.0)
    assert abs(l0.signal_age_s - 0.4) < 1e-6
    assert (l1.stop_kind, l1.signal, l1.num_yield_to, list(l1.yield_to)) == (
        rp.wire.STOP_KIND_YIELD, rp.wire.SIGNAL_NONE, 2, [0, 2, 0, 0])
    # A stop line without "s" lies at the lane's end.
    end = 90.0 + math.hypot(40.0, 3.5)
    assert abs(l1.stop_s - end) < 1e-4 and l1.stop_s == rp.lane_length(scene["lanes"][1]["points"])
    assert (l2.stop_kind, l2.stop_s) == (rp.wire.STOP_KIND_STOP, 100.0)
    reply = loan.send().wait(5.0)
    assert reply.response.status == rp.wire.STATUS_OK, reply.summary()
    v = reply.validator()
    assert v["validator"] in rp.wire.VALIDATOR_NAMES.values(), v
    assert v["validator_rule"] in rp.wire.SAFETY_RULE_NAMES.values(), v
    assert set(v["violations"]) <= set(rp.wire.SAFETY_RULE_NAMES.values()) - {"none"}, v
    preds = reply.predictions()
    assert len(preds) == len(scene["actors"]), preds
    assert all(isinstance(t["from_stack"], bool) for p in preds for t in p["trajectories"]), preds
    reply.release()
    plan = client.plan(scene, 5.0)
    assert plan["status"] == "ok" and plan["waypoints"], plan
    assert {"validator", "validator_rule", "violations"} <= set(plan), sorted(plan)
    print(f"v3 plan ok: validator {plan['validator']}, rule {plan['validator_rule']}, "
          f"violations {plan['violations']}")

    # An actor's probabilities summing above 1: out_of_range, index the actor.
    bad = copy.deepcopy(scene)
    bad["actors"][1]["predictions"].append({"probability": 0.2, "points": [[0.0, 3.5]]})
    expect_rejected(client, bad, rp.Reason.OUT_OF_RANGE, "modes.probability", 1)
    # A NaN point: non_finite, index mode * MAX_WAYPOINTS + point.
    bad = copy.deepcopy(scene)
    bad["actors"][0]["predictions"][1]["points"][2][0] = math.nan
    expect_rejected(client, bad, rp.Reason.NON_FINITE, "modes.points", 1 * rp.wire.MAX_WAYPOINTS + 2)
    # A mode's probability above 1, a negative std, a dt of 0.
    bad = copy.deepcopy(scene)
    bad["actors"][0]["predictions"][0]["probability"] = 1.5
    expect_rejected(client, bad, rp.Reason.OUT_OF_RANGE, "modes.probability", 0)
    bad = copy.deepcopy(scene)
    bad["actors"][1]["predictions"][0]["std"][1] = -0.5
    expect_rejected(client, bad, rp.Reason.OUT_OF_RANGE, "modes.std", 2 * rp.wire.MAX_WAYPOINTS + 1)
    bad = copy.deepcopy(scene)
    bad["actors"][0]["predictions"][1]["dt"] = 0.0
    expect_rejected(client, bad, rp.Reason.OUT_OF_RANGE, "modes.dt", 1)
    # A lane yielding to itself; a light seen 12 s ago; a stop line past the lane's end.
    bad = copy.deepcopy(scene)
    bad["lanes"][1]["yield_to"] = [1]
    expect_rejected(client, bad, rp.Reason.BAD_REFERENCE, "lanes.yield_to", 1 * rp.wire.MAX_YIELD_LINKS)
    bad = copy.deepcopy(scene)
    bad["lanes"][0]["stop_line"]["signal_t"] = -12.0
    expect_rejected(client, bad, rp.Reason.OUT_OF_RANGE, "lanes.signal_age_s", 0)
    bad = copy.deepcopy(scene)
    bad["lanes"][2]["stop_line"]["s"] = 111.0
    expect_rejected(client, bad, rp.Reason.OUT_OF_RANGE, "lanes.stop_s", 2)
    # A signal state on a lane without a signal's line (written by hand).
    def signal_without_light(snap):
        snap.lanes[2].signal = rp.wire.SIGNAL_RED
    expect_rejected(client, scene, rp.Reason.UNKNOWN_CODE, "lanes.signal", 2, signal_without_light)
    # A header of wire version 2 is answered bad_version.
    def version_2(snap):
        snap.header.version = 2
    expect_rejected(client, scene, rp.Reason.BAD_VERSION, "header.version", 0, version_2)

    # Refused locally, nothing sent.
    bad = copy.deepcopy(scene)
    bad["actors"][0]["predictions"] = [{"probability": 0.1, "points": [[1.0, 1.0]]}] * 7
    expect_scene_error(bad, "at most 6 predicted modes")
    bad = copy.deepcopy(scene)
    bad["ego"]["predictions"] = [{"probability": 1.0, "points": [[1.0, 0.0]]}]
    expect_scene_error(bad, "ego carries no predicted modes")
    bad = copy.deepcopy(scene)
    bad["actors"][0]["predictions"][1]["std"] = [0.1]
    expect_scene_error(bad, "one value per point")
    bad = copy.deepcopy(scene)
    bad["lanes"][2]["stop_line"]["signal"] = "red"
    expect_scene_error(bad, "only a stop line of kind signal")
    bad = copy.deepcopy(scene)
    bad["lanes"][0]["stop_line"]["signal"] = "blue"
    expect_scene_error(bad, "unknown signal")
    bad = copy.deepcopy(scene)
    bad["lanes"][1]["yield_to"] = [0, 2, 0, 2, 0]
    expect_scene_error(bad, "yields to at most 4 lanes")

    # Still serving.
    r = client.echo(5.0)
    assert r.response.status == rp.wire.STATUS_ECHO
    r.release()
    print("v3 ok")


if __name__ == "__main__":
    main()
