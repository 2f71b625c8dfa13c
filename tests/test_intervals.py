"""The one interval module: Wilson for rates, a percentile bootstrap for means that never leaves
the values' range (so never below 0 for counts)."""

import numpy as np
import pytest

from spikearm.experiments.intervals import bootstrap_ci95, wilson_ci95


def test_a_mean_of_rare_counts_keeps_its_interval_at_or_above_zero():
    """3 stops beyond a turn in 40 runs (as `stepped` has, docs/robot.md): the normal interval
    0.075 ± 0.082 reached −0.008; the bootstrap's stays in [0, 1] and holds the mean."""
    counts = [1, 1, 1] + [0] * 37
    lo, hi = bootstrap_ci95(counts)
    assert 0.0 <= lo < np.mean(counts) < hi <= 1.0


def test_the_bootstrap_interval_is_the_same_every_time_and_a_lone_value_is_its_own():
    values = np.random.default_rng(5).normal(10.0, 2.0, 30)
    assert bootstrap_ci95(values) == bootstrap_ci95(list(values))
    lo, hi = bootstrap_ci95(values)
    half = 1.96 * values.std(ddof=1) / np.sqrt(values.size)  # the normal interval, for scale
    assert lo == pytest.approx(values.mean() - half, abs=0.3 * half)
    assert hi == pytest.approx(values.mean() + half, abs=0.3 * half)
    assert bootstrap_ci95([4.2]) == (4.2, 4.2) and bootstrap_ci95([0.1] * 3) == (0.1, 0.1)
    with pytest.raises(ValueError, match="at least one value"):
        bootstrap_ci95([])


def test_wilson_interval_of_none_and_all():
    assert wilson_ci95(0, 0) == (0.0, 1.0)
    lo, hi = wilson_ci95(40, 40)
    assert hi == 1.0 and 0.9 < lo < 0.92  # 40 of 40: 0.912 (tabulated)
