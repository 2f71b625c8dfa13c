"""Fit the calibration table's factors to the shared real-chip recordings.

Objective: squared log-ratios (simulated / recorded) of each population's median spike count and
median last-spike time, plus, for the populations in PER_CASE, the squared log-ratio of every
neuron's count in every case (so off-target winners, missed or spurious AND outputs, and an
inhibitor that answers one input weaker than the other cost smoothly) and, for the AND's relays,
inhibitors and output (TIMED), of its last-spike time and its spikes in the onset window
(recordings.EARLY_MS), on the chip model without mismatch (the factors describe the nominal chip).
Minimised by differential evolution over the logarithms of the factors (seeded, reproducible).
The per-neuron share of the device mismatch is fitted to how far the recorded units of one
population spread (`fit_neuron_mismatch`).
"""

from dataclasses import replace
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq, differential_evolution
from tqdm import tqdm

from ..dynapse2.calibration import CALIBRATION, Calibration
from . import recordings
from .protocol import RunSettings

AND_INPUTS = ("cmprobp", "cmprefp", "linh")
"""The coarse AND's relays and local inhibitor: their balance in the onset window is the AND."""

TIMED = AND_INPUTS + ("cmpout",)
"""Populations whose per-case last-spike time and onset-window spikes are fitted too: the AND
decides in its first milliseconds (the chip's output fires within 2 ms of the onset)."""

PER_CASE = ("inR", "cmpout") + AND_INPUTS
"""Populations whose per-case, per-neuron counts are fitted, not only their medians: the gates
(what the networks decide) and the AND's inputs."""

NEURON_MISMATCH = ("neuron_mismatch", None)
"""The factor (and the stage in STAGES) of the per-neuron share of the mismatch (`fit_neuron_mismatch`)."""


class Stage(NamedTuple):
    """One fit stage: a recording, the populations scored (None = all), the search half-width in
    natural-log units around the starting table, whether the paper's sweeps must also come out
    right, and the factors fitted."""

    recording: str
    populations: tuple | None
    span: float
    constrained: bool
    factors: tuple


STAGES = (
    Stage("wta_ring4_offset1", None, 1.0, False,
          (("efficacy", "AMPA"), ("synapse_tau", None), ("refractory", None), ("leak", None))),
    Stage("comparator_4pos", ("cmprobp", "cmprefp", "linh"), 1.0, False,
          (("efficacy", "NMDA"), ("core_efficacy", (2, "AMPA")), ("core_synapse_tau", (2, "AMPA")),
           ("core_synapse_tau", (2, "NMDA")), ("core_refractory", 2))),
    NEURON_MISMATCH,
    Stage("comparator_4pos", None, 1.0, True,
          (("efficacy", "GABA"), ("core_efficacy", (2, "SHUNT")), ("delay_capacitance_F", None),
           ("core_synapse_tau", (2, "SHUNT")), ("core_synapse_tau", (2, "GABA")), ("core_efficacy", (2, "AMPA")))),
)
"""Fit order. Each stage fits only the factors its data constrain, holding the ones fitted
before: core 0's synapse, refractory and membrane factors from the WTA; then core 2's relays and
inhibitors; then the per-neuron mismatch from the spread across units; then the AND's
inhibition on core 2, with core 2's AMPA again (it also drives the output AND's inhibitor).
The recording alone leaves that last stage loose (its AND fires 2 spikes), so it must also make
the paper's comparator sweep (with the biases of their comparator experiment) and full-network
sweep (the full network's) right on the nominal chip and on MISMATCH_SEEDS."""

SWEEP_ERROR_COST = 1.0
"""Cost of one wrong case of the paper's sweeps (a 2-vs-3-spike miss on the recording costs ≈ 0.1)."""


def get(cal: Calibration, factor) -> float:
    field, key = factor
    value = getattr(cal, field)
    return float(value if key is None else value.get(key, 1.0))


def put(cal: Calibration, factor, value: float) -> Calibration:
    field, key = factor
    if key is None:
        return replace(cal, **{field: float(value)})
    return replace(cal, **{field: {**getattr(cal, field), key: float(value)}})


MISMATCH_SEEDS = (1, 2, 3, 4)
"""Chip instances (CV 0.2) on which the paper's sweeps are also scored in the last stage, so that
the AND sits in the middle of its window rather than on an edge of it."""

SPREAD_SEEDS = range(8)
"""Chip instances over which the model's spread across units is averaged."""


def sweep_errors(cal: Calibration, instances=None) -> int:
    """Wrong cases of the paper's comparator and full-network sweeps (C = F = 4) on the nominal
    chip and on MISMATCH_SEEDS at CV 0.2 (or on `instances`, a list of (seed, cv))."""
    from .montecarlo import comparator_case_correct, interpolator_case_errors
    from .sweeps import sweep_comparator, sweep_interpolator

    wrong = 0
    for seed, cv in instances or [(0, 0.0)] + [(s, 0.2) for s in MISMATCH_SEEDS]:
        settings = RunSettings(seed=seed, mismatch_cv=cv, calibration=cal)
        wrong += sum(not comparator_case_correct(case) for case in sweep_comparator(4, settings).cases)
        result = sweep_interpolator(4, 4, 1, None, settings)
        wrong += sum(interpolator_case_errors(case, result.header) for case in result.cases)
    return wrong


def _mean_spread(case_lists) -> float:
    values = []
    for cases in case_lists:
        s = recordings.spread(cases)
        values += [s[p] for p in recordings.SPREAD_POPULATIONS if p in s]
    return float(np.mean(values))


def unit_spread(cal: Calibration, cv=0.2, seeds=SPREAD_SEEDS) -> float:
    """The model's spread across units (mean over the recordings' SPREAD_POPULATIONS and `seeds`)."""
    return _mean_spread(recordings.simulate(name, RunSettings(seed=seed, mismatch_cv=cv, calibration=cal))
                        for seed in seeds for name in recordings.NAMES)


def chip_unit_spread() -> float:
    """The recorded chip's spread across units (mean over the SPREAD_POPULATIONS)."""
    return _mean_spread(recordings.load(name) for name in recordings.NAMES)


def fit_neuron_mismatch(cal: Calibration, cv=0.2, seeds=SPREAD_SEEDS) -> float:
    """The share of `cv` for per-neuron circuits at which the model's units spread as the chip's.

    The spread grows with the share (CAM-entry mismatch alone gives a floor); solved by Brent's
    method on the log-ratio of model to chip spread."""
    target = chip_unit_spread()
    gap = lambda share: np.log(unit_spread(put(cal, NEURON_MISMATCH, share), cv, seeds) / target)  # noqa: E731
    if gap(0.0) >= 0:
        return 0.0
    return float(brentq(gap, 0.0, 1.0, xtol=0.01))


def _log_ratio(sim, rec):
    return np.log((sim + 1.0) / (rec + 1.0))


def cost(cal: Calibration, names=recordings.NAMES, populations=None) -> float:
    """The fit objective for one calibration table over recordings `names` (all populations by default)."""
    settings = RunSettings(mismatch_cv=0.0, calibration=cal)
    total = 0.0
    for name in names:
        recorded, simulated = recordings.load(name), recordings.simulate(name, settings)
        scored = lambda pop: populations is None or pop in populations  # noqa: E731
        sim_summary = recordings.summary(simulated)
        for pop, rec in recordings.summary(recorded).items():
            if scored(pop):
                sim = sim_summary.get(pop, {"count": 0.0, "duration_ms": 0.0})
                total += _log_ratio(sim["count"], rec["count"]) ** 2
                total += _log_ratio(sim["duration_ms"], rec["duration_ms"]) ** 2
        for rec_case, sim_case in zip(recorded, simulated):
            for key in set(rec_case.neurons) | set(sim_case.neurons):
                if key[0] in PER_CASE and scored(key[0]):
                    rec_n, sim_n = (case.neurons.get(key, (0, 0.0, 0)) for case in (rec_case, sim_case))
                    total += _log_ratio(sim_n[0], rec_n[0]) ** 2
                    if key[0] in TIMED:
                        total += _log_ratio(max(sim_n[1], 0.0), max(rec_n[1], 0.0)) ** 2
                        total += _log_ratio(sim_n[2], rec_n[2]) ** 2
    return total


def _with(cal, factors, log_values):
    for f, v in zip(factors, np.exp(log_values)):
        cal = put(cal, f, v)
    return cal


def _stage_objective(log_values, cal, name, populations, constrained, factors):
    table = _with(cal, factors, log_values)
    total = cost(table, (name,), populations)
    return total + SWEEP_ERROR_COST * sweep_errors(table) if constrained else total


def fit(start: Calibration = CALIBRATION, generations=12, population=12, seed=0, workers=2,
        progress=True, stages=STAGES) -> tuple:
    """Fit the STAGES in order by differential evolution over log-factors around `start`.

    Spike counts are integers, so each objective is piecewise constant: a population-based
    search is used instead of a local simplex. A stage keeps its starting values unless the
    search beats them. The NEURON_MISMATCH stage solves `fit_neuron_mismatch`.
    Returns (fitted Calibration, total cost, per-stage costs).
    """
    cal, stage_costs = start, []
    for stage in tqdm(stages, desc="calibrate", disable=not progress, leave=False):
        if stage == NEURON_MISMATCH:
            share = fit_neuron_mismatch(cal)
            cal = put(cal, NEURON_MISMATCH, share)
            stage_costs.append(np.log(unit_spread(cal) / chip_unit_spread()) ** 2)
            continue
        x0 = np.log([get(cal, f) for f in stage.factors])
        args = (cal, stage.recording, stage.populations, stage.constrained, stage.factors)
        res = differential_evolution(
            _stage_objective, list(zip(x0 - stage.span, x0 + stage.span)), args=args, x0=x0, maxiter=generations,
            popsize=population, seed=seed, workers=workers, updating="deferred", polish=False, tol=0, atol=0,
        )
        before = _stage_objective(x0, *args)
        if res.fun < before:
            cal = _with(cal, stage.factors, res.x)
        stage_costs.append(min(res.fun, before))
    return cal, cost(cal), stage_costs
