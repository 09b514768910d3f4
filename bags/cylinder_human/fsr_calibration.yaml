fsr_calibration:
  model: F = gain_n * (c / (full_scale_counts - c)) ** exponent + offset_n
  finger_names:
  - thumb
  - index
  - middle
  - ring
  - pinky
  fingers:
    thumb:
      gain_n: 1.018535100907492
      exponent: 0.9809481254206668
      offset_n: 0.013764027758085587
      full_scale_counts: 4096.0
      saturation_counts: 4050
      calibrated_counts:
      - 0.0
      - 3253.0
      fit:
        rows: 460
        loading_rows: 221
        rms_residual_n: 0.112716
        max_residual_n: 0.211176
        hysteresis_max_n: 0.251876
        hysteresis_mean_n: 0.107974
    index:
      gain_n: 1.031760551083636
      exponent: 0.9807166966414081
      offset_n: 0.01397365721704197
      full_scale_counts: 4096.0
      saturation_counts: 4050
      calibrated_counts:
      - 0.0
      - 3244.0
      fit:
        rows: 460
        loading_rows: 221
        rms_residual_n: 0.111319
        max_residual_n: 0.212577
        hysteresis_max_n: 0.240844
        hysteresis_mean_n: 0.108251
    middle:
      gain_n: 0.968355105283026
      exponent: 0.9785834604095726
      offset_n: 0.012327015953120598
      full_scale_counts: 4096.0
      saturation_counts: 4050
      calibrated_counts:
      - 0.0
      - 3290.0
      fit:
        rows: 460
        loading_rows: 221
        rms_residual_n: 0.111892
        max_residual_n: 0.211384
        hysteresis_max_n: 0.252694
        hysteresis_mean_n: 0.10557
    ring:
      gain_n: 0.954783671116904
      exponent: 0.979294752607975
      offset_n: 0.01300083611463788
      full_scale_counts: 4096.0
      saturation_counts: 4050
      calibrated_counts:
      - 0.0
      - 3298.0
      fit:
        rows: 460
        loading_rows: 221
        rms_residual_n: 0.112504
        max_residual_n: 0.208352
        hysteresis_max_n: 0.251882
        hysteresis_mean_n: 0.105168
    pinky:
      gain_n: 1.0370540680915672
      exponent: 0.980873470676578
      offset_n: 0.014088212700722903
      full_scale_counts: 4096.0
      saturation_counts: 4050
      calibrated_counts:
      - 0.0
      - 3241.0
      fit:
        rows: 460
        loading_rows: 221
        rms_residual_n: 0.112208
        max_residual_n: 0.209901
        hysteresis_max_n: 0.246982
        hysteresis_mean_n: 0.108455
