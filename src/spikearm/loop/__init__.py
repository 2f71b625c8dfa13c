"""The closed loop: trajectory source ⇄ spiking interpolator (chip model) ⇄ SPID ⇄ joint.

- `task`: one joint's part of a run (range, cells, points, its network; a memory's task).
- `coupling`: how positions and references reach the chip and how `signal` advances the
  trajectory — one compiled coupling step, shared by the simulated loop and the remote loop.
- `run`: `run(tasks, controller)`, the entry point — its checks and set-up; `controllers`: the
  compiled loops of `snn` (the chip model) and the baselines.
- `metrics`: what a run achieved, per joint; `results`: the run itself.
"""

from .controllers import CONTROLLERS
from .coupling import Coupling, Status
from .metrics import Metrics, stop_angles_deg
from .results import LoopResult
from .run import run
from .task import MODE_INPUTS, JointTask

__all__ = ["CONTROLLERS", "Coupling", "JointTask", "LoopResult", "MODE_INPUTS", "Metrics", "Status", "run",
           "stop_angles_deg"]
