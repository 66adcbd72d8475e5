# A 6-module caterpillar (all joints pitch) crawling along +x on flat ground
# with the Ijspeert CPG: a vertical travelling wave, 1 Hz, lag 1 rad.
caterpillar_flat:
  formation:
    preset: caterpillar-6
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  duration: 20.0
  route:
    points: [[0.0, 0.0], [3.0, 0.0]]
    target_speed: 0.08
