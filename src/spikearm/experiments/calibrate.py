"""Fit the calibration table's factors to the shared real-chip recordings.

Objective: squared log-ratios (simulated / recorded) of each population's median spike count and
median last-spike time, plus, for the gating populations (`inR`, `cmpout`), the squared log-ratio
of every neuron's count in every case (so off-target winners and missed or spurious AND outputs
cost smoothly). Mismatch is off during the fit (the factors describe the nominal chip).
Minimised by differential evolution over the logarithms of the factors (seeded, reproducible).
"""

from dataclasses import replace

import numpy as np
from scipy.optimize import differential_evolution
from tqdm import tqdm

from ..dynapse2.calibration import CALIBRATION, NOMINAL, Calibration
from . import recordings
from .protocol import RunSettings

GATES = ("inR", "cmpout")
"""Populations whose per-case, per-neuron counts are fitted, not only their medians."""

# the factors that are fitted, each a path into Calibration
FACTORS = (
    ("efficacy", "AMPA"), ("efficacy", "NMDA"), ("efficacy", "GABA"), ("efficacy", "SHUNT"),
    ("synapse_tau", None), ("refractory", None), ("delay_capacitance_F", None),
    ("core_efficacy", 2), ("core_refractory", 2),
)


SPANS = {("efficacy", "AMPA"): 1.5, ("efficacy", "NMDA"): 1.5, ("efficacy", "GABA"): 2.0,
         ("efficacy", "SHUNT"): 2.0, ("synapse_tau", None): 1.0, ("refractory", None): 0.7,
         ("delay_capacitance_F", None): 1.5, ("core_efficacy", 2): 0.7, ("core_refractory", 2): 0.5}
"""Search half-width of each factor, in natural-log units around the starting table."""


def get(cal: Calibration, factor) -> float:
    field, key = factor
    value = getattr(cal, field)
    return float(value if key is None else value.get(key, 1.0))


def put(cal: Calibration, factor, value: float) -> Calibration:
    field, key = factor
    if key is None:
        return replace(cal, **{field: float(value)})
    return replace(cal, **{field: {**getattr(cal, field), key: float(value)}})


def _log_ratio(sim, rec):
    return np.log((sim + 1.0) / (rec + 1.0))


def cost(cal: Calibration, dt_s=None) -> float:
    """The fit objective for one calibration table."""
    settings = RunSettings(mismatch_cv=0.0, calibration=cal, **({} if dt_s is None else {"dt_s": dt_s}))
    total = 0.0
    for name in recordings.NAMES:
        recorded, simulated = recordings.load(name), recordings.simulate(name, settings)
        sim_summary = recordings.summary(simulated)
        for pop, rec in recordings.summary(recorded).items():
            sim = sim_summary.get(pop, {"count": 0.0, "duration_ms": 0.0})
            total += _log_ratio(sim["count"], rec["count"]) ** 2
            total += _log_ratio(sim["duration_ms"], rec["duration_ms"]) ** 2
        for rec_case, sim_case in zip(recorded, simulated):
            for key in set(rec_case.neurons) | set(sim_case.neurons):
                if key[0] in GATES:
                    count = lambda case: case.neurons.get(key, (0, 0))[0]  # noqa: E731
                    total += _log_ratio(count(sim_case), count(rec_case)) ** 2
    return total


def table(log_factors) -> Calibration:
    """The calibration table whose FACTORS are exp(log_factors); other cores stay at 1."""
    cal = NOMINAL
    for f, v in zip(FACTORS, np.exp(log_factors)):
        cal = put(cal, f, v)
    return cal


def _objective(log_factors):
    return cost(table(log_factors))


def fit(start: Calibration = CALIBRATION, generations=8, population=4, width=1.0, seed=0,
        workers=2, progress=True) -> tuple:
    """Differential evolution over log-factors within ±`width`·(per-factor span) of `start`.

    Spike counts are integers, so the objective is piecewise constant: a population-based
    search is used instead of a local simplex. Returns (fitted Calibration, final cost).
    """
    x0 = np.log([get(start, f) for f in FACTORS])
    spans = np.array([SPANS[f] for f in FACTORS]) * width
    bar = tqdm(total=generations, desc="calibrate (generations)", disable=not progress, leave=False)
    res = differential_evolution(
        _objective, list(zip(x0 - spans, x0 + spans)), x0=x0, maxiter=generations, popsize=population,
        seed=seed, workers=workers, updating="deferred", polish=False, tol=0, callback=lambda *a, **k: bar.update(1),
    )
    bar.close()
    return table(res.x), float(res.fun)
