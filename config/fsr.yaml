# Parameters of fsr_node (node name: fsr_node). Load with
#   fsr_node --ros-args --params-file config/fsr.yaml -p port:=/dev/ttyACM0
# Reads the FSR line protocol (F,<seq>,<counts per finger>*XX, 115200 8N1) from a serial device.
# Out: /human/fingertip_force (Float32MultiArray, N, finger order), /human/fsr_counts (Int32MultiArray,
#      raw ADC counts), ~/saturated (UInt8MultiArray, 1 per saturated finger). Service: ~/tare (std_srvs/Trigger).
fsr_node:
  ros__parameters:
    hand: xhand_right
    port: /dev/ttyACM0                # serial device (a /dev/serial/by-id/... link is re-resolved on reconnect)
    baud: 115200
    calibration_file: ""              # YAML from `reforce calibrate-fsr`; "" = publish raw counts only
    tare_samples: 50                  # samples ~/tare averages (0.5 s at 100 Hz)
    on_saturation: clamp              # clamp: publish, saturated fingers at the saturation force | drop: no force
    reconnect_initial_s: 0.1          # s, first wait before reopening a missing device; doubles per failure
    reconnect_max_s: 5.0              # s, longest wait between reopen attempts
    read_timeout_s: 0.05              # s, serial read timeout (how often the reader checks for shutdown)
