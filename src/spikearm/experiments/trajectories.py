"""The random trajectories the studies run (`evaluate`, `robustness`), one stream for all."""

import numpy as np

MIN_POINTS, MAX_POINTS = 3, 6
"""Length of a random trajectory."""


def random_trajectory(k: int, coarse: int, points: int | None = None) -> tuple:
    """Trajectory `k` (its seed): `points` coarse cells (None: MIN_POINTS to MAX_POINTS), no point
    twice in a row, at least one change of direction."""
    rng = np.random.default_rng(k)
    while True:
        n = int(rng.integers(MIN_POINTS, MAX_POINTS + 1)) if points is None else points
        pts = [int(rng.integers(coarse))]
        while len(pts) < n:
            p = int(rng.integers(coarse))
            if p != pts[-1]:
                pts.append(p)
        steps = np.sign(np.diff(pts))
        if np.any(steps[1:] != steps[:-1]):
            return tuple(pts)
