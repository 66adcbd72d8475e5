# The caterpillar-9 with its preset gait on a held-out course of the 5 cm
# stairs-up ladder level (terrain seed 1000, one of the study's held-out
# courses), with the stuck-retry reflex: where its progress stalls at a riser
# for 4 s it backs off (the wave reversed) for 2 s and tries again
# (modrob_drake/systems/reflex.py). Open loop the same gait stays at a riser
# on this course (reflex.retry: false); with the reflex it reaches the top.
# The centre of mass starts at x = 0.35 m, as in the study's cells.
caterpillar9_stairs_retry:
  formation:
    preset: caterpillar-9
    base_xyz: [-0.05, 0.0, 0.0]
  terrain:
    preset: stairs_up@0.05
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  duration: 60.0
  route:
    target_speed: 0.08
  reflex:
    retry: true
  random_seed: 1000
