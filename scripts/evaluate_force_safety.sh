#!/usr/bin/env bash
# The issue-17 evaluation on the force-safe data (data/sim_v3), in order; each step is skipped when
# its output exists, so a killed run continues where it stopped. Validation first (where models and
# gains are chosen), then the held-out sets, which only report.
# Usage: scripts/evaluate_force_safety.sh [STAGE...]   stages: tune val heldout shift ablation (default all)
# REFORCE="python -m reforce_ros.cli" (any installation) skips `make setup`, as in reproduce_default_model.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${REFORCE:-}" ]; then
  make setup
  REFORCE=.venv/bin/reforce
fi
DATA=data/sim_v3
OUT=runs/force_safety
WORKERS=${WORKERS:-2}
SHIPPED=runs/dagger_round_2/tracker.pt        # the reproduction script's last stage
PAPER=runs/paper_recipe/tracker.pt            # `reforce train`'s defaults: the paper's recipe
GAINS=$OUT/admittance_tuning.json
STAGES=${*:-tune val heldout shift ablation}
mkdir -p "$OUT"
has() { [[ " $STAGES " == *" $1 "* ]]; }

# The paper-recipe row (item 4): reforce train's defaults on the same data.
[ -f "$PAPER" ] || $REFORCE train --data "$DATA" --out runs/paper_recipe $([ -d runs/paper_recipe/checkpoints ] && echo --resume)

if has tune; then   # item 3: admittance re-tuned on validation, 35 candidates x 160 episodes
  [ -f "$GAINS" ] || $REFORCE tune-admittance --data "$DATA" --split val --episodes 160 --trials 34 \
    --workers "$WORKERS" --out "$GAINS"
fi

if has val; then    # selection: every candidate on the same 320 validation episodes, with the onset curves
  [ -f "$OUT/val320_baselines.json" ] || $REFORCE eval --data "$DATA" --split val --episodes 320 --suite default \
    --controllers replay,admittance --admittance-gains "$GAINS" --workers "$WORKERS" \
    --json "$OUT/val320_baselines.json" --onset-plot "$OUT/val320_onset_baselines.png"
  for ckpt in models/reforce_default.pt "$SHIPPED" "$PAPER"; do
    name=$(echo "$ckpt" | tr '/.' '__')
    [ -f "$OUT/val320_$name.json" ] || $REFORCE eval --data "$DATA" --split val --episodes 320 --suite default \
      --controllers replay,admittance,reforce --admittance-gains "$GAINS" --checkpoint "$ckpt" --workers "$WORKERS" \
      --json "$OUT/val320_$name.json" --onset-plot "$OUT/val320_onset_$name.png" --plots "$OUT/val320_plots_$name"
  done
fi

if has heldout; then   # item 6: a held-out set of its own (seed 1, every family in test), reported only
  $REFORCE gen-data --episodes 2000 --out data/heldout_v3 --workers "$WORKERS" --seed 1 \
    --config config/datasets/heldout_test.yaml
  for ckpt in models/reforce_default.pt "$PAPER"; do
    name=$(echo "$ckpt" | tr '/.' '__')
    [ -f "$OUT/heldout2000_$name.json" ] || $REFORCE eval --data data/heldout_v3 --split test --episodes 2000 \
      --suite default --controllers replay,admittance,reforce --admittance-gains "$GAINS" --checkpoint "$ckpt" \
      --workers "$WORKERS" --json "$OUT/heldout2000_$name.json" --plots "$OUT/heldout2000_plots_$name" \
      --onset-plot "$OUT/heldout2000_onset_$name.png"
  done
fi

if has shift; then     # item 8: the shift suite, 200 episodes per set
  [ -f docs/results/shift_suite.json ] || $REFORCE shift-suite --out data/shift --episodes 200 \
    --admittance-gains "$GAINS" --workers "$WORKERS" --json docs/results/shift_suite.json
fi

if has ablation; then  # item 5: the full Table 3 at the paper's schedule; resumable cell by cell
  $REFORCE ablation --data "$DATA" --eval-data data/heldout_v3 --out runs/ablation_table3 --epochs 20 --steps-per-epoch 500 \
    --episodes 2000 --split test --suite nominal --workers "$WORKERS" --table-json docs/results/ablation_table3.json \
    ${MAX_CELLS:+--max-cells $MAX_CELLS}
fi
