# The report's 3-module manipulator (SPEC §3) welded 0.3 m above the ground,
# its working point (the far end of the last module) following a 3 cm circle
# in a vertical plane (inside the reachable shell with ±90° joints) with the learned IK (network + refinement, gravity-
# compensated set-point). `modrob run manipulator_reach` prints the tracking
# error. The weights are models/ik/manipulator-3.pt, trained on canonical IK
# targets (regenerate with `modrob ik train --formation manipulator-3
# --threads 1 --out models/ik/manipulator-3.pt`).
manipulator_reach:
  formation:
    preset: manipulator-3
    base_xyz: [0.0, 0.0, 0.3]
  controller: !LearnedIk
    model: models/ik/manipulator-3.pt
    center: [0.22, 0.0, 0.0]
    radius: 0.03
    period: 8.0
    normal: [1.0, 0.0, 0.0]
  duration: 16.0
  route:
    points: [[0.0, 0.0], [0.1, 0.0]]
    target_speed: 0.0
