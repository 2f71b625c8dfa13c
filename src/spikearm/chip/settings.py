"""What every run on a chip takes: the stimulus protocol and the run settings (mismatch seed and
CV, time step, calibration, bias overrides, whether to go beyond the chip's limits)."""

from dataclasses import dataclass

from ..dynapse2 import mismatch
from ..dynapse2.calibration import CALIBRATION
from ..engine.simulator import DEFAULT_DT_S, Simulator
from ..network.spec import with_biases
from .instance import from_spec


@dataclass(frozen=True)
class Protocol:
    """Timing of one sweep case: each active input sends `burst_spikes` spikes `burst_interval_s` apart."""

    burst_spikes: int = 10
    burst_interval_s: float = 0.0
    read_s: float = 0.5
    gap_s: float = 0.1

    @property
    def case_s(self) -> float:
        return self.read_s + self.gap_s


HARDWARE = Protocol()
"""The hardware protocol as the chip receives it — the sweeps' and the calibration's default.
The authors' scripts stamp a burst's 10 spikes one clock tick (1 µs) apart, and in both shared
recordings every burst's input spikes carry the onset's timestamp (the stamps resolve 1 ms; the
network's own spikes are spread over 15–45 ms in the same files). The model therefore receives
a burst at one instant."""


def on_grid(t_us: int, step_us: int) -> int:
    """`t_us` rounded up to a multiple of `step_us` (µs): where the model's time steps fall on a chip's clock."""
    return -(-int(t_us) // step_us) * step_us


@dataclass(frozen=True)
class RunSettings:
    """What every experiment takes: mismatch seed and CV, time step, calibration table, per-core
    biases that replace the network's own (((core, parameter name), (coarse, fine)) items), and
    whether to simulate beyond the chip's limits (`ideal_chip`; results made so say it)."""

    seed: int = 0
    mismatch_cv: float = mismatch.DEFAULT_CV
    dt_s: float = DEFAULT_DT_S
    calibration: object = CALIBRATION
    protocol: Protocol = HARDWARE
    biases: tuple = ()
    ideal_chip: bool = False

    def biased(self, network):
        """`network` with these settings' biases in place of its own."""
        return with_biases(network, self.biases) if self.biases else network

    def simulator(self, network) -> Simulator:
        network = self.biased(network)
        return Simulator(from_spec(network, self.seed, self.mismatch_cv, self.calibration, self.ideal_chip), self.dt_s)
