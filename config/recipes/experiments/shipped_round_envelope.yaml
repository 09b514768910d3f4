# EXPERIMENT, LOST (docs/lab_notes.md, "A ceiling that looks ahead", session 16). Trained like the chain's
# round 2 (seed 1, cosine, 40 % closed-loop samples) on data/sim_v3's demonstrations and the shipped
# tracker's rollouts inside its envelope. Evaluated with the shipped runtime settings written into it:
#   reforce train --config config/recipes/experiments/shipped_round_envelope.yaml
#   reforce runtime-settings runs/shipped_round_envelope/tracker.pt --config config/runtime/reforce_default.yaml
# Made before session 25, on data/sim_v3 alone.
extends: ../default_model/behaviour_cloning.yaml
data: data/sim_v3
description: sim_v3 demonstrations + the shipped tracker's rollouts inside its envelope
out: runs/shipped_round_envelope
train:
  seed: 1
  lr_schedule: cosine
  closed_loop_samples: [data/closed_loop/shipped_round_envelope.npz]
  closed_loop_fraction: 0.4
