# Robustness to friction: μ ∈ {0.2, 0.5, 0.8} with equal constant K_y (E2a) and with the
# learned CDS K_y (E2b) — 6 runs.
extends: e2_learned_y.yaml
name: friction_sweep
description: "blade–wood friction × constant vs learned K_y"
sweep:
  - world.wood.friction: [0.2, 0.5, 0.8]
  - stiffness.A:
      - {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
      - plugin: gmr-cds
        params:
          model: ../data/model_A.npz
          cms: {target_mean: 800.0, k_min: 100.0, k_max: 2000.0}
    stiffness.B:
      - {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
      - plugin: gmr-cds
        params:
          model: ../data/model_B.npz
          cms: {target_mean: 800.0, k_min: 100.0, k_max: 2000.0}
