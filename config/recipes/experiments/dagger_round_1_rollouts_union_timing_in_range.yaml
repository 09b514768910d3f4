# EXPERIMENT (session 25; not shipped): the shipped recipe's DAgger round 1 rollouts in the union-timing chain
# (behaviour_cloning_union_timing.yaml), on data/sim_v3's training split; the round's training run uses these
# samples and the same rollouts on the other dataset of the union.
#   reforce closed-loop-samples --config config/recipes/experiments/dagger_round_1_rollouts_union_timing_in_range.yaml --workers 2
extends: ../default_model/dagger_round_1_rollouts.yaml
description: DAgger round 1 rollouts on data/sim_v3 (union-timing experiment)
data: data/sim_v3
checkpoint: runs/behaviour_cloning_union_timing/tracker.pt
out: data/closed_loop/dagger_round_1_union_timing_in_range.npz
