# The quadruped (core module + four 2-module legs: hip yaw, knee pitch)
# trotting on flat ground with the Ijspeert CPG: diagonal legs in phase, knees
# bent 0.6 rad down and lifted a quarter period before the hip swing. With
# these phases it walks towards its rear (-x of the core module).
# Joint order: spine, FL hip, FL knee, FR hip, FR knee, RL hip, RL knee, RR hip, RR knee.
quadruped_flat:
  formation:
    preset: quadruped
  controller: !IjspeertCpg
    frequency: 0.8
    amplitude: [0.0, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3]
    offset: [0.0, 0.0, 0.6, 0.0, 0.6, 0.0, 0.6, 0.0, 0.6]
    phase_offsets: [0.0, 3.1416, 1.5708, 3.1416, -1.5708, 0.0, -1.5708, 0.0, 1.5708]
  duration: 20.0
  route:
    points: [[0.0, 0.0], [-4.0, 0.0]]
    target_speed: 0.1
