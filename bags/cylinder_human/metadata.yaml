rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 2255555556
  files:
  - duration:
      nanoseconds: 2255555556
    message_count: 430
    path: cylinder_human.mcap
    starting_time:
      nanoseconds_since_epoch: 1797379200000000000
  message_count: 430
  relative_file_paths:
  - cylinder_human.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797379200000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 204
    topic_metadata:
      name: /manus/skeleton
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: best_effort
      serialization_format: cdr
      type: geometry_msgs/msg/PoseArray
      type_description_hash: 
        RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0
  - message_count: 226
    topic_metadata:
      name: /human/fsr_counts
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: best_effort
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  version: 9
