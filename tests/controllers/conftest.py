from __future__ import annotations

import numpy as np
import pytest

from controllers.robot_model import PandaModel


@pytest.fixture(scope="module")
def panda() -> PandaModel:
    return PandaModel.load()


def random_q(rng: np.random.Generator, panda: PandaModel, margin: float = 0.3) -> np.ndarray:
    return rng.uniform(panda.q_min + margin, panda.q_max - margin)
