"""The paper's system end to end (`spikearm demo`), and every controller on one trajectory (`spikearm compare`)."""

from dataclasses import dataclass

from .. import loop
from ..chip.settings import RunSettings
from ..dynapse2 import mismatch
from ..engine.simulator import DEFAULT_DT_S
from ..loop.results import Comparison, LoopResult, metrics_table
from ..robot.joints import JOINTS
from ..words import count
from .sweeps import SweepResult, sweep_interpolator
from .tune import tune_comparator_shunt


def compare_controllers(tasks, seed=0, mismatch_cv=mismatch.DEFAULT_CV) -> Comparison:
    """`tasks` under every controller (snn on chip instance `seed`, `mismatch_cv`)."""
    mismatch.check_cv(mismatch_cv)
    return Comparison(tuple(loop.run(tasks, c, seed, mismatch_cv) for c in loop.CONTROLLERS))


def _tuned(tasks, seed, mismatch_cv, progress):
    """`tasks` with their chips' comparator SHUNT gain tuned in closed loop, and the tunings
    (mismatched chips only: none on the nominal chip)."""
    if mismatch_cv == 0:
        return tasks, None
    results = tune_comparator_shunt(tasks, seed, mismatch_cv, progress=progress)
    return [r.tuned(t) for r, t in zip(results, tasks)], tuple(results)


ARM = (("J1", (0, 1, 2, 3)), ("J2", (0, 1, 2, 3)), ("J3", (0, 3, 1, 2)), ("J4", (0, 3, 1, 2)))
"""The demo's four-joint run: each joint's points (C = F = 4, offset 1, −60° … 60°)."""


@dataclass(frozen=True, eq=False)
class DemoResult:
    """The demo's parts: the full-network sweep, J1 under every controller, the four joints at
    once (snn); the comparator tunings of J1 and of the four joints (None on the nominal chip)."""

    seed: int
    mismatch_cv: float
    sweep: SweepResult
    comparison: Comparison
    arm: LoopResult
    tunings: tuple = (None, None)

    def json_files(self) -> dict:
        """What the demo writes as JSON: file name → content."""
        return {"interpolator.json": self.sweep.to_dict(), "compare_J1.json": self.comparison.to_dict(),
                "loop_4joints.json": self.arm.to_dict()}

    def figures(self) -> dict:
        """What the demo draws: file name → the result whose figure it is."""
        return {"interpolator.png": self.sweep, "loop_J1_snn.png": self.comparison.runs[0],
                "compare_J1.png": self.comparison, "loop_4joints.png": self.arm}

    def to_dict(self) -> dict:
        return {name[:-len(".json")]: d for name, d in self.json_files().items()}

    def summary(self) -> str:
        reached = [c["reference"] for c in self.sweep.cases if c["signal_count"]]
        j1, arm = (["tuned each chip's comparator SHUNT gain (spikearm tune): " + ", ".join(
            f"{r.task.joint.name} {'none found' if r.chosen is None else r.chosen}" for r in t)] if t else []
            for t in self.tunings)
        return "\n".join([
            f"full-network sweep: signal for references {reached} in {len(reached)} of "
            f"{count(len(self.sweep.cases), 'case')}; " + self.sweep.summary().splitlines()[-1],
            *j1,
            f"J1, ascending 0,1,2,3 (C = F = 4, offset 1; chip seed {self.seed}, mismatch CV {self.mismatch_cv:g}):",
            self.comparison.summary(), *arm,
            f"four joints at once (snn; mismatch CV {self.mismatch_cv:g} — `--mismatch 0` for the nominal chip):",
            metrics_table([self.arm])])


def demo(seed=0, mismatch_cv=mismatch.DEFAULT_CV, progress=True) -> DemoResult:
    """The paper's system end to end: the full-network sweep (C = F = 4), then the ascending
    trajectory on J1 in closed loop under every controller, and a 4-joint run (each mismatched
    chip's comparator tuned first, as `spikearm tune` does)."""
    sweep = sweep_interpolator(4, 4, 1, None, RunSettings(seed=seed, mismatch_cv=mismatch_cv, dt_s=DEFAULT_DT_S),
                               progress=progress)
    tasks, j1 = _tuned([loop.JointTask(JOINTS["J1"], (0, 1, 2, 3), 4, 4, 1, (-60.0, 60.0))], seed, mismatch_cv,
                       progress)
    comparison = Comparison(tuple(loop.run(tasks, c, seed, mismatch_cv) for c in loop.CONTROLLERS))
    arm, tunings = _tuned([loop.JointTask(JOINTS[n], pts, 4, 4, 1, (-60.0, 60.0)) for n, pts in ARM], seed,
                          mismatch_cv, progress)
    return DemoResult(seed, mismatch_cv, sweep, comparison, loop.run(arm, "snn", seed, mismatch_cv), (j1, tunings))
