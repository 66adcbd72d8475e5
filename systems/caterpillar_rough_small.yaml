# The 6-module caterpillar of caterpillar_flat on the generated course
# "rough_small" (report §4; `modrob terrain rough_small --out DIR --preview` shows it).
# The course starts with 1 m of flat ground; the route is the course's own.
caterpillar_rough_small:
  formation:
    preset: caterpillar-6
  terrain:
    preset: rough_small
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  duration: 30.0
  route:
    target_speed: 0.08
