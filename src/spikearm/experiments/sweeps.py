"""The paper's three sweeps on the chip model: WTA, coarse comparator, full interpolator."""

from dataclasses import dataclass, field

import numpy as np

from ..chip.settings import RunSettings
from ..engine import InputSpikes, SpikeRecord
from ..network import parameters, topologies
from ..progress import bar
from .cases import last_spike_ms, population_counts, run_case


@dataclass(frozen=True, eq=False)
class SweepResult:
    """A sweep's cases (JSON-ready dicts), its whole spike record and what it ran on."""

    kind: str
    header: dict
    cases: list
    record: SpikeRecord
    inputs: InputSpikes
    network: object
    chip: object
    case_starts_s: list
    settings: RunSettings = field(repr=False)

    def to_dict(self) -> dict:
        ideal = {"ideal_chip": True} if self.settings.ideal_chip else {}
        return {**self.header, "seed": self.settings.seed, "mismatch_cv": self.settings.mismatch_cv,
                "dt_s": self.settings.dt_s, **ideal, "cases": self.cases}

    def summary(self) -> str:
        """A line per case telling what it did."""
        lines = []
        for case in self.cases:
            if self.kind == "wta":
                winner = [i for i, c in enumerate(case["inner_counts"]) if c]
                lines.append(f"input {case['input']}: inner winners {winner} counts {case['inner_counts']}")
            elif self.kind == "comparator":
                lines.append(f"robot {case['robot']} reference {case['reference']}: output {case['output_counts']}")
            else:
                lines.append(f"robot c{case['robot_coarse']} f{case['robot_fine']} ref {case['reference']}: "
                             f"signal {case['signal_count']} inner {case['inner_counts']}")
        return "\n".join(lines)


def _progress(items, label, show):
    return bar(items, desc=label, unit="case", show=show, leave=False)


def _join_inputs(inputs):
    return sum(inputs, InputSpikes.empty())


def sweep_wta(positions=4, offset=1, boundary="wrap", settings=RunSettings(), progress=False) -> SweepResult:
    """One case per input position: a burst on `reference[i]`."""
    net = topologies.shifted_wta(positions, offset, boundary)
    sim = settings.simulator(net)
    records, inputs, cases, starts = [], [], [], []
    for i in _progress(range(positions), "sweep wta", progress):
        starts.append(sim.time_s)
        rec, sent = run_case(sim, {"reference": i}, settings.protocol)
        records.append(rec)
        inputs.append(sent)
        cases.append({"input": i,
                      "outer_counts": population_counts(rec, sim.chip, "outR"),
                      "inner_counts": population_counts(rec, sim.chip, "inR"),
                      "duration_ms": last_spike_ms(rec, np.arange(sim.chip.n_neurons), rec.start_s)})
    return SweepResult("wta", {"positions": positions, "offset": offset, "boundary": boundary},
                       cases, SpikeRecord.join(records), _join_inputs(inputs), net, sim.chip, starts, settings)


def comparator_cases(positions):
    """(robot, reference) per case: reference alone, then per robot: alone, then with each reference."""
    cases = [(None, q) for q in range(positions)]
    for r in range(positions):
        cases += [(r, None)] + [(r, q) for q in range(positions)]
    return cases


def sweep_comparator(positions=4, settings=RunSettings(), progress=False) -> SweepResult:
    """Every robot/reference combination, with the biases of the paper's comparator experiment
    (its Fig. of the comparator sweep is the shared comparator recording)."""
    net = topologies.comparator(positions, core_parameters=parameters.COMPARATOR_RECORDING_CORE)
    sim = settings.simulator(net)
    records, inputs, cases, starts = [], [], [], []
    for robot, reference in _progress(comparator_cases(positions), "sweep comparator", progress):
        starts.append(sim.time_s)
        rec, sent = run_case(sim, {"robot": robot, "reference": reference}, settings.protocol)
        records.append(rec)
        inputs.append(sent)
        cases.append({"robot": robot, "reference": reference,
                      "output_counts": population_counts(rec, sim.chip, "cmpout")})
    return SweepResult("comparator", {"positions": positions}, cases, SpikeRecord.join(records), _join_inputs(inputs),
                       net, sim.chip, starts, settings)


def ascending_references(coarse, offset):
    """The paper's ascending trajectory: references 0 .. C-1-|offset| (the last is commanded at C-1)."""
    return list(range(coarse - abs(offset))) if offset else list(range(coarse))


def sweep_interpolator(coarse=4, fine=4, offset=1, fine_threshold=None, settings=RunSettings(),
                       progress=False) -> SweepResult:
    """Robot coarse 0..C-1, inside it fine 0..F-1; the reference advances when `signal` fires."""
    fine_threshold = topologies.check_fine_threshold(fine, fine_threshold)
    net = topologies.interpolator(coarse, fine, offset, fine_threshold)
    sim = settings.simulator(net)
    refs = ascending_references(coarse, offset)
    k, records, inputs, cases, starts = 0, [], [], [], []
    grid = [(c, f) for c in range(coarse) for f in range(fine)]
    for rc, rf in _progress(grid, "sweep interpolator", progress):
        starts.append(sim.time_s)
        rec, sent = run_case(sim, {"reference": refs[k], "robot_coarse": rc, "robot_fine": rf}, settings.protocol)
        records.append(rec)
        inputs.append(sent)
        signal = population_counts(rec, sim.chip, "signal")[0]
        cases.append({"robot_coarse": rc, "robot_fine": rf, "reference": refs[k], "signal_count": signal,
                      "inner_counts": population_counts(rec, sim.chip, "inR")})
        if signal and k + 1 < len(refs):
            k += 1
    header = {"coarse": coarse, "fine": fine, "offset": offset, "fine_threshold": fine_threshold}
    return SweepResult("interpolator", header, cases, SpikeRecord.join(records), _join_inputs(inputs), net, sim.chip,
                       starts, settings)
