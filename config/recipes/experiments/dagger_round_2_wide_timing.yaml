# EXPERIMENT (session 24; not shipped): the shipped recipe's stage 5 (the shipped model's stage, seed 1) on the wider-timing training set.
#   reforce train --config config/recipes/experiments/dagger_round_2_wide_timing.yaml
extends: ../default_model/dagger_round_2.yaml
description: DAgger round 2 on data/sim_v3_wide_timing (experiment)
data: data/sim_v3_wide_timing
out: runs/dagger_round_2_wide_timing
train:
  closed_loop_samples: [data/closed_loop/dagger_round_1_wide_timing.npz, data/closed_loop/dagger_round_2_wide_timing.npz]
