# EXPERIMENT, LOST (docs/lab_notes.md, "A ceiling that looks ahead", session 16). The same round with the
# shipped weights and no runtime settings (the bare policy), seed 4. The checkpoint:
#   printf 'force_guard: null\nreference_envelope: null\n' > runs/off.yaml
#   reforce runtime-settings models/reforce_default.pt --config runs/off.yaml --out runs/shipped_bare.pt
#   reforce closed-loop-samples --config config/recipes/experiments/shipped_round_bare_rollouts.yaml --workers 2
extends: shipped_round_envelope_rollouts.yaml
description: a DAgger round of the shipped weights without the envelope, on data/sim_v3
checkpoint: runs/shipped_bare.pt
out: data/closed_loop/shipped_round_bare.npz
closed_loop:
  seed: 4
