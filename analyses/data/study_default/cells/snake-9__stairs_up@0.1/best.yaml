# not optimised: the gait of snake-9__stairs_up@0.02 (ladder stop after stairs_up@0.01, stairs_up@0.02)
snake-9__stairs_up@0.1:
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
    frequency: 0.40691307577318675
    amplitude: [0.29708951890146723, 0.16894174648527607, 0.5002622699567713, 0.29504166187937186,
      0.5262445383915834, 0.22829290290797086, 0.2801880777185086, 0.05079471679013982,
      0.03465415915270509]
    offset: [-1.0389582712316021, -0.7987049345306199, -0.6492219029320696, -0.4372151977295028,
      -0.11880262306965272, 0.20249988333489702, 0.5044622867460165, 0.7950605211202507,
      1.1021569717900708]
    phase_lag: 1.0
    phase_offsets: [0.0, 1.3458898730509385, -0.5140908606000529, 0.8317990124508856,
      -1.0281817212001059, 0.3177081518508327, -1.5422725818001586, -0.19638270874922018,
      -2.0563634424002117]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: stairs_up@0.1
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
