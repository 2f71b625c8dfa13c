"""95 % intervals, one way each: Wilson's for a rate (a count of successes in n), a percentile
bootstrap for a mean — which stays inside the values' range, so a mean of counts or of
non-negative quantities never gets an interval below 0."""

import math

import numpy as np

Z_95 = 1.959963984540054
"""The standard normal's 97.5 % quantile."""
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
"""The bootstrap's resamples and their seed: the same values give the same interval every time."""


def wilson_ci95(successes: int, n: int) -> tuple:
    """Wilson score interval of a proportion, 95 %."""
    if n == 0:
        return 0.0, 1.0
    p, z2 = successes / n, Z_95 ** 2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z_95 / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_ci95(values) -> tuple:
    """Percentile bootstrap interval of the mean of `values` (a non-empty sequence of numbers),
    95 %: inside [min, max] of the values; a single value, or equal ones, are their own interval."""
    v = np.asarray(values, float)
    if v.size == 0:
        raise ValueError("an interval of the mean needs at least one value")
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = v[rng.integers(0, v.size, (BOOTSTRAP_RESAMPLES, v.size))].mean(axis=1)
    lo, hi = np.clip(np.percentile(means, [2.5, 97.5]), v.min(), v.max())  # a mean's rounding may step outside
    return float(lo), float(hi)
