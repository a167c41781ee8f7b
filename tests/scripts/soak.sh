#!/usr/bin/env bash
# Soak: a private plannerd under `planner-load rate` (8 clients x 20 Hz by
# default) for DURATION seconds; records the load report (JSON), the
# daemon's status at start and end, and its RSS and open fds every minute.
#
#   tests/scripts/soak.sh DURATION_S OUT_DIR [BIN_DIR]
#
# BIN_DIR holds plannerd and planner-load [default: target/release].
# Exit status 1 when a request was lost or mismatched, the daemon died, or
# its fds grew.
set -euo pipefail
dur=${1:?duration in seconds}
out=${2:?output directory}
bin=${3:-$(cd "$(dirname "$0")/../.." && pwd)/target/release}
clients=${SOAK_CLIENTS:-8}
hz=${SOAK_HZ:-20}
mkdir -p "$out"
export IOX2_LOG_LEVEL=${IOX2_LOG_LEVEL:-Warn}
svc="rp-soak/$$"
"$bin/plannerd" serve --service "$svc" >"$out/daemon.log" 2>&1 &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  "$bin/plannerd" status --service "$svc" --timeout-ms 200 >/dev/null 2>&1 && break
  sleep 0.1
done
sample() { # label
  local rss fds
  rss=$(awk '/^VmRSS/ {print $2}' "/proc/$pid/status")
  fds=$(ls "/proc/$pid/fd" | wc -l)
  echo "$1 $(date -u +%FT%TZ) rss_kb=$rss fds=$fds" | tee -a "$out/resources.txt"
}
: >"$out/resources.txt"
"$bin/planner-load" rate --service "$svc" --clients "$clients" --hz "$hz" \
  --duration "$dur" --json --no-progress >"$out/load.json" 2>"$out/load.log" &
load=$!
sleep 5
sample start
"$bin/plannerd" status --service "$svc" --json >"$out/status_start.json"
while kill -0 $load 2>/dev/null; do
  for _ in $(seq 60); do kill -0 $load 2>/dev/null || break; sleep 1; done
  kill -0 $pid || { echo "daemon died" >&2; exit 1; }
  sample tick
done
wait $load
sample end
"$bin/plannerd" status --service "$svc" --json >"$out/status_end.json"
python3 - "$out" <<'PY'
import json, sys, re
d = sys.argv[1]
r = json.load(open(f"{d}/load.json"))
s = r.get("stats", r)
lines = [l.split() for l in open(f"{d}/resources.txt")]
kv = lambda l: {k: int(v) for k, v in (x.split("=") for x in l[2:])}
a, b = kv(lines[0]), kv(lines[-1])
keys = ["sent", "answered", "lost", "mismatched", "rejected", "expired", "unavailable", "degraded", "errors"]
print(" ".join(f"{k}={s[k]}" for k in keys if k in s))
print(f"rss_kb start={a['rss_kb']} end={b['rss_kb']}  fds start={a['fds']} end={b['fds']}")
bad = s["lost"] or s["mismatched"] or s["errors"] or b["fds"] > a["fds"]
sys.exit(1 if bad else 0)
PY
