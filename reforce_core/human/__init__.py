"""The human side: FSR calibration and the synthetic operator (keypoints and FSR counts from an episode)."""
