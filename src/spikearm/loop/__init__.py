"""The closed loop: trajectory source ⇄ spiking interpolator (chip model) ⇄ SPID ⇄ joint.

- `task`: one joint's part of a run (range, cells, points, its network).
- `coupling`: how positions and references reach the chip and how `signal` advances the
  trajectory — one compiled coupling step, shared by the simulated loop and the remote loop.
- `controllers`: `run(tasks, controller)` with `snn` (the chip model) or a baseline.
- `metrics`: what a run achieved, per joint; `results`: the run itself.
"""

from .controllers import CONTROLLERS, run
from .coupling import Coupling, Status
from .metrics import Metrics, stop_angles_deg
from .results import LoopResult
from .task import MODE_INPUTS, JointTask

__all__ = ["CONTROLLERS", "Coupling", "JointTask", "LoopResult", "MODE_INPUTS", "Metrics", "Status", "run",
           "stop_angles_deg"]
