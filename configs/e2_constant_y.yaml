# E2 (a): the same constant K_y = 800 N/m on both robots (K_x = 0, K_z = 800 N/m, F_z = −8 N).
# Paper: similar tracking errors, no clean leader/follower allocation.
extends: _base.yaml
name: e2_constant_y
description: "E2a — equal constant stiffness in y on both robots"
stiffness:
  A: {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
  B: {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
