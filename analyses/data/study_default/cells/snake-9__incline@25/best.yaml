# not optimised: the gait of snake-9__incline@10 (ladder stop after incline@5, incline@10)
snake-9__incline@25:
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
    frequency: 0.25561416640882073
    amplitude: [2.6441374266649857, 1.1055357423960541, 1.4101006857702996, 0.49706692331524405,
      0.9967152027001915, 0.497862485120231, 0.8924010322915863, 0.3718125645971965,
      0.6764355884121607]
    offset: [-2.4047275574778397, -1.816544849615577, -0.8791786443528583, -0.18233421539945138,
      0.10517839959671654, 0.3642122659871476, 0.1745908745510389, -0.27865859533739495,
      -0.3491794164544914]
    phase_lag: 1.0
    phase_offsets: [0.0, 0.22756978103863948, -0.08692505005295625, 0.14064473098568323,
      -0.1738501001059125, 0.05371968093272698, -0.26077515015886876, -0.03320536912022929,
      -0.347700200211825]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: incline@25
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
