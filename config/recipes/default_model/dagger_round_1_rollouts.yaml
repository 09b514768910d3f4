# Stage 2: DAgger round 1's closed-loop samples. The behaviour-cloning tracker is rolled out on
# 1500 training episodes (default perturbation suite) and every state it visits is labelled by the
# re-created demonstrator. The expert has twice the demonstrator's force gain (four times while the
# force exceeds the target), regulates toward the rollout's force reference (so rollouts of
# demonstrations that dropped their object stay in) and may move a finger by up to the tracker's own
# bound, 0.088 rad per step, instead of the demonstrator's 0.02. The label timing comes from the
# checkpoint.
#   reforce closed-loop-samples --config config/recipes/default_model/dagger_round_1_rollouts.yaml --workers 2
description: DAgger round 1 rollouts of the behaviour-cloning tracker
data: data/sim_v3
checkpoint: runs/behaviour_cloning/tracker.pt
out: data/closed_loop/dagger_round_1.npz
closed_loop:
  episodes: 1500
  seed: 1
  suite: default
  expert:
    gain_scale: 2.0
    excess_gain_scale: 4.0
    max_step_rad: 0.088
    force_target: reference
