# EXPERIMENT (session 24; not shipped; the 12,000-episode, 40-epoch variant): the shipped recipe's stage 2 on the wider-timing training set
# (config/datasets/train_wide_timing.yaml), rolling out behaviour_cloning_wide_timing's tracker.
#   reforce closed-loop-samples --config config/recipes/experiments/dagger_round_1_rollouts_wide_timing_12k.yaml --workers 2
extends: ../default_model/dagger_round_1_rollouts.yaml
description: DAgger round 1 rollouts on data/sim_v3_wide_timing_12k (experiment, 12,000 episodes)
data: data/sim_v3_wide_timing_12k
checkpoint: runs/behaviour_cloning_wide_timing_12k/tracker.pt
out: data/closed_loop/dagger_round_1_wide_timing_12k.npz
