# not optimised: the gait of snake-9__arc_hump@0.05 (ladder stop after arc_hump@0.03, arc_hump@0.05)
snake-9__arc_hump@0.06:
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
    frequency: 0.6912161916674779
    amplitude: [0.3599053044913148, 0.19278904385718668, 0.5484126958884435, 0.30838429790277466,
      0.5243359732670992, 0.21510460723965322, 0.44583127061289113, 0.26297065102904366,
      0.5124293043252502]
    offset: [-1.36298577614297, -1.0231848936828674, -0.5232432773039289, -0.1336085169716902,
      0.06830059884572537, 0.2667393593318389, 0.5483514172484929, 0.8788357801201343,
      1.1383685533599994]
    phase_lag: 1.0
    phase_offsets: [0.0, 2.068693132668033, -0.7901807229442449, 1.2785124097237883,
      -1.5803614458884898, 0.4883316867795434, -2.370542168832735, -0.30184903616470155,
      -3.1607228917769796]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: arc_hump@0.06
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
