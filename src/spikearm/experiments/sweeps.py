"""The paper's three sweeps on a chip (the model, the virtual board, a board): WTA, coarse
comparator, full interpolator."""

from dataclasses import dataclass, field

import numpy as np

from ..chip.interface import Target, program
from ..chip.settings import RunSettings
from ..engine import InputSpikes, SpikeRecord
from ..network import parameters, topologies
from ..progress import bar
from ..words import count
from .cases import Cases, last_spike_ms, population_counts

MIN_WINNER_SPIKES = 10
"""A WTA's winner must fire at least this often in its case."""


def wta_case_correct(case, positions, offset, boundary="wrap") -> bool:
    """The shifted WTA's case: only the target's inner neuron wins (≥ MIN_WINNER_SPIKES), only the
    input's outer fires."""
    i = case["input"]
    target = int(topologies.shift_targets(positions, offset, boundary)[i])
    inner, outer = case["inner_counts"], case["outer_counts"]
    return (inner[target] >= MIN_WINNER_SPIKES and sum(inner) == inner[target]
            and outer[i] > 0 and sum(outer) == outer[i])


def comparator_case_correct(case) -> bool:
    """The coarse comparator's case: the matched position's output fires alone, nothing fires otherwise."""
    r, q, out = case["robot"], case["reference"], case["output_counts"]
    if r is not None and r == q:
        return out[r] > 0 and sum(out) == out[r]
    return sum(out) == 0


def interpolator_case_errors(case, header) -> int:
    """What the full network's case gets wrong (0, 1 or 2): `signal` must fire exactly when the
    robot is at the reference's fine threshold, and only the shifted reference's inner neuron win."""
    want = expected_answer("interpolator", header, case)
    inner, target = case["inner_counts"], want["inner_winner"]
    return int((case["signal_count"] > 0) != want["signal"]) + int(not (inner[target] > 0
                                                                         and sum(inner) == inner[target]))


def expected_answer(kind, header, case) -> dict:
    """What the paper's network answers in `case` of a `kind` sweep run with `header`: the WTA's inner
    winner (and the outer neuron of the input), the comparator's output position (None: silent),
    the full network's `signal` (fires or not) and inner winner."""
    if kind == "wta":
        target = topologies.shift_targets(header["positions"], header["offset"], header["boundary"])[case["input"]]
        return {"inner_winner": int(target), "outer": case["input"]}
    if kind == "comparator":
        r, q = case["robot"], case["reference"]
        return {"output": r if r is not None and r == q else None}
    fire = case["robot_coarse"] == case["reference"] and case["robot_fine"] == header["fine_threshold"]
    return {"signal": bool(fire), "inner_winner": (case["reference"] + header["offset"]) % header["coarse"]}


def as_expected(kind, header, case) -> bool:
    """Did `case` answer as expected_answer says?"""
    if kind == "wta":
        return wta_case_correct(case, header["positions"], header["offset"], header["boundary"])
    if kind == "comparator":
        return comparator_case_correct(case)
    return interpolator_case_errors(case, header) == 0


@dataclass(frozen=True, eq=False)
class SweepResult:
    """A sweep's cases (JSON-ready dicts), its whole spike record, what it ran (`layout`: the
    network's ids and channels) and on which chip (`chip`: a `--chip` name)."""

    kind: str
    header: dict
    cases: list
    record: SpikeRecord
    inputs: InputSpikes
    network: object
    layout: object
    case_starts_s: list
    settings: RunSettings = field(repr=False)
    chip: str = "model"

    @property
    def differ(self) -> list:
        """The indices of the cases that did not answer as the paper's network should."""
        return [k for k, case in enumerate(self.cases) if not case["as_expected"]]

    def to_dict(self) -> dict:
        ideal = {"ideal_chip": True} if self.settings.ideal_chip else {}
        return {**self.header, "chip": self.chip, "seed": self.settings.seed, "mismatch_cv": self.settings.mismatch_cv,
                "dt_s": self.settings.dt_s, **ideal, "cases": self.cases,
                "as_expected": len(self.cases) - len(self.differ), "differ": self.differ}

    def summary(self) -> str:
        """A line per case telling what it did and, where it differs, what it should have; the verdict."""
        lines = []
        for case in self.cases:
            want = case["expected"]
            if self.kind == "wta":
                winner = [i for i, c in enumerate(case["inner_counts"]) if c]
                line = f"input {case['input']}: inner winners {winner} counts {case['inner_counts']}"
                should = (f"inner winner [{want['inner_winner']}] (≥ {MIN_WINNER_SPIKES} spikes), "
                          f"outer [{want['outer']}]")
            elif self.kind == "comparator":
                line = f"robot {case['robot']} reference {case['reference']}: output {case['output_counts']}"
                should = "no output" if want["output"] is None else f"output [{want['output']}] alone"
            else:
                line = (f"robot c{case['robot_coarse']} f{case['robot_fine']} ref {case['reference']}: "
                        f"signal {case['signal_count']} inner {case['inner_counts']}")
                should = f"signal {'fires' if want['signal'] else 'silent'}, inner winner [{want['inner_winner']}]"
            lines.append(line + ("" if case["as_expected"] else f"   DIFFERS: expected {should}"))
        differ = self.differ
        lines.append(f"{len(self.cases) - len(differ)} of {count(len(self.cases), 'case')} as the paper's network "
                     "answers them" + (f"; differ: case {', '.join(map(str, differ))}" if differ else ""))
        return "\n".join(lines)


def _sweep(kind, header, net, cases, settings, target, progress) -> SweepResult:
    """Run `cases` on `net` programmed on `target`: `cases(run, layout)` yields each case's dict,
    calling `run(active)` → (record, start s) for its bursts."""
    chip = program(net, settings, target)
    runner, records, inputs, starts = Cases(chip, settings.protocol, settings.dt_s), [], [], []

    def run(active):
        rec, sent, start_s = runner.run(active)
        records.append(rec)
        inputs.append(sent)
        starts.append(start_s)
        return rec, start_s

    try:
        done = [{**case, "expected": expected_answer(kind, header, case),
                 "as_expected": as_expected(kind, header, case)}
                for case in bar(cases(run, chip.layout), desc=f"sweep {kind}", unit="case", show=progress, leave=False)]
    finally:
        chip.close()
    return SweepResult(kind, header, done, SpikeRecord.join(records), sum(inputs, InputSpikes.empty()), net,
                       chip.layout, starts, settings, chip.name)


def sweep_wta(positions=4, offset=1, boundary="wrap", settings=RunSettings(), progress=False,
              target=Target(), network=None) -> SweepResult:
    """One case per input position: a burst on `reference[i]`; on `network` (one of that shape, e.g.
    with the authors' biases) or spikearm's shifted WTA."""
    def cases(run, layout):
        for i in range(positions):
            rec, start_s = run({"reference": i})
            yield {"input": i, "outer_counts": population_counts(rec, layout, "outR"),
                   "inner_counts": population_counts(rec, layout, "inR"),
                   "duration_ms": last_spike_ms(rec, np.arange(layout.n_neurons), start_s)}
    return _sweep("wta", {"positions": positions, "offset": offset, "boundary": boundary},
                  network or topologies.shifted_wta(positions, offset, boundary), cases, settings, target, progress)


def comparator_cases(positions):
    """(robot, reference) per case: reference alone, then per robot: alone, then with each reference."""
    cases = [(None, q) for q in range(positions)]
    for r in range(positions):
        cases += [(r, None)] + [(r, q) for q in range(positions)]
    return cases


def sweep_comparator(positions=4, settings=RunSettings(), progress=False, target=Target(), network=None) -> SweepResult:
    """Every robot/reference combination, with the biases of the paper's comparator experiment
    (its Fig. of the comparator sweep is the shared comparator recording), or on `network`."""
    def cases(run, layout):
        for robot, reference in comparator_cases(positions):
            rec, _ = run({"robot": robot, "reference": reference})
            yield {"robot": robot, "reference": reference, "output_counts": population_counts(rec, layout, "cmpout")}
    net = network or topologies.comparator(positions, core_parameters=parameters.COMPARATOR_RECORDING_CORE)
    return _sweep("comparator", {"positions": positions}, net, cases, settings, target, progress)


def ascending_references(coarse, offset):
    """The paper's ascending trajectory: references 0 .. C-1-|offset| (the last is commanded at C-1)."""
    return list(range(coarse - abs(offset))) if offset else list(range(coarse))


def sweep_interpolator(coarse=4, fine=4, offset=1, fine_threshold=None, settings=RunSettings(),
                       progress=False, target=Target(), network=None) -> SweepResult:
    """Robot coarse 0..C-1, inside it fine 0..F-1; the reference advances when `signal` fires; on
    `network` (one of that shape, e.g. with the authors' biases) or spikearm's interpolator."""
    fine_threshold = topologies.check_fine_threshold(fine, fine_threshold)
    refs = ascending_references(coarse, offset)

    def cases(run, layout):
        k = 0
        for rc in range(coarse):
            for rf in range(fine):
                rec, _ = run({"reference": refs[k], "robot_coarse": rc, "robot_fine": rf})
                signal = population_counts(rec, layout, "signal")[0]
                yield {"robot_coarse": rc, "robot_fine": rf, "reference": refs[k], "signal_count": signal,
                       "inner_counts": population_counts(rec, layout, "inR")}
                if signal and k + 1 < len(refs):
                    k += 1
    header = {"coarse": coarse, "fine": fine, "offset": offset, "fine_threshold": fine_threshold}
    net = network or topologies.interpolator(coarse, fine, offset, fine_threshold)
    return _sweep("interpolator", header, net, cases, settings, target, progress)
