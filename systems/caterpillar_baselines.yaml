# The 6-module caterpillar of caterpillar_flat with the other two controllers
# of the report's review (SPEC §1), for comparison on the same route:
#  - a centralised gait table (open loop): 8 keyframes of the same travelling
#    wave (0.5 rad, lag 1 rad, 1 s period), cubic periodic interpolation;
#  - a Matsuoka CPG (two mutually inhibiting neurons per joint, descending
#    chain coupling), period ≈ 0.76 s, output gain 0.6 rad.
caterpillar_gait_table:
  formation:
    preset: caterpillar-6
  controller: !GaitTable
    period: 1.0
    interpolation: cubic
    keyframes:
      - [0.0, -0.4207, -0.4546, -0.0706, 0.3784, 0.4795]
      - [0.3536, -0.1065, -0.4686, -0.3999, 0.0365, 0.4393]
      - [0.5, 0.2702, -0.2081, -0.495, -0.3268, 0.1418]
      - [0.3536, 0.4885, 0.1744, -0.3001, -0.4987, -0.2387]
      - [0.0, 0.4207, 0.4546, 0.0706, -0.3784, -0.4795]
      - [-0.3536, 0.1065, 0.4686, 0.3999, -0.0365, -0.4393]
      - [-0.5, -0.2702, 0.2081, 0.495, 0.3268, -0.1418]
      - [-0.3536, -0.4885, -0.1744, 0.3001, 0.4987, 0.2387]
  duration: 20.0
  route:
    points: [[0.0, 0.0], [3.0, 0.0]]
    target_speed: 0.08
caterpillar_matsuoka:
  formation:
    preset: caterpillar-6
  controller: !MatsuokaCpg
    tau: 0.1
    tau_adapt: 0.2
    beta: 2.5
    inhibition: 2.0
    tonic: 1.0
    coupling: 0.5
    gain: [0.6]
  duration: 20.0
  route:
    points: [[0.0, 0.0], [3.0, 0.0]]
    target_speed: 0.08
