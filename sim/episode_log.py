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
from numba import njit

from controllers.sawing_fsm import Phase
from framework.core.errors import StiffcastError
from framework.core.npz_io import read_npz
from framework.core.packed_layout import field_view, packed_layout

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

#: Each per-robot key's (first column, shape) in a robot's row of the log table.
ROBOT_LAYOUT, ROBOT_ROW_WIDTH = packed_layout(_PER_ROBOT.items())
# first columns as plain module constants: Numba freezes them into write_robot_row
_Q, _DQ, _POSITION, _DESIRED, _ERROR, _FEEDFORWARD = (
    ROBOT_LAYOUT[k][0] for k in ("q", "dq", "position", "desired", "error", "feedforward")
)
_REACTIVE_REPORTED, _GRASP_FORCE, _GRASP_MOMENT, _GRASP_SLIP = (
    ROBOT_LAYOUT[k][0]
    for k in ("reactive_force_reported", "grasp_force", "grasp_moment", "grasp_slip")
)
_K_COMMANDED, _K_REPORTED, _TAU, _TANK, _QP_SOLVED, _DROPPED, _SAFETY_STOP = (
    ROBOT_LAYOUT[k][0]
    for k in (
        "stiffness_commanded",
        "stiffness_reported",
        "tau",
        "tank_level",
        "qp_solved",
        "dropped",
        "safety_stop",
    )
)


@njit(cache=True)
def write_robot_row(
    table,
    row,
    q,
    dq,
    x,
    desired,
    wrench_ff,
    tau,
    grasp_wrench,
    tcp,
    handle,
    stiffness_commanded,
    stiffness_reported,
    reactive_reported,
    tank_level,
    qp_solved,
    dropped,
    safety_stop,
):
    """One robot's row of the log (module docstring) in one call: the error x_d − x, the
    feed-forward force (``wrench_ff[:3]``), the grasp's wrench and slip |tcp − handle| [m];
    the controller's reports (reported K, reactive force, tank level, QP solved) NaN where it
    does not make them."""
    out = table[row]
    for i in range(7):
        out[_Q + i] = q[i]
        out[_DQ + i] = dq[i]
        out[_TAU + i] = tau[i]
    slip = 0.0
    for i in range(3):
        out[_POSITION + i] = x[i]
        out[_DESIRED + i] = desired[i]
        out[_ERROR + i] = desired[i] - x[i]
        out[_FEEDFORWARD + i] = wrench_ff[i]
        out[_REACTIVE_REPORTED + i] = reactive_reported[i]
        out[_GRASP_FORCE + i] = grasp_wrench[i]
        out[_GRASP_MOMENT + i] = grasp_wrench[3 + i]
        slip += (tcp[i] - handle[i]) ** 2
        for j in range(3):
            out[_K_COMMANDED + 3 * i + j] = stiffness_commanded[i, j]
            out[_K_REPORTED + 3 * i + j] = stiffness_reported[i, j]
    out[_GRASP_SLIP] = np.sqrt(slip)
    out[_TANK] = tank_level
    out[_QP_SOLVED] = qp_solved
    out[_DROPPED] = dropped
    out[_SAFETY_STOP] = safety_stop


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

    The common keys are columns written as ``columns[key][row] = value`` (:attr:`common`);
    each robot's keys are the columns of one table (:meth:`table`, ``ROBOT_LAYOUT``), written
    a row at a time by :func:`write_robot_row`, and read by key through :meth:`robot`. The
    row index is the one :meth:`next_row` returned.
    """

    def __init__(self, capacity: int, robots: tuple[str, ...]):
        self.common = {key: np.full((capacity, *shape), np.nan) for key, shape in _COMMON.items()}
        self._tables = {robot: np.full((capacity, ROBOT_ROW_WIDTH), np.nan) for robot in robots}
        self.rows = 0

    def table(self, name: str) -> np.ndarray:
        """Robot ``name``'s log table (capacity, ``ROBOT_ROW_WIDTH``)."""
        return self._tables[name]

    def robot(self, name: str) -> dict[str, np.ndarray]:
        """The per-robot columns of robot ``name`` (views of its table), by key without the
        ``S_`` prefix."""
        table = self._tables[name]
        return {key: field_view(table, *place) for key, place in ROBOT_LAYOUT.items()}

    def next_row(self) -> int:
        """Index of the next row to write."""
        self.rows += 1
        return self.rows - 1

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: v[: self.rows] for k, v in self.common.items()}
        for robot in self._tables:
            columns = self.robot(robot)
            out.update(
                {f"{robot}_{k}": np.ascontiguousarray(v[: self.rows]) for k, v in columns.items()}
            )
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
