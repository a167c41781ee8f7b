#!/usr/bin/env python3
"""Instructions per plan and per stage, counted by valgrind's callgrind.

Wall-clock time on a shared VM drifts by tens of percent within an hour;
instruction counts do not. For every configuration (N actors, K samples,
mode) this runs `plan_count N K MODE 1` and `plan_count N K MODE 3` (one
thread, the seeded bench scene `highway_scene(N, 1)`, T = 30) under
callgrind and reports (count(3 plans) - count(1 plan)) / 2: one warm plan,
without process start-up, scene building or the first plan's allocations.
Per stage it reads the inclusive counts of the engine's stage functions.

    python3 benches/instructions.py                 # full table (12 rows)
    python3 benches/instructions.py --n 32 --k 100 --mode reactive
    python3 benches/instructions.py --out benches/results/instructions
    python3 benches/instructions.py --k 100 --mode reactive --prune 1e-6 --settled

`--prune M` adds rows in approximate mode (`prune_mass` M), `--settled` a
row with the settled LBP stop (`lbp_stop`) for every configuration; in
settled rows the objective checks run inside LBP, so the `lbp` and
`objective` stages both count them and `other` is negative by as much.

Without valgrind it tries `apt-get install -y valgrind` (as root) and
otherwise prints why it is skipped and exits 0.
"""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "plan_count")
# Set from --weights: the weights file plan_count plans with.
WEIGHTS_ENV = {}

# Stage rows: name -> the engine functions whose inclusive counts add up to it
# (each function is `#[inline(never)]`, so it has a frame of its own).
E = "rp_planner::engine::"
# The stage methods of `Engine` live in `engine::stages`.
S = E + "stages::<impl rp_planner::engine::Engine>::"
STAGE_FUNCS = {
    "setup": [E + "scene::setup_scene"],
    "stage0": [E + "stage0::stage0"],
    "sample": [
        "rp_planner::sampler::sample_node",
        "rp_planner::sampler::lane_follow_samples",
        "rp_planner::energy::NodeBounds::compute",
    ],
    "unary": ["rp_planner::energy::unary_node", "rp_planner::energy::goal_energy"],
    # ego_edges = stage1 - sample - unary (computed below)
    "actor_edges": [S + "actor_edges"],
    "lbp": [S + "run_lbp"],
    "objective": [S + "objective_stage1", S + "objective_stage2"],
    "output": [E + "output::write_answer"],
}
STAGE1 = S + "stage1"
RUN = E + "Engine::run"

LINE = re.compile(r"^\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(.*)$")


def ensure_valgrind():
    if shutil.which("valgrind") and shutil.which("callgrind_annotate"):
        return True
    if os.geteuid() == 0 and shutil.which("apt-get"):
        print("valgrind not found: apt-get install -y valgrind", file=sys.stderr)
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        r = subprocess.run(["apt-get", "install", "-y", "-q", "valgrind"], env=env)
        if r.returncode != 0:
            subprocess.run(["apt-get", "update", "-q"], env=env)
            subprocess.run(["apt-get", "install", "-y", "-q", "valgrind"], env=env)
    if shutil.which("valgrind") and shutil.which("callgrind_annotate"):
        return True
    print(
        "skipped: valgrind (callgrind) is not available and could not be installed",
        file=sys.stderr,
    )
    return False


def inclusive_counts(out_file):
    """Function name -> inclusive instructions, plus the program total."""
    text = subprocess.run(
        ["callgrind_annotate", "--inclusive=yes", "--threshold=100", out_file],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    funcs, total = {}, None
    for line in text.splitlines():
        m = LINE.match(line)
        if not m:
            continue
        count, rest = int(m.group(1).replace(",", "")), m.group(2)
        if rest.startswith("PROGRAM TOTALS"):
            total = count
            continue
        # A function's lines: its frame ("file:function [object]") and, per
        # file its code was inlined from, "file:function" (a part of it;
        # callgrind may also name the frame's own file that way). The
        # largest line is the function's inclusive count.
        where = rest.rsplit(" [", 1)[0] if rest.endswith("]") else rest
        func = where.split(":", 1)[1] if ":" in where else where
        funcs[func] = max(funcs.get(func, 0), count)
    return funcs, total


def count(n, k, mode, reps, tmp, prune, settled):
    out = os.path.join(tmp, f"cg-{n}-{k}-{mode}-{reps}-{prune}-{settled}.out")
    r = subprocess.run(
        [
            "valgrind",
            "--tool=callgrind",
            f"--callgrind-out-file={out}",
            BIN,
            str(n),
            str(k),
            mode,
            str(reps),
        ]
        + ([str(prune)] if prune or settled else [])
        + (["settled"] if settled else []),
        capture_output=True,
        text=True,
        env=dict(os.environ, IOX2_LOG_LEVEL="Warn", **WEIGHTS_ENV),
    )
    if r.returncode != 0:
        raise RuntimeError(f"plan_count {n} {k} {mode} {reps} failed:\n{r.stderr}")
    answer = r.stdout.strip()
    funcs, total = inclusive_counts(out)
    return funcs, total, answer


def row(n, k, mode, tmp, prune=0.0, settled=False):
    f1, t1, a1 = count(n, k, mode, 1, tmp, prune, settled)
    f3, t3, a3 = count(n, k, mode, 3, tmp, prune, settled)

    def per_plan(names):
        return sum((f3.get(x, 0) - f1.get(x, 0)) for x in names) / 2

    stages = {s: per_plan(fs) for s, fs in STAGE_FUNCS.items()}
    stages["ego_edges"] = per_plan([STAGE1]) - stages["sample"] - stages["unary"]
    run = per_plan([RUN])
    stages["other"] = run - sum(stages.values())
    order = ["setup", "stage0", "sample", "unary", "ego_edges", "actor_edges",
             "lbp", "objective", "output", "other"]
    return {
        "n": n,
        "k": k,
        "mode": mode,
        **({"prune_mass": prune} if prune else {}),
        **({"lbp_stop": "settled"} if settled else {}),
        "instructions": round((t3 - t1) / 2),
        "stages": {s: round(stages[s]) for s in order},
        "answer": a3,
        "same_answer_1_and_3_plans": a1 == a3,
    }


def table(rows):
    cols = list(rows[0]["stages"].keys())
    head = "| N | K | mode | M instr / plan | " + " | ".join(cols) + " |"
    sep = "|" + "---|" * (4 + len(cols))
    lines = [head, sep]
    for r in rows:
        st = " | ".join(f"{r['stages'][c] / 1e6:.1f}" for c in cols)
        lines.append(
            f"| {r['n']} | {r['k']} | {r['mode']}"
            + (f" (prune {r['prune_mass']:g})" if "prune_mass" in r else "")
            + (" (settled)" if "lbp_stop" in r else "")
            + f" | {r['instructions'] / 1e6:.1f} | {st} |"
        )
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, action="append", help="actors (repeatable)")
    ap.add_argument("--k", type=int, action="append", help="samples (repeatable)")
    ap.add_argument("--mode", action="append", choices=["reactive", "nonreactive"])
    ap.add_argument("--out", help="write OUT.json and OUT.md")
    ap.add_argument(
        "--prune",
        type=float,
        action="append",
        help="also count approximate mode with this prune_mass (repeatable)",
    )
    ap.add_argument(
        "--settled",
        action="store_true",
        help="also count every configuration with the settled LBP stop (lbp_stop)",
    )
    ap.add_argument(
        "--weights",
        default="weights/handset.json",
        help="weights file to plan with (default weights/handset.json, the terms the "
        "dd73d62 comparison is made on); 'builtin' plans with the engine's built-in "
        "weights (weights/learned.json)",
    )
    ap.add_argument("--no-build", action="store_true", help="use the built plan_count")
    ap.add_argument("--jobs", type=int, default=2, help="callgrind runs at once")
    a = ap.parse_args()
    if a.weights != "builtin":
        WEIGHTS_ENV["PLAN_COUNT_WEIGHTS"] = os.path.join(ROOT, a.weights)
    if not ensure_valgrind():
        return 0
    if not a.no_build:
        subprocess.run(
            ["cargo", "build", "--release", "-p", "rp-bench", "--bin", "plan_count"],
            cwd=ROOT,
            check=True,
        )
    configs = [
        (n, k, m, pr, st)
        for n in (a.n or [8, 32, 64])
        for k in (a.k or [50, 100])
        for m in (a.mode or ["reactive", "nonreactive"])
        for pr in [0.0] + (a.prune or [])
        for st in [False] + ([True] if a.settled else [])
    ]
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(a.jobs) as ex:
        rows = list(ex.map(lambda c: row(c[0], c[1], c[2], tmp, c[3], c[4]), configs))
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    doc = {
        "command": " ".join(["python3", "benches/instructions.py"] + sys.argv[1:]),
        "commit": commit,
        "scene": "highway_scene(N, 1), T = 30, 1 thread",
        "weights": a.weights,
        "rows": rows,
    }
    md = table(rows)
    print(md)
    for r in rows:
        if not r["same_answer_1_and_3_plans"]:
            print(f"warning: answers differ between runs: {r}", file=sys.stderr)
    if a.out:
        with open(a.out + ".json", "w") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
        with open(a.out + ".md", "w") as f:
            f.write(
                f"Instructions per plan (millions; callgrind, commit {commit}, "
                f"`{doc['command']}`; {doc['scene']}; weights {a.weights}):\n\n{md}\n"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
