# gait space: shape (10 parameters: frequency, amplitude_scale, amp_slope, amp_head, amp_tail, offset, offset_slope, offset_head, offset_tail, phase_lag)
caterpillar-9__arc_hump@0.05:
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
    frequency: 0.985085830171133
    amplitude: [1.068689380803887, 0.9870213112607495, 0.7951875606399911, 0.6792372509560949,
      0.692429121263659, 0.7100227325838049, 0.7310866229225371, 0.7541896356685166,
      0.774332301519026]
    offset: [-0.04241296657516058, -0.0075739445728673915, 0.14433992400653536, 0.2156112356796112,
      0.14964106923319132, 0.08140792329003572, 0.08223885136794384, 0.12365155979200251,
      0.10614865479658164]
    phase_lag: 1.9523941598337482
    phase_offsets: []
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: arc_hump@0.05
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
