"""The Franka Panda as the controllers see it: Pinocchio model, end-effector frame, limits.

The description comes from the installed ``example-robot-data`` package (located through its
distribution metadata, never a hard-coded prefix). Both Pinocchio and the simulator load the
*same* derived URDF, written by :func:`locked_panda_urdf`: mesh ``package://`` URIs resolved to
absolute paths, and the two finger joints turned ``fixed`` at their closed position (the
hand grips a saw handle, the fingers do not move). At finger position 0 a fixed joint has the
prismatic joint's origin, so this locking is exact.
"""

from __future__ import annotations

import functools
import hashlib
import re
import tempfile
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

import numpy as np
import pinocchio as pin

from framework.core.errors import RobotModelError
from framework.core.npz_io import write_atomic

#: Joint torque limits of the Panda [N·m] (Franka datasheet).
PANDA_TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Torque rate limit [N·m/s] (Franka datasheet: 1000 N·m/s on every joint).
PANDA_TORQUE_RATE_LIMIT = 1000.0
#: The tool centre point between the fingertips; the saw handle is held here.
EE_FRAME = "panda_hand_tcp"
#: A comfortable configuration [rad] (franka_ros "ready" pose).
NEUTRAL_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])

_DESCRIPTION = "cmeel.prefix/share/example-robot-data/robots/panda_description"
_FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


def panda_description_dir() -> Path:
    """Folder of the Panda description installed by ``example-robot-data``."""
    try:
        dist = distribution("example-robot-data")
    except PackageNotFoundError:
        raise RobotModelError(
            "example-robot-data is not installed; `pip install example-robot-data==6.0.0`"
        ) from None
    path = Path(str(dist.locate_file(_DESCRIPTION)))
    if not (path / "urdf" / "panda.urdf").is_file():
        raise RobotModelError(f"example-robot-data has no Panda URDF under {path}")
    return path


def panda_urdf_path() -> Path:
    """The original ``panda.urdf`` of example-robot-data (fingers free, package:// meshes)."""
    return panda_description_dir() / "urdf" / "panda.urdf"


def _lock_fingers(urdf: str, description_dir: Path) -> str:
    urdf = urdf.replace(
        "package://example-robot-data/robots/panda_description/", f"{description_dir}/"
    )
    for joint in _FINGER_JOINTS:
        pattern = re.compile(rf'(<joint name="{joint}" type=)"prismatic"')
        urdf, n = pattern.subn(r'\1"fixed"', urdf)
        if n != 1:
            raise RobotModelError(f"{joint} not found as a prismatic joint in panda.urdf")
    return urdf


@functools.cache
def locked_panda_urdf() -> Path:
    """Path of the derived URDF (absolute meshes, fingers fixed) shared by Pinocchio and PyBullet.

    Written once per content into the temp folder (atomically), then reused.
    """
    description = panda_description_dir()
    text = _lock_fingers(panda_urdf_path().read_text(encoding="utf-8"), description)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / f"stiffcast-panda-{digest}"
    target = folder / "panda_locked_fingers.urdf"
    if not target.is_file():
        write_atomic(target, lambda f: f.write(text.encode("utf-8")))
    return target


def base_placement(position: tuple[float, float, float], yaw_deg: float) -> pin.SE3:
    """oMb: a robot base at ``position`` [m] in W, rotated by ``yaw_deg`` [deg] about W's z."""
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, np.deg2rad(yaw_deg)), np.asarray(position, float))


@dataclass
class PandaModel:
    """Pinocchio model and data of one Panda, with its limits.

    Attributes:
        model, data: Pinocchio model (7 revolute joints, base placed in W) and its workspace.
        ee_frame_id: Index of :data:`EE_FRAME` in ``model.frames``.
        q_min, q_max: Joint position limits [rad] (7,).
        dq_max: Joint velocity limits [rad/s] (7,).
        tau_max: Joint torque limits [N·m] (7,).
    """

    model: pin.Model
    data: pin.Data
    ee_frame_id: int
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    tau_max: np.ndarray

    @classmethod
    def load(cls, base_placement: pin.SE3 | None = None) -> PandaModel:
        """Load the locked-finger Panda; ``base_placement`` is the base pose in W (oMb)."""
        model = pin.buildModelFromUrdf(str(locked_panda_urdf()))
        if model.nq != 7:
            raise RobotModelError(f"expected 7 joints after locking the fingers, got {model.nq}")
        if base_placement is not None:
            model.jointPlacements[1] = base_placement * model.jointPlacements[1]
        if not model.existFrame(EE_FRAME):
            raise RobotModelError(f"frame {EE_FRAME!r} missing from the Panda model")
        return cls(
            model=model,
            data=model.createData(),
            ee_frame_id=model.getFrameId(EE_FRAME),
            q_min=model.lowerPositionLimit.copy(),
            q_max=model.upperPositionLimit.copy(),
            dq_max=model.velocityLimit.copy(),
            tau_max=model.effortLimit.copy(),
        )

    def end_effector_placement(self, q: np.ndarray) -> pin.SE3:
        """oMf of the end-effector frame at ``q`` (forward kinematics) [m, rotation]."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).copy()

    def end_effector_position(self, q: np.ndarray) -> np.ndarray:
        """The end-effector frame's position [m] (3,) in W at ``q``, a new array (the
        episode's every tick: no SE3 copied)."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).translation
