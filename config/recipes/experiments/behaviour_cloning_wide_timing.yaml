# EXPERIMENT (session 24; not shipped): stage 1 of the shipped recipe on the wider-timing training set
# (config/datasets/train_wide_timing.yaml), to compare with runs/behaviour_cloning stage for stage.
#   reforce train --config config/recipes/experiments/behaviour_cloning_wide_timing.yaml
extends: ../default_model/behaviour_cloning.yaml
description: behaviour cloning on data/sim_v3_wide_timing (experiment)
data: data/sim_v3_wide_timing
out: runs/behaviour_cloning_wide_timing
