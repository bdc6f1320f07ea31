# E2 (b): the learned CDS profiles of subjects A and B drive K_y of robots A and B
# (x = 0, z = 800 N/m fixed, as in the paper). The CMS gain scales each learned profile to a
# mean K_y of 800 N/m — the constant value of E2a — so that only the profile's shape differs.
# Paper: the robot with the larger K_y leads (pulls), roles alternate every stroke, and
# max |E_z| stays within 0.01 m.
extends: _base.yaml
name: e2_learned_y
description: "E2b — learned CDS stiffness in y"
stiffness:
  A:
    plugin: gmr-cds
    params:
      model: ../data/model_A.npz
      transfer: [y]
      fixed: {x: 0.0, z: 800.0}
      cms: {reference_axis: y, target_mean: 800.0, k_min: 100.0, k_max: 2000.0}
      # robot A's hand travels y ∈ [−0.6, −0.4] m (saw ±0.1 m, handle at −0.5 m), z ≈ 0.42 m
  B:
    plugin: gmr-cds
    params:
      model: ../data/model_B.npz
      transfer: [y]
      fixed: {x: 0.0, z: 800.0}
      cms: {reference_axis: y, target_mean: 800.0, k_min: 100.0, k_max: 2000.0}
