# E1 under the paper's robot set-up: the saw held by soft hands (world.grasp: soft-hand, the
# defaults of framework.core.config.schema.SoftHandGraspConfig), each robot planning from its own
# pose at contact (task.stroke_start: each_hand); K_y = 800 N/m, K_x = 0 on both
# robots; K_z ∈ {0, 800} N/m × desired F_z ∈ {−4, −8, −10} N (6 runs).
# Paper (Fig. 9): with K_z = 0 the z error grows with |F_z| (0.08 m in stable runs) and at
# −10 N the saw rotated and the task was interrupted; with K_z = 800 N/m max |E_z| ≈ 0.02 m.
extends: e1_stiffness_z.yaml
name: paper_e1
description: "E1 — stiffness in z: K_z x F_z, soft-hand grasps"
world:
  grasp: {model: soft-hand}
task:
  stroke_start: each_hand  # each robot's strokes start from its own pose at contact
