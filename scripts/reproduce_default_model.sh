#!/usr/bin/env bash
# Re-create models/reforce_default.pt from nothing: the two datasets, behaviour cloning, then two DAgger
# rounds, each rolled out on both datasets. Every setting lives in the recipe files of
# config/recipes/default_model/; this script only runs them in order. About 16 minutes on 2 cores once the
# datasets exist (gen-data adds 5-15 minutes each); on 25 Dec it made models/reforce_default.pt bit for bit.
# Each stage is skipped when its output exists (a training run cut off is resumed), so a killed run
# continues where it stopped.
# Usage: scripts/reproduce_default_model.sh
# REFORCE="python -m reforce_ros.cli" PYTHON=python (any installation) skips `make setup` and uses it.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${REFORCE:-}" ]; then
  make setup
  REFORCE=.venv/bin/reforce
fi
PYTHON=${PYTHON:-.venv/bin/python}
RECIPES=config/recipes/default_model
WORKERS=2

output_of() {  # output_of RECIPE: the recipe's out (its extends included)
  $PYTHON -c 'import sys; from reforce_core.recipes import load_recipe; print(load_recipe(sys.argv[1])["out"])' "$1"
}

train() {  # train RECIPE: one training run
  local out; out=$(output_of "$1")
  [ -f "$out/tracker.pt" ] || $REFORCE train --config "$1" $([ -d "$out/checkpoints" ] && echo --resume)
}

rollouts() {  # rollouts RECIPE: one DAgger round's closed-loop samples
  local out; out=$(output_of "$1")
  [ -f "$out" ] || $REFORCE closed-loop-samples --config "$1" --workers "$WORKERS"
}

$REFORCE gen-data --episodes 6000 --out data/sim_v3 --workers "$WORKERS" --seed 0   # the dataset (force-safe demonstrations)
$REFORCE gen-data --episodes 6000 --out data/sim_v3_fast_close --workers "$WORKERS" --seed 0 \
    --config config/datasets/train_fast_close.yaml                                  # the same, closing in 0.10-1.0 s

train    "$RECIPES/behaviour_cloning.yaml"
rollouts "$RECIPES/dagger_round_1_rollouts.yaml"
rollouts "$RECIPES/dagger_round_1_rollouts_fast_close.yaml"
train    "$RECIPES/dagger_round_1.yaml"
rollouts "$RECIPES/dagger_round_2_rollouts.yaml"
rollouts "$RECIPES/dagger_round_2_rollouts_fast_close.yaml"
train    "$RECIPES/dagger_round_2.yaml"
final="$(output_of "$RECIPES/dagger_round_2.yaml")/tracker.pt"
$REFORCE runtime-settings "$final" --config config/runtime/reforce_default.yaml   # the shipped safety layers
echo "done: $final (copy it to models/reforce_default.pt to ship it)"
