# EXPERIMENT, LOST (not shipped; docs/lab_notes.md, "Hold-phase study"). DAgger round 3's closed-loop
# samples, rolled out WITH the runtime reference envelope
# (config/runtime/reforce_default.yaml, not in the paper). Rounds 1 and 2 rolled the bare policy
# out; the shipped runtime runs it inside the envelope, whose states (a command held near q*, no
# catch-up rush) the policy never saw. Same expert as round 1, episodes and perturbations drawn
# with seed 3. The checkpoint is round 2's with the runtime settings written into it:
#   reforce runtime-settings runs/dagger_round_2/tracker.pt --config config/runtime/reforce_default.yaml \
#       --out runs/dagger_round_2/tracker_envelope.pt
#   reforce closed-loop-samples --config config/recipes/experiments/dagger_round_3_envelope_rollouts.yaml --workers 2
extends: ../default_model/dagger_round_1_rollouts.yaml
description: DAgger round 3 rollouts of the round 2 tracker inside the reference envelope
checkpoint: runs/dagger_round_2/tracker_envelope.pt
out: data/closed_loop/dagger_round_3_envelope.npz
closed_loop:
  seed: 3
