# Parameters of sim_driver_node (node name: sim_driver). Load with
#   sim_driver_node --ros-args --params-file config/sim_driver.yaml
sim_driver:
  ros__parameters:
    hand: xhand_right                 # hand description in models/
    scene_file: ""                    # scene.json or a bag directory holding one; "" = draw object_family
    object_family: cylinder           # cylinder | box | sphere | capsule | paper_cup (without scene_file)
    scene_seed: 0                     # seed of the drawn object (without scene_file)
    control_rate_hz: 100.0            # Hz: one simulation step + one joint_states/fingertip_force per period
    release_support_after_s: -1.0     # s after the first command; negative = the scene file's value
    apply_palm_lift: true             # the scene's palm lift (m) from the support release
    publish_clock: false              # publish /clock (sim time); run the other nodes with use_sim_time:=true
    world_frame: world                # frame_id of /xarm/wrist_target (simulation world, z up, m)
    publish_force: true               # false = a dead tactile sensor (tests the tracker's hold)
    sensor_seed: -1                   # force sensor noise seed; negative = the scene's
    real_time_factor: 1.0             # simulated s per wall s; < 1 slows the sim (a loaded machine on sim time)
    lockstep: false                   # true: hold the scene until the first command, then each step waits for the
                                      #   command answering the last measurement (reproducible runs)
    lockstep_timeout_s: 1.0           # s (wall): longest lockstep wait before stepping anyway, with a warning
    min_subscribers: 0                # hold the first step (and /clock) until both measurement topics have this
                                      #   many matched subscriptions (2: a controller and a recorder); 0: start at once
