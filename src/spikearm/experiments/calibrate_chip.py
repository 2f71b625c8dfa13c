"""Calibrate one joint's chip from what a board measures: its AND units' answers to short bursts,
read from monitored spikes only (`spikearm calibrate-chip`).

A battery of bursts such as the closed loop sends (a reference cell, the robot's coarse and fine
cells; Coupling.burst_spikes spikes each, at once, GAP_S apart; answers read for Coupling.answer_s)
tests every AND unit of the comparators: coarse unit i must answer robot i with reference i and
stay silent on either alone; `signal` must answer that match with the fine threshold, and stay
silent on either alone (tested only where every coarse unit answered right). The scan runs the
battery at each SCAN_FINES value of the comparator core's SHUNT gain `DESC_IGAIN_P` (coarse 0);
a unit's window is its longest run of values without a wrong answer. The core's gain is set to the
median of the windows' middles, and each unit's kick — its inhibitor's SHUNT synapse, in weight
bits of its CAM entries' masks (network.trims) — is scaled so its window's middle falls there (the
SHUNT current is linear in both). A last battery checks the result.
"""

import json
from dataclasses import dataclass, replace

import numpy as np

from ..chip.interface import Target, program
from ..chip.settings import RunSettings
from ..dynapse2 import mismatch
from ..io import write_json
from ..loop import JointTask
from ..loop.coupling import Coupling
from ..network import topologies
from ..progress import bar
from ..robot.joints import joint as joint_named
from .tune import longest_run

SCAN_FINES = tuple(range(10, 41, 3))
"""`DESC_IGAIN_P` fine values (coarse 0) the scan measures (the authors' setting is (0, 20))."""
GAP_S = 0.15
"""Between the battery's bursts (s): an AND unit has recovered from the last answer (Coupling.confirm_after_s)."""
FORMAT = "spikearm-chip-calibration"


def battery(task: JointTask) -> tuple:
    """The probes, as (reference cell, robot coarse cell, robot fine cell): per coarse unit i, the
    robot in each neighbouring cell (at a fine threshold and off it), then in cell i (off and at
    each threshold)."""
    thresholds = sorted({task.fine_threshold, task.fine - 1 - task.fine_threshold})
    off = [f for f in range(task.fine) if f not in thresholds] or [thresholds[0]]
    probes = []
    for i in range(task.coarse):
        for j in (i - 1, i + 1):
            if 0 <= j < task.coarse:
                probes += [(i, j, thresholds[0]), (i, j, off[0])]
        probes += [(i, i, off[0]), (i, i, off[-1])] + [(i, i, f) for f in thresholds]
    return tuple(probes)


def expected(task: JointTask, probes) -> np.ndarray:
    """(probes, coarse + 1) bool: which of cmpout[0..C-1] and `signal` should answer each probe."""
    thresholds = {task.fine_threshold, task.fine - 1 - task.fine_threshold}
    want = np.zeros((len(probes), task.coarse + 1), bool)
    for k, (r, c, f) in enumerate(probes):
        want[k, r] = r == c
        want[k, -1] = r == c and f in thresholds
    return want


def measure(chip, task: JointTask, probes, coupling: Coupling = Coupling()) -> np.ndarray:
    """(probes, coarse + 1) spike counts of cmpout[0..C-1] and `signal` in each burst's answer window,
    from the chip's monitored events."""
    layout = chip.layout
    ref, coarse, fine = (layout.channels(n) for n in ("reference", "robot_coarse", "robot_fine"))
    units = np.concatenate([layout.ids("cmpout"), layout.ids("signal")])
    gap_us, answer_us = int(GAP_S * 1e6), int(coupling.answer_s * 1e6)
    t0 = chip.now_us() + chip.lead_us + gap_us
    starts = t0 + gap_us * np.arange(len(probes))
    channels = np.array([[ref[r], coarse[c], fine[f]] for r, c, f in probes], np.int64)
    chip.send(np.repeat(channels, coupling.burst_spikes, axis=0).ravel(),
              np.repeat(starts, 3 * coupling.burst_spikes))
    chip.wait_until(int(starts[-1]) + gap_us)
    times, ids = chip.receive()
    counts = np.zeros((len(probes), len(units)), np.int64)
    k = np.searchsorted(starts, times, side="right") - 1
    column = np.full(layout.n_neurons, -1)
    column[units] = np.arange(len(units))  # a monitored neuron's id → its unit, −1 for the others
    unit = column[ids]
    hit = (k >= 0) & (times - starts[np.maximum(k, 0)] < answer_us) & (unit >= 0)
    np.add.at(counts, (k[hit], unit[hit]), 1)
    return counts


def wrong(task: JointTask, probes, counts) -> tuple:
    """Per unit (cmpout[0..C-1], signal): wrong answers, and how well it was tested — the fewer of the
    answers and the silences it was tested on (`signal` only where every coarse unit answered right)."""
    want = expected(task, probes)
    bad = (counts > 0) != want
    tested = np.ones_like(bad)
    tested[:, -1] = ~bad[:, :-1].any(axis=1)
    both = np.minimum((tested & want).sum(axis=0), (tested & ~want).sum(axis=0))
    return (bad & tested).sum(axis=0), both


def window(fines, bad, tested) -> tuple | None:
    """(first, last) fine value of the longest run without a wrong answer (and with one tested), or None."""
    return longest_run([b == 0 and n > 0 for b, n in zip(bad, tested)], fines)


def _answers(task, probes, settings, target) -> np.ndarray:
    """The battery's counts on a chip of `target` programmed with `task`'s network."""
    chip = program(task.network(), settings, target)
    try:
        return measure(chip, task, probes)
    finally:
        chip.close()


def _kicks(windows, gain_fine, nominal) -> tuple:
    """Per unit, its kick's weight bits so its window's middle falls on `gain_fine` (nominal without a window)."""
    most = [4 * n for n in nominal]  # every entry selecting all four base weights
    return tuple(n if w is None else int(np.clip(round(n * (w[0] + w[1]) / 2 / gain_fine), 1, m))
                 for w, n, m in zip(windows, nominal, most))


def calibrate_chip(task: JointTask, settings: RunSettings = RunSettings(), target: Target = Target(),
                   fines=SCAN_FINES, progress=False) -> "ChipCalibration":
    """Scan, set and check the comparator core's SHUNT gain and each AND unit's kick of `task`'s joint
    (the paper's network: one neuron per unit) on the chip `target` and `settings` name."""
    if task.redundancy != 1:
        raise ValueError(f"calibrate-chip calibrates the paper's network (one neuron per AND unit), not redundancy "
                         f"{task.redundancy}: give redundancy 1 (the robust network needs no calibration)")
    mismatch.check_cv(settings.mismatch_cv)
    target.check_dynapse2("calibrate-chip")
    task = replace(task, comparator_shunt_gain=None, kick_bits=None)
    probes = battery(task)
    rows = [wrong(task, probes, _answers(replace(task, comparator_shunt_gain=(0, f)), probes, settings, target))
            for f in bar(fines, desc=f"calibrate {task.joint.name}", unit="gain", show=progress, leave=False)]
    bad, tested = (np.array([r[k] for r in rows]) for k in (0, 1))
    windows = tuple(window(fines, bad[:, u], tested[:, u]) for u in range(task.coarse + 1))
    found = [(w[0] + w[1]) / 2 for w in windows if w is not None]
    gain = kicks = None
    check = tuple(int(b) for b in bad.min(axis=0))
    if found:
        gain = (0, int(round(float(np.median(found)))))
        kicks = _kicks(windows, gain[1], topologies.kick_bits(task.network()))
        final = replace(task, comparator_shunt_gain=gain, kick_bits=kicks)
        check = tuple(int(b) for b in wrong(final, probes, _answers(final, probes, settings, target))[0])
    return ChipCalibration(task, settings.seed, settings.mismatch_cv, target.kind, tuple(fines),
                           tuple(map(tuple, bad.tolist())), tuple(map(tuple, tested.tolist())), windows, gain, kicks,
                           check, len(probes) * (len(fines) + 1))


@dataclass(frozen=True)
class ChipCalibration:
    """One joint's calibration on one chip: the scan, the gain and kicks set, the check's answers."""

    task: JointTask
    seed: int
    mismatch_cv: float
    chip: str
    fines: tuple
    bad: tuple  # per fine value, per unit: wrong answers
    tested: tuple  # per fine value, per unit: answers tested
    windows: tuple  # per unit: (first, last) fine value, or None
    shunt_gain: tuple | None  # (coarse, fine) of DESC_IGAIN_P set, None: no unit has a window
    kick_bits: tuple | None  # per unit: its kick's weight bits
    check_bad: tuple  # per unit: wrong answers of the calibrated chip
    bursts: int  # bursts sent in all

    @property
    def units(self) -> tuple:
        return tuple(f"cmpout[{i}]" for i in range(self.task.coarse)) + ("signal",)

    @property
    def chip_time_s(self) -> float:
        """Chip time the bursts took (s): what the calibration costs on a board, besides programming it."""
        return self.bursts * GAP_S

    @property
    def ok(self) -> bool:
        return self.shunt_gain is not None and not any(self.check_bad)

    def calibrated(self, task: JointTask) -> JointTask:
        """`task` — any joint, any range, on the network calibrated (same cells, offset and threshold) —
        with this chip's gain and kicks."""
        mine = self.task
        same = ("coarse", "fine", "offset", "fine_threshold")
        if any(getattr(task, k) != getattr(mine, k) for k in same):
            raise ValueError(
                f"the calibration is of the network of C = {mine.coarse}, F = {mine.fine}, offset {mine.offset}, "
                f"fine threshold {mine.fine_threshold}; this run's {task.joint.name} has C = {task.coarse}, "
                f"F = {task.fine}, offset {task.offset}, fine threshold {task.fine_threshold}: run it with those, "
                "or calibrate its network")
        if not self.ok:
            raise ValueError(f"the calibration of {mine.joint.name} did not succeed ({self.verdict}); "
                             "it cannot be run")
        return replace(task, comparator_shunt_gain=self.shunt_gain, kick_bits=self.kick_bits, redundancy=1)

    @property
    def verdict(self) -> str:
        if self.shunt_gain is None:
            return "no AND unit answers right at any SHUNT gain scanned"
        wrong_units = [u for u, b in zip(self.units, self.check_bad) if b]
        return f"still wrong: {', '.join(wrong_units)}" if wrong_units else "every unit answers right"

    def to_dict(self) -> dict:
        t = self.task
        return {"format": FORMAT, "joint": t.joint.name, "range_deg": list(t.range_deg), "coarse": t.coarse,
                "fine": t.fine, "offset": t.offset, "fine_threshold": t.fine_threshold, "seed": self.seed,
                "mismatch_cv": self.mismatch_cv, "chip": self.chip, "parameter": "DESC_IGAIN_P",
                "scan": [{"bias": [0, f], "wrong": list(map(int, b)), "tested": list(map(int, n))}
                         for f, b, n in zip(self.fines, self.bad, self.tested)],
                "units": list(self.units), "windows": [None if w is None else list(w) for w in self.windows],
                "comparator_shunt_gain": None if self.shunt_gain is None else list(self.shunt_gain),
                "kick_bits": None if self.kick_bits is None else list(self.kick_bits),
                "check_wrong": list(map(int, self.check_bad)), "bursts": self.bursts,
                "chip_time_s": round(self.chip_time_s, 3), "ok": self.ok}

    def summary(self) -> str:
        t = self.task
        lines = [f"{t.joint.name} on {self.chip} (seed {self.seed}, CV {self.mismatch_cv:g}): DESC_IGAIN_P (0, fine), "
                 "+ a unit answers every burst right",
                 "          fine " + "".join(f"{f:>3d}" for f in self.fines)]
        for u, name in enumerate(self.units):
            lines.append(f"{name:>14s} " + "".join(f"{'+' if b[u] == 0 and n[u] else '.':>3s}"
                                                   for b, n in zip(self.bad, self.tested)))
        gain = "none" if self.shunt_gain is None else f"({self.shunt_gain[0]}, {self.shunt_gain[1]})"
        kicks = "" if self.kick_bits is None else f", kicks {list(self.kick_bits)} weight bits"
        lines.append(f"set: DESC_IGAIN_P {gain}{kicks}; check: {self.verdict}; {self.bursts} bursts, "
                     f"{self.chip_time_s:.1f} s of chip time")
        return "\n".join(lines)

    def write(self, path) -> None:
        write_json(path, self.to_dict())


def load(path) -> ChipCalibration:
    """A calibration `ChipCalibration.write` wrote, or a clear error."""
    try:
        with open(path) as f:
            d = json.load(f)
    except FileNotFoundError:
        raise ValueError(f"calibration file {str(path)!r} does not exist; write one with spikearm calibrate-chip") \
            from None
    except json.JSONDecodeError as err:
        raise ValueError(f"calibration file {str(path)!r} is not JSON: {err}") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{str(path)!r} is not a chip calibration (its format is not {FORMAT!r}); write one with "
                         "spikearm calibrate-chip")
    try:
        task = JointTask(joint_named(d["joint"]), (0,), d["coarse"], d["fine"], d["offset"], tuple(d["range_deg"]),
                         d["fine_threshold"])
        scan = d["scan"]
        gain, kicks = d["comparator_shunt_gain"], d["kick_bits"]
        return ChipCalibration(task, d["seed"], d["mismatch_cv"], d["chip"], tuple(r["bias"][1] for r in scan),
                               tuple(tuple(r["wrong"]) for r in scan), tuple(tuple(r["tested"]) for r in scan),
                               tuple(None if w is None else tuple(w) for w in d["windows"]),
                               None if gain is None else tuple(gain), None if kicks is None else tuple(kicks),
                               tuple(d["check_wrong"]), d["bursts"])
    except (KeyError, TypeError, IndexError) as err:
        raise ValueError(f"calibration file {str(path)!r} is incomplete or damaged ({err!r}); calibrate again") \
            from None


def calibrated_tasks(path, tasks, seed, mismatch_cv, chip="model") -> list:
    """`tasks` (one joint's) as the calibration file `path` sets them, for a run on the chip it
    calibrated (`chip`: a Target's kind; on the model and the virtual board, the instance `seed`,
    `mismatch_cv`)."""
    cal = load(path)
    if len(tasks) != 1:
        raise ValueError(f"a calibration is of one joint's chip: --calibrated runs one joint, not {len(tasks)} "
                         "(drop --file, give --joint)")
    def chip_of(kind, s, cv):
        return f"--chip {kind}" + ("" if kind == "dynapse2" else f" --seed {s} --mismatch {cv:g}")
    here, there = chip_of(chip, seed, mismatch_cv), chip_of(cal.chip, cal.seed, cal.mismatch_cv)
    if here != there:
        raise ValueError(f"{str(path)!r} calibrates the chip of {there}, not this run's {here}: run with {there}, or "
                         f"calibrate this chip (spikearm calibrate-chip {here})")
    return [cal.calibrated(tasks[0])]
