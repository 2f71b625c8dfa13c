"""A robot loop's wall-clock ticks: their period, keeping to them, and bringing the joint to its
first point before the loop starts."""

import time

from ..progress import log

TICK_S = 0.01
"""The loop's period: read the position, step the network 10 ms, send the reference."""
START_TIMEOUT_S = 30.0
"""The longest the joint may take to reach the trajectory's first point (s)."""


class Pacer:
    """Keeps a loop to the wall clock (or not, `paced=False`, for a robot stepped in lock step)."""

    def __init__(self, paced: bool):
        self.paced, self._start = paced, time.monotonic()

    def start(self):
        self._start = time.monotonic()

    def wait(self, t_s: float):
        """Return once `t_s` has passed since `start()`."""
        delay = self._start + t_s - time.monotonic()
        if self.paced and delay > 0:
            time.sleep(delay)


def go_to_start(transport, task, coupling, pacer):
    """Bring the joint to its first point's cell centre (as a simulated run starts), then return."""
    centre = task.cell_centre_deg(task.points[0])
    tol = task.fine_width_deg / 2
    previous, calm = None, 0
    pacer.start()
    for tick in range(int(round(START_TIMEOUT_S / TICK_S))):
        transport.command(round(centre * task.joint.dsr_per_deg))
        angle = transport.angle_deg(coupling.feedback_gap_s)
        if tick == 0:
            log.info(f"{task.joint.name} to its first point, {centre:g}°, from {angle:.1f}°")
        still = previous is not None and abs(angle - previous) < 0.02
        calm = calm + 1 if still and abs(angle - centre) < tol else 0
        if calm >= 20:
            return
        previous = angle
        pacer.wait((tick + 1) * TICK_S)
    raise TimeoutError(f"{task.joint.name} did not reach its first point ({centre:g}°) within {START_TIMEOUT_S:g} s; "
                       f"check the robot and its limits")
