import pytest

import uavtrack


@pytest.fixture(scope="session")
def vehicle_spec():
    return uavtrack.sample_spec("Town05", 11, "vehicle", "suitable")


@pytest.fixture(scope="session")
def pedestrian_spec():
    return uavtrack.sample_spec("Town10HD", 12, "pedestrian", "close")


@pytest.fixture
def one_torch_thread():
    """torch on one intra-op thread: one reduction order for the bit-for-bit comparisons, and
    no oversubscription of the two cores."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
