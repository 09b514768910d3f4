#!/usr/bin/env bash
# Re-create models/reforce_default.pt from nothing: the dataset, behaviour cloning, then two
# DAgger rounds (docs/RESULTS.md, "How the shipped model was made and chosen"). About 25 minutes
# on 2 cores once the dataset exists (gen-data adds about 15).
# Each step is skipped when its output exists, so a killed run continues where it stopped.
# Usage: scripts/reproduce_default_model.sh [DATA_DIR] [RUNS_DIR] [CLOSED_LOOP_DIR]
# REFORCE="python -m reforce_ros.cli" (any command) runs another installation instead of .venv's.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${REFORCE:-}" ]; then
  make setup
  REFORCE=.venv/bin/reforce
fi
DATA=${1:-data/sim_v3}
RUNS=${2:-runs}
LOOPS=${3:-data/closed_loop}
mkdir -p "$RUNS" "$LOOPS"

# Sample augmentations and training flags shared by every stage (all chosen on the val split).
FLAGS=(--stall-offset 0.2 --mixture 0.5,0.4,0.1 --force-dropout 0 --force-response-labels
       --force-offset-prob 0.2 --force-offset-max 10 --held-demos-only --label-timing response)

train() {  # train OUT [extra flags...]: one training run, skipped when OUT/tracker.pt exists
  local out=$1; shift
  [ -f "$out/tracker.pt" ] || $REFORCE train --data "$DATA" --out "$out" "${FLAGS[@]}" "$@" \
    $([ -d "$out/checkpoints" ] && echo --resume)
}

rollouts() {  # rollouts CHECKPOINT OUT EPISODES SEED: one DAgger round's closed-loop samples
  # The expert: the re-created demonstrator with twice its force gain (four times while the force
  # exceeds the target), regulating toward the rollout's force reference (so rollouts of
  # demonstrations that dropped their object stay in), and allowed to move a finger by up to the
  # tracker's own bound per step, 0.088 rad, instead of the demonstrator's 0.02.
  [ -f "$2" ] || $REFORCE closed-loop-samples --data "$DATA" --checkpoint "$1" --out "$2" \
    --episodes "$3" --seed "$4" --workers 2 --label-timing response \
    --expert-gain-scale 2 --expert-excess-gain-scale 4 --expert-max-step 0.088 --expert-force-target reference
}

$REFORCE gen-data --episodes 6000 --out "$DATA" --workers 2 --seed 0

train "$RUNS/r1_bc"                                                # behaviour cloning
rollouts "$RUNS/r1_bc/tracker.pt" "$LOOPS/m9_1.npz" 1500 1
train "$RUNS/m9_r2" --lr-schedule cosine --closed-loop-samples "$LOOPS/m9_1.npz"
rollouts "$RUNS/m9_r2/tracker.pt" "$LOOPS/m9_2.npz" 1500 2
# The last stage was trained with seeds 0 and 1 and the better on the validation split ships (seed 1).
train "$RUNS/m9_r3_seed1" --seed 1 --lr-schedule cosine --closed-loop-fraction 0.4 \
  --closed-loop-samples "$LOOPS/m9_1.npz" "$LOOPS/m9_2.npz"
echo "done: $RUNS/m9_r3_seed1/tracker.pt (copy it to models/reforce_default.pt to ship it)"
