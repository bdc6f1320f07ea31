r"""The saw as the two robots holding it measure it: from joint readings and wrist wrenches.

Real arms have no sensor on the saw or in the wood. What they have is each joint's angle
(so each hand's placement ⁰T_h, by forward kinematics) and libfranka's estimate of the
external wrench on each hand, F_ext,i [N, N·m] (``O_F_ext_hat_K``, here in W). With the
grasps in the saw frame ˢT_h,i known:

* **pose** — each hand gives ⁰T_s,i = ⁰T_h,i (ˢT_h,i)⁻¹; the estimate is their mean: the
  positions' mean and the rotations' geodesic midpoint R_A exp(½ log(R_Aᵀ R_B)) (for two
  rotations also their chordal mean, the rotation nearest R_A + R_B in Frobenius norm);
* **wood's force** — the saw is held still against its weight and the wood, so
  F_hands + F_wood + m g = m a ≈ 0 and, each hand's force on the saw being −F_ext,i,

  .. math:: F_{wood} = \sum_i F_{ext,i} − m g  \quad [N]

  whose z component is the kerf floor's normal force and whose x, y components are the
  friction (the saw's acceleration is neglected: at 1 Hz strokes of ±0.1 m, m a ≲ 0.02 m g);
* **cut** — how far the blade's lowest edge has gone below the kerf floor's top at the
  start, never decreasing: d = max(d, z_floor − z_edge, 0) [m] (the wood's compression at
  contact is in it; the FSM measures the cut from contact on, so it cancels).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from controllers.robot_model import PandaModel


class SawEstimate(NamedTuple):
    """The saw in W as the hands measure it (:class:`HeldSaw`)."""

    position: np.ndarray  # saw centre [m]
    rotation: np.ndarray  # saw frame orientation (3, 3)
    tilt_deg: float  # angle between the saw's z axis and W's z [deg]
    normal_force: float  # of the kerf floor on the blade [N]
    friction_force: np.ndarray  # of the wood on the blade, x and y [N] (3,), z = 0
    cut_depth: float  # [m]


def rotation_midpoint(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation halfway from ``a`` to ``b`` along the geodesic: a exp(½ log(aᵀ b))."""
    return a @ pin.exp3(0.5 * pin.log3(a.T @ b))


class HeldSaw:
    """Estimates the saw from the arms holding it (module docstring).

    Args:
        models: the two arms' Pinocchio models (base placed in W).
        handles: each hand's placement in the saw frame.
        mass: the saw's mass [kg]; ``gravity``: W's gravity [m/s²] (3,).
        floor_top: the kerf floor's top at the start [m] (W's z).
        edge_below_centre: the blade's lowest edge below the saw centre, level [m].
    """

    def __init__(
        self,
        models: dict[str, PandaModel],
        handles: dict[str, pin.SE3],
        mass: float,
        gravity: np.ndarray,
        floor_top: float,
        edge_below_centre: float,
    ):
        self.models = models
        self.grasps = {name: handle.inverse() for name, handle in handles.items()}
        self.weight = mass * np.asarray(gravity, dtype=float)  # m g [N]
        self.floor_top = floor_top
        self.edge = edge_below_centre
        self.cut_depth = 0.0

    def estimate(self, q: dict[str, np.ndarray], external_force: np.ndarray) -> SawEstimate:
        """The saw from every arm's joint angles [rad] and the sum of the hands' measured
        external forces Σ F_ext,i [N] (3,) in W; advances the cut."""
        a, b = (
            self.models[name].end_effector_placement(q[name]) * grasp
            for name, grasp in self.grasps.items()
        )
        rotation = rotation_midpoint(a.rotation, b.rotation)
        position = 0.5 * (a.translation + b.translation)
        tilt = math.degrees(math.acos(min(max(rotation[2, 2], -1.0), 1.0)))
        edge_z = position[2] - self.edge * rotation[2, 2]
        self.cut_depth = max(self.cut_depth, self.floor_top - edge_z, 0.0)
        wood = external_force - self.weight
        friction = np.array([wood[0], wood[1], 0.0])
        return SawEstimate(position, rotation, tilt, float(wood[2]), friction, self.cut_depth)
