# gait space: shape (10 parameters: frequency, amplitude_scale, amp_slope, amp_head, amp_tail, offset, offset_slope, offset_head, offset_tail, phase_lag)
caterpillar-9__rough@0.01:
  formation:
    preset: caterpillar-9
    module:
      size: 0.1
      mass: 0.3
      joints: 1
      joint_limit_deg: 90.0
      effort_limit: 3.0
      kp: 4.0
      kd: 0.04
      mu: 0.8
    base_xyz: [-0.04999999999999999, 0.0, 0.0]
    base_yaw_deg: 0.0
  controller:
    frequency: 2.131936496728527
    amplitude: [0.34109155961208937, 0.3874804954078669, 0.39721826784162195, 0.4322018006886379,
      0.5101498129406309, 0.5855647963339403, 0.5417020450141411, 0.42775216230331653,
      0.41555302348526457]
    offset: [0.014937925530735141, -0.008675665961314374, -0.015086003203714685, -0.033346148072278425,
      -0.07177287962205825, -0.10946000308679059, -0.10469816419633945, -0.07499348069908623,
      -0.08150019497447647]
    phase_lag: 1.6316628715926496
    phase_offsets: []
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
    target_speed: 0.08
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
