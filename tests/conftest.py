import numpy as np
import pytest

from quadformation.config.vehicle import QuadrotorParams


@pytest.fixture
def params() -> QuadrotorParams:
    return QuadrotorParams()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20201214)
