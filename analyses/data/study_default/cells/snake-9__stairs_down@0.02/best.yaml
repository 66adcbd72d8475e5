# gait space: shape (10 parameters: frequency, amplitude_scale, amp_slope, amp_head, amp_tail, offset, offset_slope, offset_head, offset_tail, phase_scale)
snake-9__stairs_down@0.02:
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
    frequency: 0.5198239985211421
    amplitude: [0.7822574644486788, 0.3729987486645547, 0.6004814502326451, 0.26511114996881463,
      0.5880390459428064, 0.3226232319247234, 0.556020590675073, 0.1903755435863525,
      0.3303975735153605]
    offset: [-0.49723701523642394, -0.36194817990543815, -0.0735314957723521, 0.10940889159844386,
      0.11284451833718234, 0.10745221290295434, 0.015603133770460784, -0.1270476081569294,
      -0.19594576700981203]
    phase_lag: 1.0
    phase_offsets: [0.0, 1.074553827978629, -0.4104483682118522, 0.6641054597667769,
      -0.8208967364237044, 0.25365709155492466, -1.2313451046355568, -0.15679127665692755,
      -1.6417934728474088]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: stairs_down@0.02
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
