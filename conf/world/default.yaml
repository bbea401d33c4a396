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
  curve_lead_in: [40.0, 90.0]  # m of straight road before a curve begins
  crossing_position: [60.0, 160.0]  # m along a road of its two mid-block crossings
  placement_heading: [-3.141592653589793, 3.141592653589793]  # rad: the layout's rotation in the global frame
  placement_offset: [-500.0, 500.0]  # m, each axis: where the layout lies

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

road_users:  # where each road user starts, how big it is, how fast it goes; [low, high] ranges drawn uniformly
  # the ego (the expert)
  ego_junction_approach: [15.0, 95.0]  # m before its first stop line / lane end
  ego_road_start: [60.0, 110.0]  # m along its lane on a road without a junction
  ego_min_start: 5.0  # m from the start of its first lane, at least
  ego_speed_fraction: [0.4, 1.0]  # of its desired speed, at the start
  ego_min_gap: 2.5  # m, the IDM standstill gap
  ego_max_decel: 8.0  # m/s^2, the IDM's hardest braking
  ego_wander_length: 60.0  # m of travel per cycle of its in-lane wander
  tailgate_headway: 0.5  # s, instead of expert.headway when it tailgates
  tailgate_min_gap: 1.5  # m, instead of ego_min_gap when it tailgates
  speeding_lateral_accel_factor: 1.5  # on expert.max_lateral_accel when it speeds
  # vehicles: the ego's lead, then the traffic on every lane
  spawn_lane_end_margin: 5.0  # m before a lane's end where no vehicle or obstacle is placed
  lead_gap: [10.0, 45.0]  # m ahead of the ego
  lead_brake_time: [2.0, 9.0]  # s: when a braking lead brakes
  lead_brake_speed_fraction: [0.0, 0.4]  # of its desired speed, what it brakes to
  vehicle_spacing: 14.0  # m between vehicles placed on one lane
  vehicle_speed_fraction: [0.5, 1.0]  # of their desired speed, at the start
  vehicle_size: {length: [4.2, 5.2], width: [1.8, 2.1], height: [1.5, 1.9]}  # m
  # parked vehicles, on the rightmost lane of a road
  parked_lane_margin: 10.0  # m from either end of the lane
  parked_spacing: 10.0  # m from any other user placed on the lane
  parked_kerb_overhang: [0.2, 0.6]  # m of the box beyond the lane's right edge
  # a static obstacle: cones in a row, a barrier across the lane, or debris
  static_on_ego_lane_probability: 0.5  # on the ego's lane ahead of it, else on any lane
  static_distance: [20.0, 70.0]  # m ahead of the ego (or from the lane's start)
  static_spacing: 8.0  # m from any other user placed on the lane
  static_lateral_offset: [-0.8, 0.8]  # m from the lane centre (left +)
  cone_count: 4
  cone_spacing: 1.5  # m along the lane between cones
  cone_step_aside: 0.4  # m each further cone steps back towards (and across) the lane centre
  cone_size: {length: [0.35, 0.45], width: [0.35, 0.45], height: [0.6, 0.8]}
  barrier_size: {length: [1.8, 3.0], width: [0.4, 0.6], height: [0.8, 1.1]}
  generic_object_size: {length: [0.5, 1.2], width: [0.5, 1.0], height: [0.3, 0.8]}
  # pedestrians on the crossings, and the jaywalker stepping out in front of the ego
  pedestrian_position_std: 0.7  # m, per axis, of the walking line's offset from the crossing's
  pedestrian_walk_speed: [1.0, 1.6]  # m/s
  pedestrian_start_time: [-4.0, 10.0]  # s they set off (<= -3: from the start)
  jaywalker_distance: [25.0, 60.0]  # m ahead of the ego along its path
  jaywalker_half_crossing: 7.0  # m either side of the ego's path where the line starts and ends
  jaywalker_walk_speed: [1.2, 2.0]  # m/s
  jaywalker_start_time: [1.0, 7.0]  # s: when they step out
  pedestrian_size: {length: [0.5, 0.8], width: [0.5, 0.8], height: [1.6, 1.9]}
  # a bicycle, on the rightmost lane of a road
  bicycle_lane_end_margin: 20.0  # m before the lane's end where it is not placed
  bicycle_spacing: 12.0  # m from any other user placed on the lane
  bicycle_speed_limit: [3.0, 6.0]  # m/s (times traffic.vehicle_speed_factor)
  bicycle_edge_offset: 0.7  # m from the lane's right edge to its path
  bicycle_size: {length: [1.7, 1.9], width: [0.6, 0.8], height: [1.5, 1.8]}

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
