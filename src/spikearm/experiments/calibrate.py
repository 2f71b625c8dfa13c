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

`fit(bounds=...)` keeps every factor within a box around its nominal value (issue #16: BOUNDS,
`fit_bounded`); `factor_ranges` profiles the objective along each factor of a table, the others
held, for the range over which the recordings cannot tell it from the table's value.
"""

from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import numpy as np
import scipy  # scipy.optimize loads on first use (≈1 s): the `spikearm` command starts without it

from ..chip.settings import RunSettings
from ..dynapse2.calibration import CALIBRATION, NOMINAL, TABLES, Calibration
from ..progress import bar, write
from ..words import count
from . import recordings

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
    """One fit stage: a recording (or a tuple of them), the populations scored (None = all), the
    search half-width in natural-log units around the starting table, whether the paper's sweeps
    must also come out right, and the factors fitted."""

    recording: str | tuple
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
    from .sweeps import comparator_case_correct, interpolator_case_errors, sweep_comparator, sweep_interpolator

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
    return float(scipy.optimize.brentq(gap, 0.0, 1.0, xtol=0.01))


def _log_ratio(sim, rec):
    return np.log((sim + 1.0) / (rec + 1.0))


def cost(cal: Calibration, names=recordings.NAMES, populations=None) -> float:
    """The fit objective for one calibration table over recordings `names` (all populations by default)."""
    settings = RunSettings(mismatch_cv=0.0, calibration=cal)
    total = 0.0
    for name in names:
        recorded, simulated = recordings.load(name), recordings.simulate(name, settings)
        scored = lambda pop: populations is None or pop in populations  # noqa: E731
        sim_summary = recordings.population_medians(simulated)
        for pop, rec in recordings.population_medians(recorded).items():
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


def _names(recording) -> tuple:
    return recording if isinstance(recording, tuple) else (recording,)


def _stage_objective(log_values, cal, name, populations, constrained, factors):
    table = _with(cal, factors, log_values)
    total = cost(table, _names(name), populations)
    return total + SWEEP_ERROR_COST * sweep_errors(table) if constrained else total


def nominal(factor) -> float:
    """The factor's nominal value: the Calibration defaults (1, or the nominal C_delay)."""
    return get(NOMINAL, factor)


def box(factor, bounds, exempt=None) -> tuple:
    """(low, high) of `factor`: `bounds` × its nominal value, or `exempt[factor]` × nominal."""
    low, high = (exempt or {}).get(factor, bounds)
    return low * nominal(factor), high * nominal(factor)


def clipped(cal: Calibration, bounds, factors=None, exempt=None) -> Calibration:
    """`cal` with every factor (of `factors`, default all of the table's) clipped into its `box`."""
    for f in factors or table_factors(cal):
        cal = put(cal, f, float(np.clip(get(cal, f), *box(f, bounds, exempt))))
    return cal


def fit(start: Calibration = CALIBRATION, generations=12, population=12, seed=0, workers=2,
        progress=True, stages=STAGES, bounds=None, exempt=None) -> tuple:
    """Fit the STAGES in order by differential evolution over log-factors around `start`.

    Spike counts are integers, so each objective is piecewise constant: a population-based
    search is used instead of a local simplex. A stage keeps its starting values unless the
    search beats them. The NEURON_MISMATCH stage solves `fit_neuron_mismatch`.
    `bounds` (low, high): every fitted factor stays within [low, high] × its nominal value (a
    stage searches its span around the start, clipped to that box; the start is clipped into it);
    `exempt` {factor: (low, high)}: other bounds for those factors.
    Returns (fitted Calibration, total cost, per-stage costs).
    """
    cal, stage_costs = start, []
    for stage in bar(stages, desc="calibrate", show=progress, leave=False):
        if stage == NEURON_MISMATCH:
            cal = put(cal, NEURON_MISMATCH, fit_neuron_mismatch(cal))
            if bounds is not None:
                cal = clipped(cal, bounds, (NEURON_MISMATCH,), exempt)
            stage_costs.append(np.log(unit_spread(cal) / chip_unit_spread()) ** 2)
            continue
        if bounds is not None:
            cal = clipped(cal, bounds, stage.factors, exempt)
        x0 = np.log([get(cal, f) for f in stage.factors])
        lo, hi = x0 - stage.span, x0 + stage.span
        if bounds is not None:
            edges = np.log([box(f, bounds, exempt) for f in stage.factors])
            lo, hi = np.maximum(lo, edges[:, 0]), np.minimum(hi, edges[:, 1])
        args = (cal, stage.recording, stage.populations, stage.constrained, stage.factors)
        res = scipy.optimize.differential_evolution(
            _stage_objective, list(zip(lo, hi)), args=args, x0=x0, maxiter=generations,
            popsize=population, seed=seed, workers=workers, updating="deferred", polish=False, tol=0, atol=0,
        )
        before = _stage_objective(x0, *args)
        if res.fun < before:
            cal = _with(cal, stage.factors, res.x)
        stage_costs.append(min(res.fun, before))
        if progress:
            write(f"stage {len(stage_costs)}: cost {stage_costs[-1]:.4f} "
                       + ", ".join(f"{factor_name(f)}={get(cal, f):.4g}" for f in stage.factors))
    return cal, cost(cal), stage_costs


BOUNDS = (0.2, 5.0)
"""Issue #16: every factor within [0.2, 5] × nominal, unless a physical reason backed by data
says otherwise."""

BOUNDED_STAGES = (
    Stage("wta_ring4_offset1", None, 10.0, False,
          (("efficacy", "AMPA"), ("synapse_tau", None), ("refractory", None), ("leak", None),
           ("pulse_extension", None))),
    STAGES[1]._replace(span=10.0),
    NEURON_MISMATCH,
    Stage(("wta_ring4_offset1", "comparator_4pos"), None, 10.0, True,
          (("efficacy", "GABA"), ("efficacy", "SHUNT"), ("core_efficacy", (2, "SHUNT")),
           ("core_efficacy", (0, "SHUNT")), ("delay_capacitance_F", None), ("core_synapse_tau", (2, "SHUNT")),
           ("core_synapse_tau", (2, "GABA")), ("core_efficacy", (2, "AMPA")), ("pulse_extension", None))),
)
"""The fit of the bounded table (`fit_bounded`): STAGES with every search over the whole box
BOUNDS (span 10 ≫ its half-width ln 5), and nothing set by hand: core 0's SHUNT and the pulse
extension are fitted too — the pulse first with core 0's synapse (it scales every jump), then
again in the last stage, which scores both recordings (the pulse and core 0's SHUNT act on the
WTA too) together with the paper's sweeps."""


BOUNDED_LAST_STAGE = BOUNDED_STAGES[3]._replace(factors=BOUNDED_STAGES[3].factors + (("efficacy", "NMDA"),))
"""The last bounded stage with the NMDA efficacy refitted too: the AND weighs its relays' NMDA
against its inhibitor's GABA and SHUNT, and stage 2 (the relays alone) leaves the NMDA jump
anywhere on its ridge with τ."""

EXEMPT_SHUNT = {("core_efficacy", (2, "SHUNT")): (1e3, 1e7)}
"""The one factor the comparator recording forces out of BOUNDS (calibration.BOUNDED_EXCEPT_SHUNT)."""

EXEMPT_SHUNT_PULSE = {**EXEMPT_SHUNT, ("pulse_extension", None): (0.2, 100.0)}
"""… and the pulse extension (calibration.BOUNDED_EXCEPT_SHUNT_PULSE)."""


def fit_bounded(start: Calibration = CALIBRATION, generations=12, population=12, seed=0, workers=2,
                progress=True) -> tuple:
    """`fit` with BOUNDED_STAGES and BOUNDS from `start` clipped into the box (how
    `calibration.BOUNDED` was made)."""
    return fit(clipped(start, BOUNDS), generations, population, seed, workers, progress, BOUNDED_STAGES, BOUNDS)


# --- what the recordings identify: 1-D profiles of the objective around a table

_FIELDS = tuple(f.name for f in fields(Calibration))


def table_factors(cal: Calibration) -> list:
    """Every factor the table sets, as (field, key) in a stable order (scalars, then dict entries
    sorted)."""
    out = []
    for name in _FIELDS:
        value = getattr(cal, name)
        if isinstance(value, dict):
            out += [(name, key) for key in sorted(value, key=str)]
        else:
            out.append((name, None))
    return out


def factor_name(factor) -> str:
    """("core_efficacy", (2, "SHUNT")) → "core_efficacy.2.SHUNT"; ("synapse_tau", None) → "synapse_tau"."""
    field, key = factor
    if key is None:
        return field
    return ".".join([field, *map(str, key if isinstance(key, tuple) else (key,))])


def factor_named(name: str):
    """The inverse of `factor_name`."""
    field, *key = name.split(".")
    if field not in _FIELDS:
        raise ValueError(f"unknown factor {name!r}: its field must be one of {', '.join(_FIELDS)}")
    if not key:
        return field, None
    if field == "efficacy":
        return field, key[0]
    if field == "core_refractory":
        return field, int(key[0])
    return field, (int(key[0]), key[1])


def factors_dict(cal: Calibration) -> dict:
    """{factor name: value} of every factor the table sets."""
    return {factor_name(f): get(cal, f) for f in table_factors(cal)}


FACTOR_RANGE_MARGIN = 0.1
"""How far above the table's cost the objective may rise inside a factor's range: about the cost
of one neuron answering one case with 3 spikes instead of 2 (ln(4/3)² ≈ 0.08) or one median count
or last spike 37 % off (ln 1.37² ≈ 0.1) — the smallest change the recordings can tell. A factor
whose range is wide changes nothing the recordings show."""

PROFILE_DECADES = 2
"""Profiles scan ×10^-2 … ×10^2 of the table's value; a side that never leaves the margin there is
unbounded (None)."""

PROFILE_STEPS = 8
"""Grid points per decade (a step of ×1.33); the step that first leaves the margin is then halved
(in log) REFINE times, so an edge is placed to within ×1.33^(1/2^REFINE) ≈ 1 %."""

REFINE = 5


def profile_objective(cal: Calibration, names=recordings.NAMES, sweeps=None) -> float:
    """What a factor's profile scores: `cost` over the fitted recordings (every population, the
    sum the fit reports), plus SWEEP_ERROR_COST per wrong case of the paper's sweeps on `sweeps`
    (a list of (seed, cv); None: not scored)."""
    total = cost(cal, names)
    return total + SWEEP_ERROR_COST * sweep_errors(cal, sweeps) if sweeps else total


def factor_range(cal: Calibration, factor, margin=None, objective=profile_objective, base=None, decades=None,
                 steps=None, refine=None) -> dict:
    """The range of one factor over which `objective` (of the table with that factor changed,
    the others held) stays within `margin` of its value at `cal`: walking out from the table's
    value in steps of ×10^(1/steps) to ×10^±decades, the first step outside is bisected `refine`
    times. Returns {"range": [low, high] (None: no rise within the grid), "profile": [[value,
    objective], ...] sorted, "minimum": [value, objective] the profile's lowest point}. Defaults:
    FACTOR_RANGE_MARGIN, PROFILE_DECADES, PROFILE_STEPS, REFINE."""
    margin = FACTOR_RANGE_MARGIN if margin is None else margin
    decades = PROFILE_DECADES if decades is None else decades
    steps = PROFILE_STEPS if steps is None else steps
    refine = REFINE if refine is None else refine
    value = get(cal, factor)
    base = objective(cal) if base is None else base
    at = lambda m: objective(put(cal, factor, value * m))  # noqa: E731
    points, bounds = {1.0: base}, []
    for sign in (-1, 1):
        inside, edge = 1.0, None
        for j in range(1, decades * steps + 1):
            m = 10.0 ** (sign * j / steps)
            points[m] = at(m)
            if points[m] > base + margin:
                edge = m
                break
            inside = m
        if edge is not None:
            for _ in range(refine):
                mid = float(np.sqrt(inside * edge))
                points[mid] = at(mid)
                inside, edge = (mid, edge) if points[mid] <= base + margin else (inside, mid)
        bounds.append(None if edge is None else value * inside)
    profile = sorted([value * m, c] for m, c in points.items())
    return {"range": bounds, "profile": profile, "minimum": min(profile, key=lambda p: p[1])}


def factor_ranges(cal: Calibration, margin=None, names=recordings.NAMES, sweeps=None, factors=None,
                  progress=False, **grid) -> dict:
    """`factor_range` of every factor of the table (or of `factors`) on `profile_objective(names,
    sweeps)`, by factor name. The per-neuron mismatch share does not enter that objective (it is
    scored without mismatch); its range is `neuron_mismatch_range`."""
    objective = lambda table: profile_objective(table, names, sweeps)  # noqa: E731
    base = objective(cal)
    out = {}
    for f in bar(factors or table_factors(cal), desc="factor ranges", show=progress, leave=False):
        if f == NEURON_MISMATCH:
            out[factor_name(f)] = {"range": neuron_mismatch_range(cal), "profile": None, "minimum": None}
        else:
            out[factor_name(f)] = factor_range(cal, f, margin, objective, base, **grid)
    return out


def ridge(cal: Calibration, factor, partner, multipliers, partner_multipliers=tuple(10.0 ** np.linspace(-1.3, 0.5, 73)),
          names=recordings.NAMES) -> list:
    """The objective along `factor` with `partner` refitted at each point (a profile in the
    statistical sense, on a grid of the partner's multipliers): [(multiplier, cost with the
    partner held, best partner multiplier, cost with it)]. A flat refitted cost where the held one
    rises is a ridge: the recordings fix a combination of the two, not `factor`."""
    v, w = get(cal, factor), get(cal, partner)
    out = []
    for m in multipliers:
        table = put(cal, factor, v * m)
        best = min((cost(put(table, partner, w * k), names), k) for k in partner_multipliers)
        out.append((float(m), float(cost(table, names)), float(best[1]), float(best[0])))
    return out


SPREAD_TOLERANCE = (0.75, 1.33)
"""Model / chip spread across units taken as alike (tests/test_calibration.py): four units per
population and one chip are little data."""


def neuron_mismatch_range(cal: Calibration, cv=0.2, seeds=None, tolerance=SPREAD_TOLERANCE) -> list:
    """The per-neuron mismatch shares at which the model's units spread within `tolerance` of the
    chip's (the spread grows with the share: Brent's method on each edge; None where even share 0
    or 1 stays inside). `seeds`: SPREAD_SEEDS by default."""
    seeds = SPREAD_SEEDS if seeds is None else seeds
    target = chip_unit_spread()
    ratio = lambda share: unit_spread(put(cal, NEURON_MISMATCH, share), cv, seeds) / target  # noqa: E731
    edges = []
    for lo_hi, r in zip(((0.0, get(cal, NEURON_MISMATCH)), (get(cal, NEURON_MISMATCH), 1.0)), tolerance):
        gap = lambda share: ratio(share) - r  # noqa: E731,B023
        a, b = lo_hi
        same_side = np.sign(gap(a)) == np.sign(gap(b))
        edges.append(None if same_side else float(scipy.optimize.brentq(gap, a, b, xtol=0.005)))
    return edges


# --- the comparison `spikearm calibrate --json` writes

def _ratio(model, chip):
    return float(model / chip) if chip else None


def recording_report(name, compared: dict) -> dict:
    """One recording's entry of `spikearm calibrate --json`, from `recordings.compare(name, ...)`:
    name, held_out (False for the fitted ones), same_responders as [cases alike, cases], and per
    population of the chip the model / chip ratios of the median spike count and median last
    spike (None where the chip's median is 0); the comparison's own keys are kept beside."""
    held_out = not recordings._recording(name).fitted
    n = compared["cases"]
    populations = {}
    for pop, chip in compared["recorded"].items():
        model = compared["simulated"].get(pop, {"count": 0.0, "duration_ms": 0.0})
        populations[pop] = {"count_ratio": _ratio(model["count"], chip["count"]),
                            "last_spike_ratio": _ratio(model["duration_ms"], chip["duration_ms"])}
    return {"name": compared["recording"], "held_out": held_out,
            "same_responders": [n - len(compared["mismatched_cases"]), n], "populations": populations,
            **{k: v for k, v in compared.items() if k not in ("recording", "same_responders")}}


def _side(edge, value) -> str:
    return "unbounded" if edge is None else f"{edge:.4g} (x{edge / value:.3g})"


@dataclass(frozen=True, eq=False)
class CalibrationReport:
    """A table against the recordings (`calibration_report`): per recording its ReplayComparison;
    for the shipped recordings also the units' spread, the table's cost and sweep errors and,
    if profiled, each factor's range (`factor_ranges`). `fitted`: (cost, per-stage costs) when
    the table was refitted first."""

    label: str
    table: Calibration
    comparisons: tuple
    fitted: tuple = None
    own: bool = False
    unit_spread: tuple = None  # (chip, model)
    cost: float = None
    sweep_errors: tuple = None  # (nominal chip, with MISMATCH_SEEDS)
    ranges: dict = None  # factor name → factor_range's dict; None: not profiled
    range_sweeps: tuple = None  # the sweeps the profiles scored, None: none

    def _scored(self) -> str:
        return "cost() over the fitted recordings" + (
            f" + {SWEEP_ERROR_COST:g} per wrong case of the paper's sweeps on the nominal chip and on "
            f"MISMATCH_SEEDS {list(MISMATCH_SEEDS)} at CV 0.2" if self.range_sweeps else " (no sweep term)")

    def _ranges_dict(self) -> dict:
        if self.ranges is None:
            return {"factor_ranges": None, "factor_ranges_computed": False}
        return {"factor_ranges": {name: p["range"] for name, p in self.ranges.items()},
                "factor_range_margin": FACTOR_RANGE_MARGIN,
                "factor_range_objective": f"experiments.calibrate.profile_objective: {self._scored()}, one factor "
                                          "changed, the others held; neuron_mismatch: model / chip unit spread "
                                          f"within {list(SPREAD_TOLERANCE)}",
                "factor_range_grid": [10.0 ** -PROFILE_DECADES, 10.0 ** PROFILE_DECADES],
                "factor_range_unbounded": "null: the objective stays within the margin up to the grid's end "
                                          "(x factor_range_grid of the value): the recordings do not bound that side",
                "factor_profiles": {name: p["profile"] for name, p in self.ranges.items()}}

    def to_dict(self) -> dict:
        """The layout `spikearm calibrate --json` writes."""
        report = [recording_report(c.recording, c.compared) for c in self.comparisons]
        if self.own:
            return {"recordings": report}
        nominal_errors, all_errors = self.sweep_errors
        return {"table": self.label, "factors": factors_dict(self.table), "cost": self.cost,
                "sweep_errors": {"nominal": nominal_errors, "with_mismatched": all_errors}, **self._ranges_dict(),
                "recordings": report, "unit_spread": {"chip": self.unit_spread[0], "model": self.unit_spread[1]}}

    def summary(self, rasters=None) -> str:
        """The refit (if any), each recording's comparison (and the file of its raster, `rasters`:
        recording label → path), then the table's spread, cost and sweep errors, and its factors'
        ranges (if profiled)."""
        rasters, lines = rasters or {}, []
        if self.fitted:
            final, stages = self.fitted
            lines.append(f"fitted (cost {final:.4f}; per stage {', '.join(f'{c:.4f}' for c in stages)}):\n{self.table}")
        for c in self.comparisons:
            lines += [c.summary()] + ([f"  raster: {rasters[c.label]}"] if c.label in rasters else [])
        if self.own:
            return "\n".join(lines)
        chip, model = self.unit_spread
        lines.append(f"spike-count spread across the units of a population "
                     f"(CV 0.2, {count(len(SPREAD_SEEDS), 'instance')}): chip {chip:.1%}, model {model:.1%}")
        lines.append(f"table {self.label!r}: cost {self.cost:.4f} on the fitted recordings; "
                     "paper's sweeps wrong cases: "
                     f"{self.sweep_errors[0]} on the nominal chip, {self.sweep_errors[1]} with MISMATCH_SEEDS "
                     f"{MISMATCH_SEEDS} (CV 0.2)")
        if self.ranges is not None:
            lines.append(f"factor ranges ({self._scored()} within {FACTOR_RANGE_MARGIN} of its value at the table; "
                         f"unbounded: no rise within x10^-{PROFILE_DECADES}..x10^{PROFILE_DECADES}):")
            factors = factors_dict(self.table)
            for name, p in self.ranges.items():
                low, high = p["range"]
                value = factors[name]
                lines.append(f"  {name:26s} {value:10.4g}   {_side(low, value):>22s} .. {_side(high, value)}")
        return "\n".join(lines)


def refit(table_name: str, generations=12) -> tuple:
    """The table `table_name` of dynapse2.calibration.TABLES refitted: `fit` for "calibration",
    `fit_bounded` from the calibration table for "bounded". Returns (table, cost, per-stage costs)."""
    if table_name == "bounded":
        return fit_bounded(TABLES["calibration"], generations)
    if table_name != "calibration":
        raise ValueError(f"--fit refits --table calibration or bounded, not {table_name} (docs/model.md "
                         "gives how the others were fitted)")
    return fit(TABLES[table_name], generations)


def calibration_report(table_name="calibration", refit_first=False, generations=12, recording=None, ranges=False,
                       range_sweeps=False, progress=True) -> CalibrationReport:
    """The table `table_name` (refitted first with `refit_first`) against the shipped recordings
    (or only `recording`, one's own: a Recording), on the chip model without mismatch; for the
    shipped ones also the units' spread, the cost, the sweep errors and, with `ranges`, each
    factor's range (`range_sweeps`: scored with the paper's sweeps too)."""
    table, fitted = TABLES[table_name], None
    if refit_first:
        table, final, stages = refit(table_name, generations)
        fitted = (final, tuple(stages))
    settings = RunSettings(mismatch_cv=0.0, calibration=table)
    names = [recording] if recording is not None else list(recordings.RECORDINGS)
    comparisons = tuple(recordings.comparison(name, settings) for name in names)
    label = f"{table_name} refitted" if refit_first else table_name
    if recording is not None:
        return CalibrationReport(label, table, comparisons, fitted, own=True)
    spread = (chip_unit_spread(), unit_spread(table))
    objective = cost(table)
    errors = (sweep_errors(table, [(0, 0.0)]), sweep_errors(table))
    sweeps = [(0, 0.0)] + [(s, 0.2) for s in MISMATCH_SEEDS] if range_sweeps else None
    profiles = factor_ranges(table, sweeps=sweeps, progress=progress) if ranges else None
    return CalibrationReport(label, table, comparisons, fitted, False, spread, objective, errors, profiles,
                             tuple(sweeps) if sweeps else None)
