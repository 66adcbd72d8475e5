# not optimised: the gait of snake-9__rough@0.03 (ladder stop after rough@0.02, rough@0.03)
snake-9__rough@0.08:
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
    frequency: 0.39470117886091305
    amplitude: [0.5353706974733777, 0.3095724947325617, 0.7815891918849543, 0.45326415252150726,
      0.9156703865249544, 0.43518378812803316, 0.7207646630731286, 0.27280426823072157,
      0.4170732069476982]
    offset: [-0.8469617260519235, -0.6443553643962744, -0.30456528291109464, -0.05926899113750897,
      0.02521311181768454, 0.10120016066372789, 0.08206857274444967, 0.007045645098263775,
      0.013164366161426355]
    phase_lag: 1.0
    phase_offsets: [0.0, 0.34598792931726646, -0.13215734504097268, 0.21383058427629378,
      -0.26431469008194536, 0.08167323923532112, -0.396472035122918, -0.05048410580565156,
      -0.5286293801638907]
    coupling: 4.0
    a_r: 20.0
    a_x: 20.0
    update_period: 0.02
  ground:
    mu: 0.8
  terrain:
    preset: rough@0.08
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
