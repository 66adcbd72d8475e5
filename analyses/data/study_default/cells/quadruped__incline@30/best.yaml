# not optimised: the gait of quadruped__incline@10 (ladder stop after incline@5, incline@10)
quadruped__incline@30:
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
    frequency: 0.4686337300214623
    amplitude: [0.21484008618605646, 1.1590410337700796, 0.9112446756447129, 0.9292436474181017,
      1.1100992317005862, 1.4658694672752117, 0.35335702699948524, 0.803003855025235,
      0.015860119623508473]
    offset: [-0.5495900183077777, -0.1076785628884378, 0.2679129361484547, -0.7535447977229427,
      0.0515951507602751, 0.7398426920901482, 0.29724860764648575, -0.6214278442067338,
      0.7399915849908751]
    phase_lag: 1.0
    phase_offsets: [0.0, 0.9883761262055326, 0.4941880631027663, 0.9883761262055326,
      -0.4941880631027663, 0.0, -0.4941880631027663, 0.0, 0.4941880631027663]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: incline@30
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
