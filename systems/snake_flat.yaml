# An 8-module snake (axes alternate yaw / pitch) sidewinding on flat ground
# with the Ijspeert CPG. Isotropic friction: lateral undulation would not go,
# sidewinding does. The yaw wave leads the pitch wave by 90°, 0.6 rad lag per
# module pair; the snake moves sideways (-y in its start frame).
snake_flat:
  formation:
    preset: snake-8
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.6, 0.3, 0.6, 0.3, 0.6, 0.3, 0.6, 0.3]
    offset: [0.0]
    phase_offsets: [0.0, 1.5708, -0.6, 0.9708, -1.2, 0.3708, -1.8, -0.2292]
  duration: 20.0
  route:
    points: [[0.0, 0.0], [0.0, -6.0]]
    target_speed: 0.15
