# gait space: shape (10 parameters: frequency, amplitude_scale, amp_slope, amp_head, amp_tail, offset, offset_slope, offset_head, offset_tail, phase_scale)
snake-9__incline@5:
  formation:
    preset: snake-9
    module:
      size: 0.1
      mass: 0.3
      joints: 1
      joint_limit_deg: 90.0
      effort_limit: 3.0
      kp: 4.0
      kd: 0.04
      mu: 0.8
    base_xyz: [0.35, -0.39999999999999997, 0.0]
    base_yaw_deg: 90.0
  controller:
    frequency: 0.7629774798384755
    amplitude: [0.8470488815815271, 0.38882145281707176, 0.582157062088305, 0.23675827090527582,
      0.5126736731737566, 0.27728528942863057, 0.5312117654462678, 0.2347544730902154,
      0.4634729953129024]
    offset: [-1.597986329263594, -1.2319539293052746, -0.6722526297652618, -0.24595278845578267,
      -0.046682123963218525, 0.1377050783668717, 0.10072330998385381, -0.0663340016141924,
      -0.04455089384132388]
    phase_lag: 1.0
    phase_offsets: [0.0, 0.12753506794963554, -0.04871469364004413, 0.0788203743095914,
      -0.09742938728008826, 0.030105680669547278, -0.1461440809201324, -0.018609012970496858,
      -0.19485877456017653]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: incline@5
    spec_file: ''
    seed: -1
    route: course
    cache_dir: ''
  plant_config:
    time_step: 0.004
    use_sampled_output_ports: false
    penetration_allowance: 0.001
    stiction_tolerance: 0.0001
    contact_model: hydroelastic_with_fallback
    discrete_contact_approximation: sap
    sap_near_rigid_threshold: 1.0
    contact_surface_representation: polygon
    adjacent_bodies_collision_filters: true
  duration: 60.0
  route:
    points:
    - [0.0, 0.0]
    - [2.0, 0.0]
    frame: start
    target_speed: 0.05
  score:
    d_max: 0.05
    piece_duration: 1.0
    v_max: 0.03
    num_windows: 10
    a_max: 2.0
    sample_period: 0.02
  visualization:
    recording: false
    fps: 30.0
  camera:
    enabled: false
    module: -1
    xyz: [0.055, 0.0, 0.0]
    yaw_deg: 0.0
    width: 424
    height: 240
    fov_x_deg: 87.0
    fov_y_deg: 58.0
    noise: true
    period: 0.2
    model: pinhole
    mask: label
    fusion: 10
    lookahead: 0.0
  supervisor:
    policy: ''
    hold_time: 1.0
    hold_first: false
    period: 0.1
    switch_on: seen
    lead: 0.0
    margin: 0.05
  random_seed: 0
