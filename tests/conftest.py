import pytest

from spikearm.experiments.protocol import RunSettings


@pytest.fixture
def nominal():
    """The calibrated chip without mismatch."""
    return RunSettings(seed=0, mismatch_cv=0.0)
