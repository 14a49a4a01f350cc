import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.station.scenario import Scenario, load_scenario


@pytest.fixture
def paper() -> Scenario:
    """The paper's scenario as shipped."""
    return load_scenario()


@pytest.fixture
def two_link() -> MultibodyPlant:
    return make_model_plant("two_link.sdf")


@pytest.fixture
def rng():
    return np.random.default_rng(20221)
