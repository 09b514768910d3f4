# EXPERIMENT (session 25; not shipped): the shipped recipe's stage 3 on the union of data/sim_v3 and
# data/sim_v3_wide_timing, with round 1's rollouts on both.
#   reforce train --config config/recipes/experiments/dagger_round_1_union_timing.yaml
extends: ../default_model/dagger_round_1.yaml
description: DAgger round 1 on data/sim_v3 + data/sim_v3_wide_timing (experiment)
data: [data/sim_v3, data/sim_v3_wide_timing]
out: runs/dagger_round_1_union_timing
train:
  closed_loop_samples: [data/closed_loop/dagger_round_1_union_timing_in_range.npz,
                        data/closed_loop/dagger_round_1_union_timing_wide.npz]
