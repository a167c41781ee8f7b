"""How much exact work the interaction energies of a scene need, from a
`plannerd explain` dump: kept edges, (a, b, t) triples with centres within
reach and within touching distance, the non-zero fraction of the kept
K x K energy matrices and the bytes of factors LBP stores densely.

    cargo run --release -p rp-bench --bin bench_scene -- 32 > /tmp/s32.json
    ./target/release/plannerd explain --scene /tmp/s32.json --dump /tmp/x32.json
    python3 benches/near_triples.py /tmp/x32.json      # needs numpy
"""

import json
import sys

import numpy as np


def main(path: str) -> None:
    d = json.load(open(path))
    d_safe = d["params"]["d_safe"]
    nodes = d["nodes"]
    xy = [np.array(n["samples"], dtype=np.float32)[..., :2] for n in nodes]  # K, T, 2
    r = [0.5 * np.hypot(n["length"], n["width"]) for n in nodes]
    near = touch = nonzero = entries = dense_bytes = 0
    for e in d["edges"]:
        i, j = e["i"], e["j"]
        dist = np.sqrt(((xy[i][:, None] - xy[j][None]) ** 2).sum(-1))  # K, K, T
        reach = max(d_safe + max(r[i], r[j]), r[i] + r[j])
        near += int((dist < reach).sum())
        touch += int((dist < r[i] + r[j]).sum())
        m = np.array(e["energy"])
        nonzero += int((m > 0).sum())
        entries += m.size
        # The engine stores an edge densely (f32) unless min E = 0 and at
        # most 1/16 of its entries are non-zero (lbp::SparseFactors).
        if not (m.min() == 0 and (m > 0).sum() * 16 <= m.size):
            dense_bytes += 4 * m.size
    n = len(nodes) - 1
    print(f"kept edges {len(d['edges'])} of {n * (n + 1) // 2}")
    print(f"near triples {near / 1e6:.2f} M, touching {touch / 1e6:.2f} M")
    print(f"non-zero entries {nonzero / 1e6:.2f} M ({100 * nonzero / max(entries, 1):.0f} %)")
    print(f"dense factors {dense_bytes / 1e6:.1f} MB (read by every LBP sweep)")


if __name__ == "__main__":
    main(sys.argv[1])
