# A randomised fault campaign over E2 (stroke_length 0.2 m, 4 strokes): equal constant or learned
# K_y, with saw impulses, sensor noise, dropped control ticks and a wrong payload mass drawn per
# episode (`stiffcast campaign configs/campaign_faults.yaml --workers 2`). Constant stiffness is
# drawn per robot and axis in [0, 3000] N/m (K_x = 0 stays: the kerf holds x); the energy tank
# is on or off.
extends: e2_constant_y.yaml
name: campaign_faults
description: "E2 constant and learned under random impulses, noise, dropped ticks, payload error"
duration: 14.0
task: {strokes: 4}
logging: {rate_hz: 100.0}
outputs: {figures: false}
campaign:
  episodes: 200
  seed: 0
  variants:
    - name: constant
      parameters:
        stiffness.A.params.diagonal: {uniform: [[0.0, 0.0, 0.0], [0.0, 3000.0, 3000.0]]}
        stiffness.B.params.diagonal: {uniform: [[0.0, 0.0, 0.0], [0.0, 3000.0, 3000.0]]}
    - name: learned
      set:
        stiffness:
          A:
            plugin: gmr-cds
            params: {model: ../data/model_A.npz, transfer: [y], fixed: {x: 0.0, z: 800.0}}
          B:
            plugin: gmr-cds
            params: {model: ../data/model_B.npz, transfer: [y], fixed: {x: 0.0, z: 800.0}}
  parameters:
    controller.params.energy_tank.enabled: {choice: [true, false]}
    disturbances.joint_position_noise: {uniform: [0.0, 1.0e-3]}
    disturbances.joint_velocity_noise: {uniform: [0.0, 1.0e-2]}
    disturbances.dropped_tick_probability: {uniform: [0.0, 0.05]}
    disturbances.payload_mass_error: {uniform: [-0.2, 0.2]}
  impulses: {count: [0, 3], time: [0.5, 13.0], duration: [0.005, 0.05], magnitude: [0.0, 50.0]}
