# The tongs' force cap (task threshold 3.0 N) and act_node's slow approach, chosen on the ACT tuning seeds
# (docs/act.md, "Anti-windup", "Stall limit", "Contact expected at a configuration"). One file for the graph and the evaluation
# (reforce_core.force_cap_presets); it sets every force-cap and slow-approach parameter, so it means the same after
# any node file:
#   tracker_node --ros-args --params-file config/tracker.yaml --params-file config/force_cap/tongs.yaml
#   act_node --ros-args --params-file config/act_server.yaml -p task:=tongs --params-file config/force_cap/tongs.yaml
#   reforce eval-learned --task tongs --compositions reforce --cap-preset tongs
# Names, units and the 0 = off conventions are the controller nodes' (config/tracker.yaml) and act_node's.
/**:
  ros__parameters:
    force_cap_n: 2.5                  # N, every finger
    cap_hold_fraction: 0.6            # above 0.6 of the cap (predicted) a finger may not close further
    cap_backoff_from_observed: true   # back off from min(last command, observed joints)
    cap_backoff_max_lag_rad: 0.0      # no limit on how far the back-off goes
    cap_lookahead_steps: 2.0          # ticks: the cap acts on the force plus this many ticks of its rise
    cap_lookahead_from_n: 0.1         # N: ... counting the rise only of a finger already in contact (session 30)
    cap_backoff_rad: 0.01             # rad per tick over the cap ...
    cap_backoff_gain_rad_per_n: 0.05  # ... plus this much per Newton over it
    cap_max_lead_rad: 0.0             # no lead limit in contact: the hinge spring needs the servo's push
    cap_lead_above_n: -1.0
    cap_contact_step_rad: 0.0
    cap_lead_hold_s: 0.0
    cap_lead_whole_hand: false
    cap_anti_windup: true             # the tracker continues from the command the cap let through
    cap_stall_lead_rad: 0.08          # rad: largest lead of a stalled finger's flexion commands; stalled = ...
    cap_stall_speed_rad: 0.005        # ... its flexion joints moved at most this since the last tick (rad),
    cap_stall_below_n: 0.1            # ... its fingertip reads under this (N) ...
    cap_stall_ref_below_n: 0.5        # ... and its F* is under this (N)
    approach_rate_rad: 0.01           # act_node: q*'s flexion closes at most this (rad per step) where contact is expected,
    approach_force_n: 0.05            # ... where the F* forecast reaches this (N) ...
    approach_preview_steps: 20        # ... within this many control steps
    approach_contact_closure_rad: [0.0, 0.0, 0.0, 2.2, 2.2]   # ... and for the ring and pinky also where their commanded
                                      # closure (flexion sum, rad) reaches this, whatever the forecast (session 28)
