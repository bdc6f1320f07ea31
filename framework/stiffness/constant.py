"""The ``constant`` stiffness source: one fixed matrix for the whole episode."""

from __future__ import annotations

import numpy as np
import pydantic

from framework.core.stiffness_source import SourceContext, StiffnessSource, check_stiffness_matrix

Row = tuple[float, float, float]


class ConstantStiffnessParams(pydantic.BaseModel):
    """Exactly one of ``diagonal`` ([K_x, K_y, K_z] in N/m) or ``matrix`` (3×3, N/m)."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    diagonal: (
        tuple[pydantic.NonNegativeFloat, pydantic.NonNegativeFloat, pydantic.NonNegativeFloat]
        | None
    ) = None
    matrix: tuple[Row, Row, Row] | None = None

    @pydantic.model_validator(mode="after")
    def _one_form(self) -> ConstantStiffnessParams:
        if (self.diagonal is None) == (self.matrix is None):
            raise ValueError("give exactly one of 'diagonal' or 'matrix'")
        if self.matrix is not None:
            check_stiffness_matrix(np.array(self.matrix))
        return self

    def as_matrix(self) -> np.ndarray:
        """K (3, 3) [N/m]."""
        if self.diagonal is not None:
            return np.diag(np.array(self.diagonal, dtype=float))
        return np.array(self.matrix, dtype=float)


class ConstantStiffness(StiffnessSource):
    """K(x, t) = K₀, a symmetric positive semidefinite matrix from the config."""

    Params = ConstantStiffnessParams

    def __init__(self, params: ConstantStiffnessParams, context: SourceContext):
        super().__init__(params, context)
        self._k = params.as_matrix()
        self._k.setflags(write=False)

    def stiffness(self, position: np.ndarray, t: float) -> np.ndarray:
        return self._k
