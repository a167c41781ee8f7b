#!/bin/sh
# Records the training data and fits the shipped weights, weights/learned.json
# (the engine's built-in defaults): `sh train/learn.sh [OUT.json]`, from the
# repository root. Under 30 minutes on two shared cores (docs/history/learning.md).
# The ego is driven with the hand-set weights and the fit starts from them,
# so the result does not depend on what the build has built in; the
# recorded egos plan at λ_c 12 (not the hand-set file's 16), and the
# fitted file carries λ_c 12, chosen for it in closed loop
# (docs/history/learning.md).
set -e
OUT=${1:-weights/learned.json}
cargo build --release -p rp-sim -p rp-train
S=target/release/planner-sim
T=target/release/planner-train
for x in "classic 10000..10300 train" "map 11000..11200 train" \
         "classic 20000..20060 heldout" "map 21000..21040 heldout" \
         "classic 30000..30100 eval" "map 31000..31060 eval"; do
  set -- $x
  $S record --set "$1" --seeds "$2" --out "rec/$3" --weights weights/handset.json --lambda-c 12 --quiet
done
# Held at their hand-set values: the ego's weights and w_s (the planner's own
# costs), the "who reacts to whom" features (0), and the vehicles' lane terms
# `deviation` and `out_of_lane` (fitted, they let predicted reactions leave
# their lane: planner/tests/map.rs, predicted_reactions_stay_in_their_lane).
FR=ego.,interaction.w_s,interaction.collision_,interaction.safety_,interaction.conflict_time,interaction.closing_speed
FR=$FR,vehicle.out_of_lane,cyclist.out_of_lane,vehicle.deviation,cyclist.deviation
$T fit --data rec/train --heldout rec/heldout --init weights/handset.json --every 12 --epochs 2 \
       --plan-gamma 100 --lambda-c 12 --freeze "$FR" --out "$OUT" --curve docs/learning/loss-ignore.svg
