# The 6-module caterpillar of caterpillar_flat on the generated course
# "arc_hump_small" (report §4; `modrob terrain arc_hump_small --out DIR --preview` shows it).
# The course starts with 1 m of flat ground; the route is the course's own.
caterpillar_arc_hump_small:
  formation:
    preset: caterpillar-6
  terrain:
    preset: arc_hump_small
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  duration: 30.0
  route:
    target_speed: 0.08
