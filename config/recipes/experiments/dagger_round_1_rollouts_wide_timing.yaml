# EXPERIMENT (session 24; not shipped): the shipped recipe's stage 2 on the wider-timing training set
# (config/datasets/train_wide_timing.yaml), rolling out behaviour_cloning_wide_timing's tracker.
#   reforce closed-loop-samples --config config/recipes/experiments/dagger_round_1_rollouts_wide_timing.yaml --workers 2
extends: ../default_model/dagger_round_1_rollouts.yaml
description: DAgger round 1 rollouts on data/sim_v3_wide_timing (experiment)
data: data/sim_v3_wide_timing
checkpoint: runs/behaviour_cloning_wide_timing/tracker.pt
out: data/closed_loop/dagger_round_1_wide_timing.npz
