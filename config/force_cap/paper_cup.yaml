# The paper cup's force cap (task threshold 1.0 N), chosen on the ACT tuning seeds (docs/act.md, "Force cap"; the
# whole-hand gate and the 0.02 rad contact step since session 26, "Whole-hand gate").
# One file for the graph and the evaluation (reforce_core.force_cap_presets); it sets every force-cap and
# slow-approach parameter, so it means the same after any node file:
#   tracker_node --ros-args --params-file config/tracker.yaml --params-file config/force_cap/paper_cup.yaml
#   act_node --ros-args --params-file config/act_server.yaml --params-file config/force_cap/paper_cup.yaml
#   reforce eval-learned --task paper_cup --compositions reforce --cap-preset paper_cup
# Names, units and the 0 = off conventions are the controller nodes' (config/tracker.yaml) and act_node's.
/**:
  ros__parameters:
    force_cap_n: 0.8                  # N, every finger
    cap_hold_fraction: 0.6            # above 0.6 of the cap (predicted) a finger may not close further
    cap_backoff_from_observed: true   # back off from min(last command, observed joints)
    cap_backoff_max_lag_rad: 0.03     # rad: over the cap, no flexion command more than this below its joint
    cap_lookahead_steps: 2.0          # ticks: the cap acts on the force plus this many ticks of its rise
    cap_lookahead_from_n: 0.0         # every rise counts
    cap_backoff_rad: 0.01             # rad per tick over the cap ...
    cap_backoff_gain_rad_per_n: 0.05  # ... plus this much per Newton over it
    cap_max_lead_rad: 0.03            # rad: largest lead of a flexion command over its joint, for a finger ...
    cap_lead_above_n: 0.05            # ... whose measured force or F* is above this (N): in contact
    cap_contact_step_rad: 0.02        # rad per tick: largest closing step of a finger under the gate
    cap_lead_hold_s: 0.0              # s: no hold of the contact gate
    cap_lead_whole_hand: true         # one finger in contact puts every finger under the gate
    cap_anti_windup: false
    cap_stall_lead_rad: 0.0           # stall limit off
    cap_stall_speed_rad: 0.005
    cap_stall_below_n: 0.1
    cap_stall_ref_below_n: 0.0
    approach_rate_rad: 0.0            # act_node: slow approach off
    approach_force_n: 0.05
    approach_preview_steps: 20
    approach_contact_closure_rad: [0.0, 0.0, 0.0, 0.0, 0.0]   # no finger expects contact by its configuration
