# not optimised: the gait of quadruped__arc_hump@0.03 (ladder stop after arc_hump@0.02, arc_hump@0.03)
quadruped__arc_hump@0.12:
  formation:
    preset: quadruped
    module:
      size: 0.1
      mass: 0.3
      joints: 1
      joint_limit_deg: 90.0
      effort_limit: 3.0
      kp: 4.0
      kd: 0.04
      mu: 0.8
    base_xyz: [0.35, 3.0839528461809902e-18, 0.0]
    base_yaw_deg: 180.0
  controller:
    frequency: 0.5596377927599203
    amplitude: [0.07996710363337409, 0.4825079679456669, 0.010639343202535956, 0.9074520740598893,
      0.17236101903625664, 1.5686949052162684, 0.7047999127001431, 0.7523674388566672,
      0.9830203148519827]
    offset: [-0.014097931430464561, -0.1942722255880941, 0.6041933580912673, 0.6988556137060804,
      -0.6635872054052453, 0.016539051183025122, 0.4803144485658115, 0.4244373537544126,
      0.49382724050628224]
    phase_lag: 1.0
    phase_offsets: [0.0, 3.341075982695436, 1.670537991347718, 3.341075982695436, -1.670537991347718,
      0.0, -1.670537991347718, 0.0, 1.670537991347718]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: arc_hump@0.12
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
    target_speed: 0.1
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
