"""Checks the ctypes mirrors against the layout JSON written by the Rust
test ``python_mirror_matches_the_rust_layout`` (``rp_tests::layout``).

Run: ``python tests/test_layout.py LAYOUT.json`` (or pytest with
``RP_LAYOUT_JSON`` set)."""

import ctypes
import json
import os
import struct
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from reactive_planner import codes, wire  # noqa: E402


# Wire v3 as pinned in proto/tests/layout.rs: a mirror that agrees with a
# layout dump of another version fails here as well.
PINNED = {
    "WIRE_VERSION": 3,
    "SCENE_TYPE_NAME": "rp::SceneSnapshot::v3",
    "PLAN_TYPE_NAME": "rp::PlanResponse::v3",
    "sizeof": {"Lane": 548, "SceneHeader": 72, "PredictedMode": 616,
               "SceneSnapshot": 157200, "PlanResponse": 80224, "ActorPrediction": 1228},
    "offsetof": {("SceneSnapshot", "modes"): 78352, ("SceneHeader", "episode"): 56,
                 ("Lane", "points"): 36, ("PlanResponse", "violations"): 68},
}


def _f32(x: float) -> float:
    return struct.unpack("f", struct.pack("f", x))[0]


def check_pinned() -> list:
    problems = []
    for name in ("WIRE_VERSION", "SCENE_TYPE_NAME", "PLAN_TYPE_NAME"):
        if getattr(wire, name) != PINNED[name]:
            problems.append(f"pinned {name}: {getattr(wire, name)!r} != {PINNED[name]!r}")
    for name, size in PINNED["sizeof"].items():
        if ctypes.sizeof(wire.STRUCTS[name]) != size:
            problems.append(f"pinned sizeof {name}: {ctypes.sizeof(wire.STRUCTS[name])} != {size}")
    for (name, f), off in PINNED["offsetof"].items():
        if getattr(wire.STRUCTS[name], f).offset != off:
            problems.append(f"pinned offset {name}.{f}: {getattr(wire.STRUCTS[name], f).offset} != {off}")
    return problems


def check(layout: dict) -> list:
    problems = check_pinned()
    for s in layout["structs"]:
        cls = wire.STRUCTS.get(s["name"])
        if cls is None:
            problems.append(f"{s['name']}: no ctypes mirror")
            continue
        if ctypes.sizeof(cls) != s["size"]:
            problems.append(f"{s['name']}: size {ctypes.sizeof(cls)} != {s['size']}")
        if ctypes.alignment(cls) != s["align"]:
            problems.append(f"{s['name']}: align {ctypes.alignment(cls)} != {s['align']}")
        py_fields = [f[0] for f in cls._fields_]
        rust_fields = [wire.RENAMED_FIELDS.get((s["name"], f["name"]), f["name"]) for f in s["fields"]]
        if py_fields != rust_fields:
            problems.append(f"{s['name']}: fields {py_fields} != {rust_fields}")
            continue
        for f, pyname in zip(s["fields"], rust_fields):
            d = getattr(cls, pyname)
            if d.offset != f["offset"] or d.size != f["size"]:
                problems.append(
                    f"{s['name']}.{f['name']}: offset/size {d.offset}/{d.size} != {f['offset']}/{f['size']}"
                )
    for name, value in layout["constants"].items():
        mine = getattr(wire, name, None)
        if isinstance(value, float) and isinstance(mine, float):
            # The Rust constant is an f32 (dumped widened to f64): equal
            # when the mirror's value stores as the same f32.
            mine, value = _f32(mine), _f32(value)
        if mine != value:
            problems.append(f"constant {name}: {mine!r} != {value!r}")
    tables = {
        "reasons": codes.REASON_NAMES,
        "fields": codes.FIELD_NAMES,
        "statuses": wire.STATUS_NAMES,
        "modes": wire.MODE_NAMES,
        "stop_reasons": wire.STOP_REASON_NAMES,
        "lbp_stops": wire.LBP_STOP_NAMES,
        "degrade_reasons": wire.DEGRADE_REASON_NAMES,
        "boundary_kinds": {c: n for n, c in wire.BOUNDARY_KIND_CODES.items()},
        "stop_kinds": wire.STOP_KIND_NAMES,
        "signals": wire.SIGNAL_NAMES,
        "validator": wire.VALIDATOR_NAMES,
        "safety_rules": wire.SAFETY_RULE_NAMES,
        "classes": {c: n for n, c in wire.CLASS_CODES.items()},
    }
    for name, rust in layout["tables"].items():
        if name == "timing":
            if list(wire.TIMING_NAMES) != rust:
                problems.append(f"table timing: {list(wire.TIMING_NAMES)} != {rust}")
            continue
        mine = {str(int(c)): n for c, n in tables[name].items()} if name in tables else None
        if mine != rust:
            problems.append(f"table {name}: {mine} != {rust}")
    for r in codes.Reason:
        if codes.reason_name(r) != r.name.lower():
            problems.append(f"Reason.{r.name}: text name {codes.reason_name(r)}")
    if wire.SceneSnapshot.type_name() != layout["constants"]["SCENE_TYPE_NAME"]:
        problems.append("SceneSnapshot.type_name")
    if wire.PlanResponse.type_name() != layout["constants"]["PLAN_TYPE_NAME"]:
        problems.append("PlanResponse.type_name")
    return problems


def test_layout():
    path = os.environ["RP_LAYOUT_JSON"]
    with open(path) as f:
        assert check(json.load(f)) == []


if __name__ == "__main__":
    with open(sys.argv[1]) as f:
        problems = check(json.load(f))
    for p in problems:
        print("MISMATCH", p)
    if problems:
        sys.exit(1)
    print(f"layout ok ({len(wire.STRUCTS)} structs)")
