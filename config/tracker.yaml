# Parameters of tracker_node (node name: tracker). Load with
#   tracker_node --ros-args --params-file config/tracker.yaml
tracker:
  ros__parameters:
    hand: xhand_right
    checkpoint: ""                    # ReForce checkpoint (.pt); "" = models/reforce_default.pt
    rate_hz: 100.0                    # Hz, one /xhand/joint_command per period
    staleness_timeout_s: 0.25         # s: hold the last command when an input is older
    max_step_rad: 0.088               # rad: largest per-tick change of any joint command
    # force_cap_n: 3.0                # N: one cap for every finger ...
    # force_cap_n: [1.0, 3.0, 3.0, 3.0, 3.0]   # ... or one per finger (thumb index middle ring pinky)
    cap_backoff_rad: 0.01             # rad per tick of flexion back-off above the cap
    # The force cap's other settings (reforce_core.live_loop.LiveLoopConfig; docs/act.md "Force cap"):
    cap_backoff_gain_rad_per_n: 0.0   # rad/N: extra back-off per Newton of predicted force over the cap
    cap_hold_fraction: 1.0            # above this fraction of the cap a finger may not close further (1.0: none)
    cap_backoff_from_observed: false  # back off from min(last command, observed joints)
    cap_backoff_max_lag_rad: 0.0      # rad: over the cap, no flexion command this far below its joint (0: no limit)
    cap_lookahead_steps: 0.0          # ticks: act on force + this many ticks of its rise (0: the force)
    cap_lookahead_from_n: 0.0         # N: the look-ahead counts rises only of fingers already above this (0: all)
    cap_max_lead_rad: 0.0             # rad: largest flexion lead of the command over the observed joints (0: none)
    cap_lead_above_n: -1.0            # N: lead limit only for fingers whose force or F* is above this (<0: all)
    cap_contact_step_rad: 0.0         # rad per tick: largest closing step of a finger under the lead gate (0: none)
    cap_lead_hold_s: 0.0              # s: a finger stays gated this long after its force dropped
    cap_lead_whole_hand: false        # one gated finger gates the whole hand
    cap_anti_windup: false            # the controller continues from the capped command (the tongs' setting)
    cap_stall_lead_rad: 0.0           # rad: largest flexion lead of a stalled finger (still, fingertip and F* low; 0: off)
    cap_stall_speed_rad: 0.005        # rad per tick: a finger that moved at most this is still
    cap_stall_below_n: 0.1            # N: ... with its fingertip under this
    cap_stall_ref_below_n: 0.0        # N: ... and its F* under this (0: any F*)
    # each learned-reference task's evaluated cap is a preset, config/force_cap/<task>.yaml: load it after this
    #   file (--params-file config/force_cap/tongs.yaml); reforce eval-learned --cap-preset tongs runs the same
    tick_on_force: false              # true: event-driven, one step per driver sample (joint states + forces),
                                      #   command stamped with the sample's stamp (teleoperation: see docs/teleoperation.md)
    revise_on_reference: false        # true: a reference arriving after this period's step redoes that step with it
    reference_wait_s: 0.0             # s (wall clock), with tick_on_force: a sample waits this long for the reference
                                      #   stamped at its own instant (a player on the driver's clock; lockstep: 0.1); 0: no wait
