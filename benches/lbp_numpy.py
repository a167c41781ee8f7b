#!/usr/bin/env python3
"""Flooding sum-product LBP in NumPy on a `plannerd explain` dump, outside
the engine: per-iteration residual, the edges that keep moving, and what
happens when the edges whose sample pairs almost all collide are dropped.

    plannerd explain --scene S.json --dump /tmp/x.json
    python3 benches/lbp_numpy.py /tmp/x.json [--damping 0.5] [--iters 60]
        [--drop-colliding 0.8]                                 # needs numpy

Log-domain messages, damping in the log domain, residual = max change of a
normalised message in probability units before damping (DESIGN §3). This is
how the README's claim about the old bench scene (`bench_scene 64` as of
commit 1be8cfc) was checked: its N = 64 LBP did not converge because of
actor pairs on unavoidable collision courses (>= 80 % of sample pairs
colliding); with `--drop-colliding 0.8` (9 edges) it converges in about 20
iterations.
"""
import argparse
import json

import numpy as np


def lse(a, axis):
    m = a.max(axis=axis, keepdims=True)
    return (m + np.log(np.exp(a - m).sum(axis=axis, keepdims=True))).squeeze(axis)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dump")
    ap.add_argument("--damping", type=float, default=0.5)
    ap.add_argument("--iters", type=int, default=60)
    ap.add_argument(
        "--drop-colliding",
        type=float,
        default=None,
        help="drop edges whose fraction of colliding sample pairs (E >= gamma) is at least this",
    )
    a = ap.parse_args()
    ex = json.load(open(a.dump))
    gamma = ex["params"]["gamma"]
    k = ex["params"]["K"]
    n = len(ex["nodes"])
    unary = np.array([nd["unary"] for nd in ex["nodes"]], dtype=np.float64)
    edges = []
    for e in ex["edges"]:
        en = np.array(e["energy"], dtype=np.float64)
        edges.append((e["i"], e["j"], en, float((en >= gamma).mean())))
    print(f"{n} nodes, {len(edges)} edges, K = {k}; engine: {ex['lbp']}")
    worst = sorted(edges, key=lambda e: -e[3])[:8]
    print("most colliding edges (i, j, fraction):", [(i, j, round(f, 3)) for i, j, _, f in worst])
    if a.drop_colliding is not None:
        kept = [e for e in edges if e[3] < a.drop_colliding]
        print(f"dropped {len(edges) - len(kept)} edges with >= {a.drop_colliding} colliding")
        edges = kept
    lpsi = [-(en - en.min()) for _, _, en, _ in edges]
    msgs = np.zeros((len(edges), 2, k))  # [edge, 0: i -> j / 1: j -> i, K]
    incoming = [[] for _ in range(n)]
    for ei, (i, j, _, _) in enumerate(edges):
        incoming[j].append((ei, 0))
        incoming[i].append((ei, 1))
    last = np.zeros((len(edges),))
    for it in range(a.iters):
        tot = []
        for v in range(n):
            s = -unary[v].copy()
            for ei, d in incoming[v]:
                s += msgs[ei, d]
            tot.append(s)
        new = np.empty_like(msgs)
        for ei, (i, j, _, _) in enumerate(edges):
            m = lse((tot[i] - msgs[ei, 1])[:, None] + lpsi[ei], 0)
            new[ei, 0] = m - lse(m, 0)
            m = lse((tot[j] - msgs[ei, 0])[None, :] + lpsi[ei], 1)
            new[ei, 1] = m - lse(m, 0)
        r = np.abs(np.exp(new) - np.exp(msgs)).max(axis=2).max(axis=1)
        msgs = a.damping * msgs + (1 - a.damping) * new
        msgs -= lse(msgs, 2)[..., None]
        if it >= a.iters - 10:
            last = np.maximum(last, r)
        if it % 10 == 0 or it == a.iters - 1:
            print(f"iteration {it:3}: residual {r.max():.2e}, edges above 1e-3: {(r > 1e-3).sum()}")
    order = np.argsort(-last)[:8]
    print("edges moving most over the last 10 iterations (i, j, residual, colliding fraction):")
    for ei in order:
        i, j, _, f = edges[ei]
        print(f"  ({i}, {j}) {last[ei]:.3f} {f:.3f}")


if __name__ == "__main__":
    main()
