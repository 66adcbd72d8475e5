# A 6-module caterpillar carrying a D435-like depth camera on its lead module
# (optical axis horizontal, on a 15 cm mast so patches ahead cover enough
# image rows) crawls onto the mixed course (rough patch, arc hump, stairs up
# and down). The SurfaceClassifier (SPEC §2) classifies the patch ahead at
# 5 Hz; the recording shows the fitted plane, edge points and centre, coloured
# by class, and `timeline.png` the class seen over time.
perception_mixed:
  formation:
    preset: caterpillar-6
  terrain:
    preset: mixed
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  camera:
    enabled: true
    module: -1
    xyz: [0.055, 0.0, 0.15]
  duration: 30.0
  route:
    target_speed: 0.08
