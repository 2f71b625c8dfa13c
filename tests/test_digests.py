"""The code reproduces the recorded reference runs bit for bit (tests/digests.py): the paper's
sweeps, closed loops on one and four joints, and the remote loop against a lock-step robot."""

import json

import pytest

import digests

RECORDED = json.loads(digests.FILE.read_text())


@pytest.fixture(scope="module")
def computed():
    return digests.all_digests()


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_reference_run_is_reproduced_exactly(name, computed):
    assert computed[name] == RECORDED[name], f"{name} changed: re-record only if the change is meant to"
