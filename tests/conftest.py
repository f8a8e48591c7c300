import pytest

import uavtrack


@pytest.fixture(scope="session")
def vehicle_spec():
    return uavtrack.sample_spec("Town05", 11, "vehicle", "suitable")


@pytest.fixture(scope="session")
def pedestrian_spec():
    return uavtrack.sample_spec("Town10HD", 12, "pedestrian", "close")
