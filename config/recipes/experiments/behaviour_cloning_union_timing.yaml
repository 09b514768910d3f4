# EXPERIMENT (session 25; not shipped): stage 1 of the shipped recipe on the union of data/sim_v3 and
# data/sim_v3_wide_timing (12,000 demonstrations: the shipped training set plus the same generator with
# wider contact timing, config/datasets/train_wide_timing.yaml), so the wider timing is added to the
# training distribution instead of replacing it. Compare with runs/behaviour_cloning stage for stage.
#   reforce train --config config/recipes/experiments/behaviour_cloning_union_timing.yaml
extends: ../default_model/behaviour_cloning.yaml
description: behaviour cloning on data/sim_v3 + data/sim_v3_wide_timing (experiment)
data: [data/sim_v3, data/sim_v3_wide_timing]
out: runs/behaviour_cloning_union_timing
