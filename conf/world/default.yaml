# Every field of flowr2a.world.config.WorldConfig, at the dataclass defaults (tuples as lists).
# Built with WorldConfig.from_dict(OmegaConf.to_container(cfg.world)); unknown keys are an error.

map:
  scene_type_weights: {straight: 0.2, curve: 0.2, intersection_4way: 0.35, intersection_t: 0.25}
  lane_width: [3.2, 3.8]
  forward_lanes: [1, 3]
  oncoming_lanes: [1, 2]
  arm_length: 110.0
  road_length: 260.0
  junction_margin: 3.0
  junction_kerb_margin: 1.0
  curve_radius: [30.0, 90.0]
  curve_angle_deg: [35.0, 110.0]
  speed_limit: [11.0, 16.7]
  unsignalised_probability: 0.15
  crosswalk_width: 3.0
  sidewalk_offset: 2.0

lights:
  green: [6.0, 14.0]
  yellow: 3.0
  all_red: 1.0

traffic:
  vehicles_per_100m: [0.6, 2.2]
  lead_vehicle_probability: 0.6
  lead_brake_probability: 0.35
  parked_vehicles: [0, 4]
  static_obstacle_probability: 0.25
  pedestrians: [0, 6]
  jaywalker_probability: 0.3
  bicycle_probability: 0.35
  vehicle_speed_factor: [0.7, 1.05]
  idm_headway: [1.0, 2.0]
  idm_min_gap: 2.0
  idm_max_accel: 1.5
  idm_comfort_decel: 2.5
  idm_max_decel: 8.0
  yield_horizon: 3.0
  yield_step: 0.5
  obstacle_lookahead: 70.0
  curve_preview: 4.0
  walker_clearance: 0.5
  max_lateral_accel: 3.0
  lateral_jitter: 0.15

expert:
  speed_factor: [0.8, 1.08]
  headway: [1.0, 1.8]
  max_accel: [1.0, 2.2]
  comfort_decel: [2.0, 3.5]
  max_lateral_accel: [2.0, 3.2]
  lane_change_duration: [3.0, 4.5]
  lane_change_trigger: 40.0
  speeding_probability: 0.08
  speeding_factor: [1.15, 1.35]
  run_light_probability: 0.06
  wander_probability: 0.12
  wander_amplitude: [0.15, 0.45]
  tailgate_probability: 0.08

log:
  frames_per_log: 4
  first_frame_time: 2.0
  object_horizon_steps: 61
  object_range: 100.0

reference_planner:  # PDM-Closed-style plan stored in every scene: the EP normaliser
  lateral_offsets: [0.0, -1.0, 1.0]
  speed_fractions: [0.2, 0.4, 0.6, 0.8, 1.0]
  fallback_speed_limit: 15.0
  min_gap: 1.0
  headway: 1.5
  max_accel: 1.5
  max_decel: 3.0
  exponent: 10.0
  lead_refresh_steps: 2
  horizon_steps: 40
  dt: 0.1
  ego_front: 4.049
  ego_half_width: 1.1485
