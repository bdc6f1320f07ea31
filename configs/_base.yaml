# Shared set-up of every sawing experiment: two Pandas centre-symmetric about the saw
# (robot A at the −y end facing +y, robot B at the +y end facing −y), a 1 m saw, and wood
# with a pre-cut kerf. Experiments extend this file and add what they study — at least the
# stiffness of each robot (not set here: plugin params merge key by key, so a base that set
# `constant` params would leak them into an experiment that uses another plugin).
schema_version: 1
name: base
duration: 18.0
seed: 0
world:
  time_step: 0.001
  saw: {length: 1.0, mass: 0.8, blade_height: 0.08, blade_thickness: 0.002, handle_offset: 0.05}
  wood:
    size: [0.10, 0.30, 0.10]
    position: [0.0, 0.0, 0.30]
    kerf_width: 0.004
    initial_kerf_depth: 0.01
    friction: 0.5
    cut_coefficient: 2.0e-4
    contact_stiffness: 5.0e4
    contact_damping: 1.0e3
robots:
  A: {base_position: [0.0, -1.05, 0.0], base_yaw_deg: 90.0}
  B: {base_position: [0.0, 1.05, 0.0], base_yaw_deg: -90.0}
controller:
  plugin: qp-impedance
  params: {damping_ratio: 1.0, rotational_stiffness: 30.0, nullspace_stiffness: 5.0}
task:
  stroke_length: 0.20
  stroke_period: 2.0
  strokes: 6
  desired_force_z: -8.0
logging: {rate_hz: 200.0}
