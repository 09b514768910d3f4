# EXPERIMENT (session 24; not shipped; the 12,000-episode, 40-epoch variant): the shipped recipe's stage 3 on the wider-timing training set.
#   reforce train --config config/recipes/experiments/dagger_round_1_wide_timing_12k.yaml
extends: ../default_model/dagger_round_1.yaml
description: DAgger round 1 on data/sim_v3_wide_timing_12k (experiment, 12,000 episodes and 40 epochs)
data: data/sim_v3_wide_timing_12k
out: runs/dagger_round_1_wide_timing_12k
train:
  epochs: 40
  closed_loop_samples: [data/closed_loop/dagger_round_1_wide_timing_12k.npz]
