# Every constant of the NAVSIM-compatible simulation and PDM scoring (flowr2a.sim.config.ScorerConfig),
# at NAVSIM's values (docs/scoring.md). Override any of them, e.g. sim.lane_keeping_deviation=0.7.
vehicle: {width: 2.297, front_length: 4.049, rear_length: 1.127, wheelbase: 3.089}
tracker:
  dt: 0.1
  num_steps: 40
  q_longitudinal: 10.0
  r_longitudinal: 1.0
  q_lateral: [1.0, 10.0, 0.0]
  r_lateral: 1.0
  horizon: 10
  jerk_penalty: 0.0001
  navsim_jerk_matrix: true  # NAVSIM's banded-matrix quirk in the velocity fit (false: true first differences)
  curvature_rate_penalty: 0.01
  initial_curvature_penalty: 1.0e-10
  stopping_proportional_gain: 0.5
  stopping_velocity: 0.2
  accel_time_constant: 0.2
  steering_time_constant: 0.05
  max_steering_angle: 1.0471975511965976
comfort: {min_lon_accel: -4.05, max_lon_accel: 2.4, max_abs_lat_accel: 4.89, max_abs_jerk: 8.37,
  max_abs_lon_jerk: 4.13, max_abs_yaw_accel: 1.93, max_abs_yaw_rate: 0.95, accel_window: 8,
  accel_poly_order: 2, jerk_window: 15, jerk_poly_order: 2, yaw_window: 5, yaw_rate_poly_order: 2,
  yaw_accel_poly_order: 3, decimals: 8, ec_max_accel_rms: 0.7, ec_max_jerk_rms: 0.5,
  ec_max_yaw_rate_rms: 0.1, ec_max_yaw_accel_rms: 0.1, ec_yaw_accel_poly_order: 2,
  ec_frame_shift: 5}
stopped_speed_threshold: 0.05
ttc_stopped_speed_threshold: 0.005
behind_angle_deg: 150.0
ahead_angle_deg: 30.0
ttc_horizon: 1.0
ttc_projection_stride: 3
ttc_time_horizon: 1.5
ddc_horizon: 1.0
ddc_compliance_threshold: 2.0
ddc_violation_threshold: 6.0
progress_distance_threshold: 5.0
lane_keeping_deviation: 0.5
lane_keeping_horizon: 2.0
ep_normalisation: pairwise
pdms_weights: [5.0, 5.0, 2.0]
epdms_weights: [5.0, 5.0, 2.0, 2.0, 2.0]
human_filter: true
