sensor_type: gnss
rate_hz: 10
lever_arm_m: [-0.05, 0, 0.15]
antenna_baseline_m: 1
