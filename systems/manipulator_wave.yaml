# The report's 3-module manipulator (welded at its first module, 0.3 m above
# the ground; axes yaw, pitch, pitch) waving with a slow travelling wave.
# It does not travel: the score's route is a stub and Val is mostly T.
manipulator_wave:
  formation:
    preset: manipulator-3
    base_xyz: [0.0, 0.0, 0.3]
  controller: !IjspeertCpg
    frequency: 0.5
    amplitude: [0.6, 0.4, 0.4]
    offset: [0.0, -0.2, -0.2]
    phase_lag: 1.0
  duration: 10.0
  route:
    points: [[0.0, 0.0], [0.1, 0.0]]
    target_speed: 0.0
