# The report's aim online (SPEC §6): the camera-carrying caterpillar of
# perception_mixed crosses the mixed course (rough patch, arc hump, stairs up
# and down); the SurfaceClassifier reports the surface group ahead at 5 Hz and
# the GaitSupervisor adopts the policy's gait for the first estimate at once,
# then switches to another group's gait once that class has persisted for 5 s
# (the camera sees the surface about 0.6–0.9 m ahead of the centre of mass: at
# ~0.1 m/s the hold also delays the switch until the robot is about to reach
# it). The policy comes from a study, each group's gait chosen by
# cross-evaluation (systems/policies/caterpillar.yaml). `modrob run
# mixed_course_adaptive` writes timeline.png (class seen, gait used, speed);
# `python bench/adaptive.py` compares it with each gait held fixed.
mixed_course_adaptive:
  formation:
    preset: caterpillar-6
  terrain:
    preset: mixed
  # The preset caterpillar gait (which alone gets stuck on this course) runs only
  # until the classifier's first estimate (0.1 s).
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  camera:
    enabled: true
    module: -1
    xyz: [0.055, 0.0, 0.15]
  supervisor:
    policy: systems/policies/caterpillar.yaml
    hold_time: 5.0
  duration: 80.0
  route:
    target_speed: 0.08
