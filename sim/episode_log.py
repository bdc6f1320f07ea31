"""The per-episode log: preallocated arrays sampled at ``logging.rate_hz``, saved as ``log.npz``.

Keys (T = number of samples; robot keys come as ``A_…`` and ``B_…``):

==========================  =========  ==================================================
key                         shape      meaning
==========================  =========  ==================================================
t                           (T,)       time [s]
phase                       (T,)       FSM phase index into ``phase_names``
stroke, direction           (T,)       stroke index (−1 outside), −1 A pulls / +1 B pulls
saw_position                (T, 3)     saw centre [m]
tilt_deg                    (T,)       angle between the saw's z axis and W's z [deg]
normal_force                (T,)       kerf floor on blade [N]
friction_force              (T, 3)     friction on the blade [N]
cut_depth                   (T,)       [m]
S_position, S_desired       (T, 3)     TCP and its reference [m]
S_error                     (T, 3)     E = x_d − x [m]
S_reactive_force            (T, 3)     F = K e + D ė [N] (impedance part, no feed-forward;
                                       NaN when the controller does not report it)
S_grasp_force               (T, 3)     measured force of the hand on the saw [N]
S_grasp_moment              (T, 3)     measured moment of the hand on the saw [N·m]
S_grasp_slip                (T,)       distance TCP – handle point [m] (0 = rigid grasp)
S_stiffness_commanded       (T, 3, 3)  K from the stiffness source [N/m]
S_stiffness_applied         (T, 3, 3)  K after the energy tank [N/m]
S_tau                       (T, 7)     applied torque [N·m]
S_tank_level                (T,)       energy tank [J] (NaN without tank)
S_qp_solved                 (T,)       the QP needed a solve this tick
S_dropped                   (T,)       the control tick was dropped (the arm kept the last τ)
S_safety_stop               (T,)       the safety layer drives the arm (safe-stop torque)
==========================  =========  ==================================================
"""

from __future__ import annotations

import numpy as np

from controllers.sawing_fsm import Phase

PHASE_NAMES = [ph.value for ph in Phase]
PHASE_INDEX = {ph: i for i, ph in enumerate(Phase)}

_COMMON = {
    "t": (),
    "phase": (),
    "stroke": (),
    "direction": (),
    "saw_position": (3,),
    "tilt_deg": (),
    "normal_force": (),
    "friction_force": (3,),
    "cut_depth": (),
}
_PER_ROBOT = {
    "position": (3,),
    "desired": (3,),
    "error": (3,),
    "reactive_force": (3,),
    "grasp_force": (3,),
    "grasp_moment": (3,),
    "grasp_slip": (),
    "stiffness_commanded": (3, 3),
    "stiffness_applied": (3, 3),
    "tau": (7,),
    "tank_level": (),
    "qp_solved": (),
    "dropped": (),
    "safety_stop": (),
}


class EpisodeLog:
    """Fixed-size arrays filled row by row; :meth:`arrays` trims them to the rows written.

    Writers take the columns once (:attr:`common`, :meth:`robot`) and assign
    ``columns[key][row] = value`` for the row index :meth:`next_row` returned.
    """

    def __init__(self, capacity: int, robots: tuple[str, ...]):
        self.common = {key: np.full((capacity, *shape), np.nan) for key, shape in _COMMON.items()}
        self._robots = {
            robot: {key: np.full((capacity, *shape), np.nan) for key, shape in _PER_ROBOT.items()}
            for robot in robots
        }
        self.rows = 0

    def robot(self, name: str) -> dict[str, np.ndarray]:
        """The per-robot columns of robot ``name``, by key without the ``S_`` prefix."""
        return self._robots[name]

    def next_row(self) -> int:
        """Index of the next row to write."""
        self.rows += 1
        return self.rows - 1

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: v[: self.rows] for k, v in self.common.items()}
        for robot, columns in self._robots.items():
            out.update({f"{robot}_{k}": v[: self.rows] for k, v in columns.items()})
        out["phase_names"] = np.array(PHASE_NAMES)
        return out
