# The 6-module caterpillar of caterpillar_flat on the generated course
# "stairs_up_small" (report §4; `modrob terrain stairs_up_small --out DIR --preview` shows it).
# The course starts with 1 m of flat ground; the route is the course's own.
caterpillar_stairs_up_small:
  formation:
    preset: caterpillar-6
  terrain:
    preset: stairs_up_small
  controller: !IjspeertCpg
    frequency: 1.0
    amplitude: [0.5]
    offset: [0.0]
    phase_lag: 1.0
  duration: 30.0
  route:
    target_speed: 0.08
