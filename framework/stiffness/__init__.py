"""Stiffness sources: where each robot's 3×3 translational stiffness comes from, tick by tick."""

from framework.stiffness.base import SourceContext, StiffnessSource, check_stiffness_matrix

__all__ = ["SourceContext", "StiffnessSource", "check_stiffness_matrix"]
