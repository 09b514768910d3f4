# Parameters of admittance_node (node name: admittance). Load with
#   admittance_node --ros-args --params-file config/admittance.yaml
admittance:
  ros__parameters:
    hand: xhand_right
    gains_file: ""                    # admittance gains JSON; "" = models/admittance_gains.json or built-in
    rate_hz: 100.0
    staleness_timeout_s: 0.25
    max_step_rad: 0.088
    cap_backoff_rad: 0.01             # rad per tick of flexion back-off above the cap
    tick_on_force: false              # true: event-driven, one step per driver sample (joint states + forces),
                                      #   command stamped with the sample's stamp (teleoperation: see docs/teleoperation.md)
    revise_on_reference: false        # true: a reference arriving after this period's step redoes that step with it
