# not optimised: the gait of snake-9__stairs_down@0.06 (ladder stop after stairs_down@0.02, stairs_down@0.06)
snake-9__stairs_down@0.1:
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
    frequency: 0.45468727100163625
    amplitude: [1.220971642566841, 0.51840917415197, 0.6756114553107, 0.24521652840225047,
      0.4908250029936503, 0.23930890714157665, 0.25536610130621473, 0.012451019751363123,
      0.0]
    offset: [-1.5364940111505616, -1.259374241363298, -0.88038862974591, -0.5715694303576957,
      -0.3821628897206097, -0.2024187674118985, -0.19436431400988974, -0.2871940399736988,
      -0.23356263828464596]
    phase_lag: 1.0
    phase_offsets: [0.0, 1.350526211247236, -0.515861807199097, 0.834664404048139, -1.031723614398194,
      0.31880259684904194, -1.5475854215972913, -0.19705921035005508, -2.063447228796388]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: stairs_down@0.1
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
