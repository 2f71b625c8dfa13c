"""The package docstring's pipeline (spec → instance → simulate; place → export; task → run → plot)
runs as written and gives what it says."""

import doctest

import spikearm


def test_the_package_docstring_pipeline_runs_as_written():
    failed, attempted = doctest.testmod(spikearm, optionflags=doctest.ELLIPSIS, report=True)
    assert attempted >= 15 and failed == 0, f"{failed} of {attempted} doctest examples failed (output above)"
