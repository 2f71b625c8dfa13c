"""Device mismatch: frozen per-circuit multiplicative draws with a given coefficient of variation."""

import numpy as np

DEFAULT_CV = 0.2
"""Mismatch coefficient of variation of a simulated chip unless told otherwise (DYNAP-SE2's circuits show about 0.2)."""


def check_cv(cv):
    if not (isinstance(cv, (int, float)) and np.isfinite(cv) and 0 <= cv < 1):
        raise ValueError(
            f"mismatch CV {cv!r} is out of range: it must be in [0, 1) "
            f"(0 disables mismatch; DYNAP-SE2 circuits show about 0.2)"
        )


def factors(rng: np.random.Generator, cv: float, shape) -> np.ndarray:
    """Log-normal factors with mean 1 and coefficient of variation `cv` (all ones for cv = 0)."""
    if cv == 0:
        return np.ones(shape)
    sigma = np.sqrt(np.log1p(cv * cv))
    return rng.lognormal(-sigma * sigma / 2, sigma, shape)
