# EXPERIMENT (session 25; not shipped): the shipped recipe's DAgger round 2 rollouts in the union-timing chain
# (behaviour_cloning_union_timing.yaml), on data/sim_v3_wide_timing's training split; the round's training run uses these
# samples and the same rollouts on the other dataset of the union.
#   reforce closed-loop-samples --config config/recipes/experiments/dagger_round_2_rollouts_union_timing_wide.yaml --workers 2
extends: ../default_model/dagger_round_2_rollouts.yaml
description: DAgger round 2 rollouts on data/sim_v3_wide_timing (union-timing experiment)
data: data/sim_v3_wide_timing
checkpoint: runs/dagger_round_1_union_timing/tracker.pt
out: data/closed_loop/dagger_round_2_union_timing_wide.npz
closed_loop:
  seed: 12      # other episodes of the shared scene plan than the in-range rollouts' seed 2
