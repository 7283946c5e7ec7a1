sensor_type: imu
rate_hz: 200
gyroscope_noise_density: 0.00017
gyroscope_random_walk: 2e-05
accelerometer_noise_density: 0.002
accelerometer_random_walk: 0.003
T_BS:
  rows: 4
  cols: 4
  data: [1, 0, 0, 0, 
         0, 1, 0, 0, 
         0, 0, 1, 0, 
         0, 0, 0, 1]
