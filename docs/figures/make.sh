#!/bin/sh
# Regenerates the figures of docs/guide/scene.md and docs/results/pictures.md.
# Run from anywhere; paths are taken from the repository root.
#
#   docs/figures/make.sh            # every figure (the evaluation takes minutes)
#   SKIP_EVAL=1 docs/figures/make.sh  # redraw the chart from the committed CSV
#
# Needs python3 (standard library only) and the simulator binary: build it
# with `cargo build --release -p rp-sim`, or point PLANNER_SIM at one.
#
# Which tool makes which file:
#   scene-merge-edges.svg     docs/figures/scene_svg.py from examples/scenes/map_merge_edges.json
#   scene-turn-oncoming.svg   planner-sim scene --set map --scenario map-turn-oncoming,
#                             drawn by docs/figures/scene_svg.py
#   scene-every-object.svg    docs/figures/scene_svg.py from the "scene with every
#                             object" example in docs/guide/scene.md
#   render-map-merge-edges.svg  planner-sim render --set map --scenario map-merge-edges
#                             --seed 0 --variant reactive --times 0,4,8,12
#   map-val-summary.csv       planner-sim eval --set map --split val
#                             --variants reactive,nonreactive,baseline (its summary.csv)
#   results-map-val.svg       docs/figures/results_chart.py from map-val-summary.csv
set -eu

root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
fig=docs/figures
sim=${PLANNER_SIM:-target/release/planner-sim}
if [ ! -x "$sim" ]; then
    echo "make.sh: no simulator at $sim; run 'cargo build --release -p rp-sim' or set PLANNER_SIM" >&2
    exit 1
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# (a) Labelled scenes, drawn from scene JSON files.
python3 $fig/scene_svg.py examples/scenes/map_merge_edges.json $fig/scene-merge-edges.svg \
    --view=-45,85,-13,5 --scale 7 --title "examples/scenes/map_merge_edges.json"

"$sim" scene --set map --scenario map-turn-oncoming > "$tmp/turn-oncoming.json"
python3 $fig/scene_svg.py "$tmp/turn-oncoming.json" $fig/scene-turn-oncoming.svg \
    --view=-40,16,-62,24 --scale 7 \
    --title "planner-sim scene --set map --scenario map-turn-oncoming"

python3 - docs/guide/scene.md "$tmp/every-object.json" <<'EOF'
import sys
text = open(sys.argv[1]).read()
part = text.split("## A scene with every object", 1)[1]
block = part.split("```json\n", 1)[1].split("```", 1)[0]
open(sys.argv[2], "w").write(block)
EOF
python3 $fig/scene_svg.py "$tmp/every-object.json" $fig/scene-every-object.svg \
    --view=-44,62,-32,6 --scale 7 --title "docs/guide/scene.md: a scene with every object"

# (b) An episode strip of the simulator.
"$sim" render --set map --scenario map-merge-edges --seed 0 --variant reactive \
    --times 0,4,8,12 --out $fig/render-map-merge-edges.svg --quiet

# (c) Closed-loop results on the map templates' validation split.
if [ "${SKIP_EVAL:-0}" != 1 ]; then
    "$sim" eval --set map --split val --variants reactive,nonreactive,baseline \
        --out "$tmp/eval" --quiet > "$tmp/eval.txt"
    cat "$tmp/eval.txt"
    cp "$tmp/eval/summary.csv" $fig/map-val-summary.csv
fi
python3 $fig/results_chart.py $fig/map-val-summary.csv $fig/results-map-val.svg \
    --title "planner-sim eval --set map --split val: success and collisions per template"

echo "figures written to $fig/"
