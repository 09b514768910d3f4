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
    tick_on_force: false              # true: event-driven, one step per driver sample (joint states + forces),
                                      #   command stamped with the sample's stamp (teleoperation: see docs/teleoperation.md)
    revise_on_reference: false        # true: a reference arriving after this period's step redoes that step with it
