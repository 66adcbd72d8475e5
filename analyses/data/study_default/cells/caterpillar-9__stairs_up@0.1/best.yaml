# not optimised: the gait of caterpillar-9__stairs_up@0.08 (ladder stop after stairs_up@0.06, stairs_up@0.08)
caterpillar-9__stairs_up@0.1:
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
    frequency: 0.6623553238298994
    amplitude: [0.5792370724891389, 0.6674208165649996, 0.39678725866389897, 0.31663722214818146,
      0.587814708614701, 1.002825838158118, 0.8021130820345326, 0.26052571935533775,
      0.16562486517534297]
    offset: [0.3071413306570003, 0.31120634727974994, 0.145075037151785, 0.09617699588146914,
      0.2467923098423504, 0.3982209800989066, 0.3746405033710597, 0.2482253349144547,
      0.27110299916072933]
    phase_lag: 1.4202648033384133
    phase_offsets: []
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
