"""Tune a chip instance in closed loop: the comparator core's SHUNT gain at which its AND units work.

The AND units of one instance work in a window of SHUNT gain (their mismatch places it
differently on each instance; docs/model.md, "Device mismatch"), and the authors' setting misses
it on some instances. As one tunes a real chip against the joint's twin, `tune_comparator_shunt` runs
the closed loop on the simulated joint for each fine value of `DESC_IGAIN_P` (coarse 0) and takes
the middle of the longest run of values at which every tuning trajectory completes.
"""

from dataclasses import dataclass, replace

from .. import loop
from ..chip.interface import Target, program
from ..chip.settings import RunSettings
from ..dynapse2 import mismatch
from ..loop.coupling import Status
from ..loop.results import LoopSettings
from ..loop.task import learn_memory, network
from ..progress import bar
from ..scorbot import onboard
from ..scorbot.transports import SimulatedJoint

FINE_VALUES = tuple(range(10, 41))
"""`DESC_IGAIN_P` fine values scanned at coarse 0 (the authors' setting, also deployed, is (0, 20))."""


def tuning_trajectories(coarse: int) -> tuple:
    """Up through every cell, down through every cell, and one with direction changes."""
    up = tuple(range(coarse))
    turning = (0, coarse - 1, 1, coarse - 2) if coarse >= 4 else (0, coarse - 1, 0)
    return up, up[::-1], turning


@dataclass(frozen=True)
class TuneResult:
    """The scan: per fine value, whether each tuning trajectory completed; the chosen pair or None."""

    task: loop.JointTask
    seed: int
    mismatch_cv: float
    trajectories: tuple
    fine_values: tuple
    completed: tuple  # per fine value: tuple of bools, one per trajectory
    chosen: tuple | None  # (coarse, fine) of DESC_IGAIN_P
    references: str = "host"  # "host", or "memory": each tuning run's references from its memory on the chip
    chip: str = "model"  # the --chip the scan ran on

    def tuned(self, task: loop.JointTask) -> loop.JointTask:
        """`task` with the chosen SHUNT gain (unchanged if the scan found none)."""
        return task if self.chosen is None else replace(task, comparator_shunt_gain=self.chosen)

    def to_dict(self) -> dict:
        return {"joint": self.task.joint.name, "seed": self.seed, "mismatch_cv": self.mismatch_cv,
                "parameter": "DESC_IGAIN_P", "trajectories": [list(t) for t in self.trajectories],
                "scan": [{"bias": [0, f], "completed": list(c)} for f, c in zip(self.fine_values, self.completed)],
                "chosen": None if self.chosen is None else list(self.chosen), "references": self.references,
                "chip": self.chip}


def tune_comparator_shunt(tasks, seed=0, mismatch_cv=mismatch.DEFAULT_CV, fine_values=FINE_VALUES, progress=False,
                          with_memory=False, target=Target()) -> list:
    """Scan the SHUNT gain of each task's comparator core on chip instance (`seed`, `mismatch_cv`).

    `tasks` run together, as `loop.run` runs them (several joints: one composed network, each joint
    on its own chip, so each gets its own result); per fine value every joint runs each of its
    tuning trajectories — with `with_memory`, recalled from a memory of it on the chip (the memory
    path's window differs from the host's). On a board (`target`: virtual or dynapse2) one joint,
    from the board's monitored spikes only (`_on_board`). Returns one TuneResult per task."""
    tasks = list(tasks)
    target.check_dynapse2("tune")
    if target.kind != "model":
        if len(tasks) != 1 or with_memory:
            raise ValueError(f"tune --chip {target.kind} tunes one joint with the host's references: drop --file "
                             f"and --memory-driven")
        return [_on_board(tasks[0], RunSettings(seed, mismatch_cv), fine_values, target, progress)]
    plans = [tuning_trajectories(t.coarse) for t in tasks]
    rows = [[] for _ in tasks]  # per task, per fine value: completion of each trajectory
    for f in bar(fine_values, desc="tune", unit="value", show=progress, leave=False):
        done = [[] for _ in tasks]
        for k in range(len(plans[0])):
            runs = [replace(t, points=p[k], start_deg=None, comparator_shunt_gain=(0, f)) for t, p in zip(tasks, plans)]
            memories = [learn_memory(r) for r in runs] if with_memory else None
            for j, m in enumerate(loop.run(runs, "snn", seed, mismatch_cv, memories=memories).metrics):
                done[j].append(m.completed)
        for j in range(len(tasks)):
            rows[j].append(tuple(done[j]))
    return [TuneResult(t, seed, mismatch_cv, p, tuple(fine_values), tuple(r), _middle_of_longest_run(r, fine_values),
                       "memory" if with_memory else "host") for t, p, r in zip(tasks, plans, rows)]


def _on_board(task, settings, fine_values, target, progress) -> TuneResult:
    """The scan on a board, in real time: per fine value the board programmed once, then each tuning
    trajectory run in closed loop with the simulated joint (the host loop reads only its monitored
    spikes, as on hardware)."""
    plan, rows = tuning_trajectories(task.coarse), []
    for f in bar(fine_values, desc=f"tune on {target.kind}", unit="value", show=progress, leave=False):
        tuned = replace(task, comparator_shunt_gain=(0, f))
        chip = program(network((tuned,)), settings, target)
        try:
            row = []
            for points in plan:
                run = replace(tuned, points=points, start_deg=None)
                link = SimulatedJoint(run.joint, run.cell_centre_deg(points[0]))
                m = onboard.run_on_chip(run, link, chip, LoopSettings(settings.seed, settings.mismatch_cv)).metrics[0]
                if m.status in (Status.INTERRUPTED.label, Status.BOARD_SILENT.label):
                    raise RuntimeError(f"tune on {chip.name} stopped at DESC_IGAIN_P (0, {f}): {m.reason}")
                row.append(m.completed)
        finally:
            chip.close()
        rows.append(tuple(row))
    return TuneResult(task, settings.seed, settings.mismatch_cv, plan, tuple(fine_values), tuple(rows),
                      _middle_of_longest_run(rows, fine_values), "host", target.kind)


def longest_run(oks, values) -> tuple | None:
    """(first, last) of `values` in the longest run where `oks` is true (the first such run), or None."""
    best, start = None, None
    for k, ok in enumerate(oks):
        start = (k if start is None else start) if ok else None
        if ok and (best is None or k - start > best[1] - best[0]):
            best = (start, k)
    return None if best is None else (values[best[0]], values[best[1]])


def _middle_of_longest_run(rows, fine_values):
    """(0, fine) at the middle of the longest run of values where every trajectory completed, or None."""
    run = longest_run([all(row) for row in rows], range(len(fine_values)))
    return None if run is None else (0, fine_values[run[0] + (run[1] - run[0]) // 2])


@dataclass(frozen=True)
class TuneScan:
    """The TuneResult of each joint tuned together."""

    results: tuple

    def to_dict(self):
        """JSON-ready: the one joint's scan (TuneResult.to_dict), or a list of them for several."""
        return self.results[0].to_dict() if len(self.results) == 1 else [r.to_dict() for r in self.results]

    def summary(self) -> str:
        """The scan as a table: per joint, + where every tuning trajectory completes; the chosen pair."""
        first = self.results[0]
        on = "" if first.chip == "model" else f"on {first.chip}, "
        lines = [f"DESC_IGAIN_P (0, fine), closed loop {on}seed {first.seed}, CV {first.mismatch_cv:g}: "
                 "+ every tuning trajectory completes",
                 "      fine " + "".join(f"{f:>3d}" for f in first.fine_values)]
        for r in self.results:
            chosen = "none" if r.chosen is None else f"{r.chosen[0]},{r.chosen[1]}"
            lines.append(f"{r.task.joint.name:>10s} " + "".join(f"{'+' if all(c) else '.':>3s}" for c in r.completed)
                         + f"   chosen: {chosen}")
        return "\n".join(lines)


def tune_scan(tasks, seed=0, mismatch_cv=mismatch.DEFAULT_CV, progress=False, with_memory=False,
              target=Target()) -> TuneScan:
    """`tune_comparator_shunt` of `tasks` over FINE_VALUES, as one result."""
    mismatch.check_cv(mismatch_cv)
    return TuneScan(tuple(tune_comparator_shunt(tasks, seed, mismatch_cv, progress=progress, with_memory=with_memory,
                                                target=target)))
