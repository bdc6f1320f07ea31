# E1: the contribution of the z stiffness to stability. K_y = 800 N/m, K_x = 0 on both
# robots; K_z ∈ {0, 800} N/m × desired F_z ∈ {−4, −8, −10} N (a sweep of 6 runs).
# Paper: with K_z = 0 the z error grows with |F_z| and −10 N goes unstable (the saw rotates);
# with K_z = 800 N/m the max error is ~0.02 m and every run is stable.
extends: _base.yaml
name: e1_stiffness_z
description: "E1 — stiffness in z: K_z x F_z"
stiffness:
  A: {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
  B: {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
sweep:
  - stiffness.A.params.diagonal: [[0.0, 800.0, 0.0], [0.0, 800.0, 800.0]]
    stiffness.B.params.diagonal: [[0.0, 800.0, 0.0], [0.0, 800.0, 800.0]]
  - task.desired_force_z: [-4.0, -8.0, -10.0]
