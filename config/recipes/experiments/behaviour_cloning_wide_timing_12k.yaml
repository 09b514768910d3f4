# EXPERIMENT (session 24; not shipped; the 12,000-episode, 40-epoch variant): stage 1 of the shipped recipe on the wider-timing training set
# (config/datasets/train_wide_timing.yaml), to compare with runs/behaviour_cloning stage for stage.
#   reforce train --config config/recipes/experiments/behaviour_cloning_wide_timing_12k.yaml
extends: ../default_model/behaviour_cloning.yaml
description: behaviour cloning on data/sim_v3_wide_timing_12k (experiment, 12,000 episodes and 40 epochs)
data: data/sim_v3_wide_timing_12k
out: runs/behaviour_cloning_wide_timing_12k
train:
  epochs: 40
