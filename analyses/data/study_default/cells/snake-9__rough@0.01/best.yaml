# gait space: shape (10 parameters: frequency, amplitude_scale, amp_slope, amp_head, amp_tail, offset, offset_slope, offset_head, offset_tail, phase_scale)
snake-9__rough@0.01:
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
    frequency: 0.40785899598934894
    amplitude: [0.735627319516409, 0.3646851861955878, 0.8651623789925672, 0.45155468224370365,
      0.7745388703976828, 0.32063854731558045, 0.5331972684190146, 0.21995712874147652,
      0.3251496003202013]
    offset: [-0.8854904068120839, -0.5913807699667224, -0.1549835661470108, 0.1834042569024739,
      0.35499488499065723, 0.5189717888041827, 0.6203651276931335, 0.6849846080883967,
      0.802991456225456]
    phase_lag: 1.0
    phase_offsets: [0.0, 0.7832530320393906, -0.29917992056508425, 0.4840731114743063,
      -0.5983598411301685, 0.18489319090922207, -0.8975397616952527, -0.11428672965586217,
      -1.196719682260337]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: rough@0.01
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
