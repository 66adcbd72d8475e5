# The 6-module caterpillar of caterpillar_flat on the generated course
# "incline_10" (report §4; `modrob terrain incline_10 --out DIR --preview` shows it).
# The course starts with 1 m of flat ground; the route is the course's own.
caterpillar_incline_10:
  formation:
    preset: caterpillar-6
  terrain:
    preset: incline_10
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  duration: 30.0
  route:
    target_speed: 0.08
