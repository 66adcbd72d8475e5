# The report's aim online (SPEC §6): a camera-carrying 9-module caterpillar (the default
# study's formation for every surface group) crosses the mixed course with a significant feature,
# mixed_large (down 6 cm stairs from a top landing, then a rough patch, an arc
# hump, small stairs up and down). The SurfaceClassifier reports the surface
# group ahead at 5 Hz; the GaitSupervisor remembers where each class was seen
# (the estimates' centres) and switches to the policy's gait for a group once
# the robot has reached ground seen as that group and it has persisted there
# for 1 s (switch_on: reached; the camera looks 0.6–0.9 m ahead, so acting on
# what it sees now changes the gait seconds too early). The first estimate's
# gait replaces the preset at once. The policy is the default study's (issue 14;
# systems/policies/study_default.yaml): each group's caterpillar-9 gait chosen by
# cross-evaluation over all the ladder levels of that group. The caterpillar-6 and the earlier
# study's policy (systems/policies/caterpillar.yaml) remain: set formation.preset,
# supervisor.policy and supervisor.lead (0.3) back.
# `modrob run mixed_course_adaptive` writes timeline.png (class seen, gait
# used, speed); `python bench/adaptive.py` compares it with each gait held
# fixed (`--terrain mixed` for the small-feature course).
mixed_course_adaptive:
  formation:
    preset: caterpillar-9
  terrain:
    preset: mixed_large
  # The preset caterpillar gait (slow here; alone it gets stuck on mixed's arc) runs only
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
    # Temporal fusion keyed by place (issue 15): the classifier reports the
    # place holding the look-ahead point (camera.lookahead, 0.5 m ahead of the
    # camera's mean pose over the last second) and votes over the last 20
    # estimates of that place only. Measured with the caterpillar-6 and its
    # policy over seeds 0-4 (README): the seen
    # group changes 4-5 times against 3 true changes (58-67 with fusion 1);
    # adaptive Val mean 65.55 against 65.20 with fusion 1 (lower on 2 of 5
    # seeds), the switch onto the 6 cm stairs at 5.6 s instead of 4.3 s.
    fusion: 20
    lookahead: 0.5
  supervisor:
    policy: systems/policies/study_default.yaml
    hold_time: 1.0
    switch_on: reached
    # The point looked up is the robot's front: half the 0.9 m caterpillar-9 ahead
    # of its centre of mass.
    lead: 0.45
    margin: 0.05
  duration: 80.0
  route:
    target_speed: 0.08
