"""The stiffness-source plugin contract."""

from __future__ import annotations

import abc
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pydantic

#: Eigenvalues above ``-SPD_TOLERANCE * max(1, |λ|max)`` count as non-negative.
SPD_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SourceContext:
    """What a stiffness source knows of where it runs.

    Attributes:
        robot: Robot name in the experiment ("A" or "B").
        config_dir: Folder of the experiment file; relative paths in params resolve here.
        dt: Control period [s].
        planned_path: The robot's TCP positions (N, 3) [m] in W along the planned strokes (the
            sawing FSM's reference at the control rate), when the framework knows them; a
            learned source maps this path onto its model's inputs.
    """

    robot: str
    config_dir: Path
    dt: float
    planned_path: np.ndarray | None = None


class StiffnessSource(abc.ABC):
    """Maps the end-effector position in W (and time) to a 3×3 translational stiffness [N/m].

    Subclasses define ``Params`` (a pydantic model with ``extra="forbid"``) and implement
    :meth:`stiffness`. They are created once per robot and episode, then queried every tick.
    """

    Params: ClassVar[type[pydantic.BaseModel]]

    def __init__(self, params: pydantic.BaseModel, context: SourceContext):
        self.params = params
        self.context = context

    def reset(self) -> None:  # noqa: B027 — optional hook, stateless sources need nothing
        """Forget any internal state (filters) before a new episode."""

    @abc.abstractmethod
    def stiffness(self, position: np.ndarray, t: float) -> np.ndarray:
        """Translational stiffness K (3, 3) [N/m] in W at end-effector ``position`` (3,) [m]."""

    def inside_data(self, position: np.ndarray) -> bool | None:
        """Whether ``position`` (3,) [m] lies where the source has data (a learned source: the
        demonstrated input box); ``None`` (the default): it cannot tell. The transfer check
        reports the fraction of the planned path inside."""
        return None

    def describe_input_map(self) -> str | None:
        """How the robot's TCP maps onto the source's inputs, for the transfer check; ``None``
        (the default): not a learned source."""
        return None


def check_stiffness_matrix(matrix: np.ndarray) -> np.ndarray:
    r"""Return ``matrix`` as a float (3, 3) array if it is a valid stiffness, else raise.

    Valid means symmetric (to 1e-9 relative) and positive semidefinite,
    :math:`\lambda_{min}(K) \ge 0` — the paper uses :math:`K_x = 0`, so semidefinite is allowed.

    Raises:
        ValueError: naming the violated property and the offending eigenvalue.
    """
    k = np.asarray(matrix, dtype=float)
    if k.shape != (3, 3):
        raise ValueError(f"stiffness must be 3x3, got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise ValueError("stiffness has non-finite entries")
    scale = max(1.0, float(np.max(np.abs(k))))
    if np.max(np.abs(k - k.T)) > 1e-9 * scale:
        raise ValueError("stiffness must be symmetric")
    lam_min = float(np.linalg.eigvalsh(k)[0])
    if lam_min < -SPD_TOLERANCE * scale:
        raise ValueError(
            f"stiffness must be positive semidefinite; smallest eigenvalue {lam_min:.6g} N/m"
        )
    return k
