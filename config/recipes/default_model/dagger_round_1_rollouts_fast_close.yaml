# Stage 2b: DAgger round 1's closed-loop samples on the second training dataset, data/sim_v3_fast_close:
# the behaviour-cloning tracker rolled out as in dagger_round_1_rollouts.yaml (same expert, 1500 training
# episodes), drawn with seed 11 so they are other scenes of the plan the two datasets share.
#   reforce closed-loop-samples --config config/recipes/default_model/dagger_round_1_rollouts_fast_close.yaml --workers 2
extends: dagger_round_1_rollouts.yaml
description: DAgger round 1 rollouts of the behaviour-cloning tracker on data/sim_v3_fast_close
data: data/sim_v3_fast_close
out: data/closed_loop/dagger_round_1_fast_close.npz
closed_loop:
  seed: 11
