"""A robot for the remote loop that advances the simulated joint (joint model + SPID) one tick
per feedback read, in lock step with the loop: no wall clock, so a remote run is reproducible.
It can fall silent after a given number of feedback reads, an event the test controls."""

from spikearm.scorbot.client import NoAnswer
from spikearm.scorbot.transports import SimulatedJoint


class LockstepRobot(SimulatedJoint):
    """One joint under its SPID; `angle_deg` advances it by one tick under the last reference."""

    def __init__(self, joint, start_deg=0.0, silent_after=None):
        super().__init__(joint, start_deg)
        self.name = f"lockstep://{joint.name}"
        self.reads, self.silent_after = 0, silent_after

    def angle_deg(self, timeout_s):
        if self.silent_after is not None and self.reads >= self.silent_after:
            raise NoAnswer(f"no feedback from {self.name} within {timeout_s:g} s")
        self.reads += 1
        return super().angle_deg(timeout_s)
