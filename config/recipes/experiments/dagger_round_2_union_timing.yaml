# EXPERIMENT (session 25; not shipped): the shipped recipe's stage 5 (the shipped model's stage, seed 1) on the
# union of data/sim_v3 and data/sim_v3_wide_timing, with both rounds' rollouts on both.
#   reforce train --config config/recipes/experiments/dagger_round_2_union_timing.yaml
extends: ../default_model/dagger_round_2.yaml
description: DAgger round 2 on data/sim_v3 + data/sim_v3_wide_timing (experiment)
data: [data/sim_v3, data/sim_v3_wide_timing]
out: runs/dagger_round_2_union_timing
train:
  closed_loop_samples: [data/closed_loop/dagger_round_1_union_timing_in_range.npz,
                        data/closed_loop/dagger_round_1_union_timing_wide.npz,
                        data/closed_loop/dagger_round_2_union_timing_in_range.npz,
                        data/closed_loop/dagger_round_2_union_timing_wide.npz]
