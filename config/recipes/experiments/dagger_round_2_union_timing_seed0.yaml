# EXPERIMENT (session 25; not shipped): dagger_round_2_union_timing.yaml with training seed 0, the shipped
# recipe's second seed of its last stage (the better of the two on validation is chosen).
#   reforce train --config config/recipes/experiments/dagger_round_2_union_timing_seed0.yaml
extends: dagger_round_2_union_timing.yaml
description: DAgger round 2 on data/sim_v3 + data/sim_v3_wide_timing, seed 0 (experiment)
out: runs/dagger_round_2_union_timing_seed0
train:
  seed: 0
