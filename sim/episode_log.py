"""The per-episode log: preallocated arrays sampled at ``logging.rate_hz``, saved as ``log.npz``.

Keys (T = number of samples; robot keys come as ``A_…`` and ``B_…``):

==========================  =========  ==================================================
key                         shape      meaning
==========================  =========  ==================================================
t                           (T,)       time [s]
phase                       (T,)       FSM phase index into ``phase_names``
stroke, direction           (T,)       stroke index (−1 outside), −1 A pulls / +1 B pulls
saw_position                (T, 3)     saw centre [m]
saw_rotation                (T, 3, 3)  saw frame orientation in W (the saw sensed as the backend does)
tilt_deg                    (T,)       angle between the saw's z axis and W's z [deg]
normal_force                (T,)       kerf floor on blade [N]
friction_force              (T, 3)     friction on the blade [N]
cut_depth                   (T,)       [m]
S_q, S_dq                   (T, 7)     joint positions [rad] and velocities [rad/s] (true)
S_position, S_desired       (T, 3)     TCP (from the true q) and its reference [m]
S_error                     (T, 3)     E = x_d − x [m]
S_feedforward               (T, 3)     feed-forward force F_ff of the reference [N]
S_reactive_force            (T, 3)     F = K e + D ė [N], measured by the framework: the
                                       force the applied torque exerts at the TCP, Λ J M⁻¹
                                       (τ − n(q, q̇)), less F_ff (:mod:`sim.measured`)
S_reactive_force_reported   (T, 3)     the same as the controller reports it (diagnostics;
                                       NaN when it does not)
S_grasp_force               (T, 3)     measured force of the hand on the saw [N]
S_grasp_moment              (T, 3)     measured moment of the hand on the saw [N·m]
S_grasp_slip                (T,)       distance TCP – handle point [m] (0 = rigid grasp)
S_stiffness_commanded       (T, 3, 3)  K the framework passed to the controller: the stiffness
                                       source's, after the safety layer's projection [N/m]
S_stiffness_reported        (T, 3, 3)  K the controller reports it applied (diagnostics, e.g.
                                       after an energy tank; NaN when it does not) [N/m]
S_tau                       (T, 7)     applied torque [N·m]
S_tank_level                (T,)       energy tank [J] (reported; NaN without tank)
S_qp_solved                 (T,)       the QP needed a solve this tick (reported)
S_dropped                   (T,)       the control tick was dropped (the arm kept the last τ)
S_safety_stop               (T,)       the safety layer drives the arm (safe-stop torque)
==========================  =========  ==================================================
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers.sawing_fsm import Phase
from framework.core.errors import StiffcastError
from framework.core.npz_io import read_npz

PHASE_NAMES = [ph.value for ph in Phase]
PHASE_INDEX = {ph: i for i, ph in enumerate(Phase)}

_COMMON = {
    "t": (),
    "phase": (),
    "stroke": (),
    "direction": (),
    "saw_position": (3,),
    "saw_rotation": (3, 3),
    "tilt_deg": (),
    "normal_force": (),
    "friction_force": (3,),
    "cut_depth": (),
}
_PER_ROBOT = {
    "q": (7,),
    "dq": (7,),
    "position": (3,),
    "desired": (3,),
    "error": (3,),
    "feedforward": (3,),
    "reactive_force": (3,),
    "reactive_force_reported": (3,),
    "grasp_force": (3,),
    "grasp_moment": (3,),
    "grasp_slip": (),
    "stiffness_commanded": (3, 3),
    "stiffness_reported": (3, 3),
    "tau": (7,),
    "tank_level": (),
    "qp_solved": (),
    "dropped": (),
    "safety_stop": (),
}

#: Per-robot keys that hold a controller's own account (its diagnostics): NaN where it does not
#: report them. Every other key is measured or commanded by the framework and finite in every
#: row (rows before the first command hold the documented defaults: K commanded 0).
REPORTED_KEYS = ("reactive_force_reported", "stiffness_reported", "tank_level", "qp_solved")


def nonfinite_values(log) -> int:
    """How many values of the measured and commanded keys of ``log`` are NaN or ±inf (0 in a
    healthy episode); the reported keys (:data:`REPORTED_KEYS`) are not counted."""
    reported = {f"{r}_{k}" for r in ("A", "B") for k in REPORTED_KEYS}
    return sum(
        int(np.count_nonzero(~np.isfinite(log[k])))
        for k in log
        if k not in reported and np.issubdtype(log[k].dtype, np.number)
    )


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


#: The log keys that show an episode again (``stiffcast replay``, ``stiffcast view``): time and
#: task state, the saw's pose and the cut, each robot's joints, hand, target, error, measured
#: force and commanded stiffness.
REPLAY_KEYS = (
    "t",
    "stroke",
    "phase",
    "saw_position",
    "saw_rotation",
    "cut_depth",
    *(
        f"{robot}_{key}"
        for robot in ("A", "B")
        for key in ("q", "position", "desired", "error", "reactive_force", "stiffness_commanded")
    ),
)


def read_run(folder: Path, keys: tuple[str, ...] = REPLAY_KEYS):
    """(log arrays, config) of a run folder of ``stiffcast run``: its ``log.npz`` (through
    :func:`~framework.core.npz_io.read_npz`) holding ``keys``, and its ``config.resolved.yaml``."""
    from framework.core.config import load_config

    log_path, config_path = folder / "log.npz", folder / "config.resolved.yaml"
    for path in (log_path, config_path):
        if not path.is_file():
            raise StiffcastError(f"{path}: missing (not a run folder of stiffcast run?)")
    log = read_npz(log_path)
    missing = [k for k in keys if k not in log]
    if missing:
        raise StiffcastError(
            f"{log_path}: lacks {', '.join(missing)} (logged by an older version?)"
        )
    if len(log["t"]) == 0:
        raise StiffcastError(f"{log_path}: the log has no rows")
    return log, load_config(config_path, []).config
