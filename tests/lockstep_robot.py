"""A robot for the remote loop that advances the simulated joint (joint model + SPID) one tick
per feedback read, in lock step with the loop: no wall clock, so a remote run is reproducible.
It can fall silent after a given number of feedback reads, an event the test controls."""

import numpy as np

from spikearm.robot import joints as J
from spikearm.robot import model as M
from spikearm.scorbot.client import NoAnswer
from spikearm.scorbot.remote import TICK_S


class LockstepRobot:
    """One joint under its SPID; `angle_deg` advances it by one tick under the last reference."""

    def __init__(self, joint, start_deg=0.0, silent_after=None):
        self.joint, self.name = joint, f"lockstep://{joint.name}"
        self.p = M.parameters([joint])
        self.s = M.initial_state(1, start_deg)
        self.dsr = round(start_deg * joint.dsr_per_deg)
        self.reads, self.silent_after = 0, silent_after
        n = int(round(TICK_S / M.PHYSICS_DT_S))
        self._out = [np.zeros((n, 1)) for _ in range(3)]

    def angle_deg(self, timeout_s):
        if self.silent_after is not None and self.reads >= self.silent_after:
            raise NoAnswer(f"no feedback from {self.name} within {timeout_s:g} s")
        self.reads += 1
        n = self._out[0].shape[0]
        M.advance(self.p, self.s, np.full((n, 1), float(self.dsr)), n, M.PHYSICS_DT_S, *self._out)
        return (M.encoder_count(self.p, self.s, 0) - J.ENCODER_CENTRE) / self.joint.counts_per_deg

    def command(self, dsr):
        self.dsr = float(np.clip(dsr, self.joint.dsr_min, self.joint.dsr_max))

    def close(self):
        pass
