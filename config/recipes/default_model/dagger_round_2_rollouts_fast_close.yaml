# Stage 4b: DAgger round 2's closed-loop samples on data/sim_v3_fast_close: round 1's tracker rolled out as
# in dagger_round_2_rollouts.yaml, drawn with seed 12.
#   reforce closed-loop-samples --config config/recipes/default_model/dagger_round_2_rollouts_fast_close.yaml --workers 2
extends: dagger_round_2_rollouts.yaml
description: DAgger round 2 rollouts of the round 1 tracker on data/sim_v3_fast_close
data: data/sim_v3_fast_close
out: data/closed_loop/dagger_round_2_fast_close.npz
closed_loop:
  seed: 12
