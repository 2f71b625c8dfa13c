"""Faults injected into a closed loop, one model for the simulated loop and the robot's side:
AER events lost or spurious between the chip and its neighbours, timing jitter, a noisy or stuck
encoder, a feedback gap, lost reference updates. Seeded: a fault run is reproducible.

`spikearm run --faults loss=0.05,spurious_hz=2,jitter_ms=0.5,encoder_noise_counts=3,
encoder_stuck_s=1.0@2.0,feedback_gap_s=0.8@3.0,drop_ref=0.02` — a window is DURATION@START (s).
"""

from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import numpy as np

NEVER = -1
"""A fault window that does not happen."""


@dataclass(frozen=True)
class Faults:
    """What goes wrong in a run (all off by default); probabilities in [0, 1], times in s."""

    loss: float = 0.0
    """Each AER event between chip and SPID (an input spike to the chip, an output spike the loop
    reads) is lost with this probability."""
    spurious_hz: float = 0.0
    """Spurious events on every input channel of the network, Poisson, this rate each."""
    jitter_ms: float = 0.0
    """Each output event the loop reads arrives late by up to this much (uniform)."""
    encoder_noise_counts: float = 0.0
    """Gaussian noise (standard deviation) on the encoder count the coupling reads."""
    encoder_stuck_s: tuple = None
    """(duration, start): the encoder count the coupling and the SPID read is frozen."""
    feedback_gap_s: tuple = None
    """(duration, start): no position reaches the coupling."""
    drop_ref: float = 0.0
    """Each reference update to the SPID is lost with this probability (the SPID keeps the last)."""
    seed: int = 0

    def __post_init__(self):
        for name in ("loss", "drop_ref"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise ValueError(f"fault {name}={v!r} is a probability: give a value in [0, 1]")
        for name in ("spurious_hz", "jitter_ms", "encoder_noise_counts"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"fault {name}={v!r} must be a finite value ≥ 0")
        for name in ("encoder_stuck_s", "feedback_gap_s"):
            w = getattr(self, name)
            if w is not None and not (len(w) == 2 and all(np.isfinite(v) and v >= 0 for v in w) and w[0] > 0):
                raise ValueError(f"fault {name}={w!r} must be DURATION@START in s, a duration > 0 and a start ≥ 0")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"fault seed {self.seed!r} must be an integer ≥ 0")

    @staticmethod
    def parse(text: str, seed: int = 0) -> "Faults":
        """Faults from `name=value,...` (windows as DURATION@START)."""
        names = [f.name for f in fields(Faults) if f.name != "seed"]
        values = {}
        for item in filter(None, (t.strip() for t in text.split(","))):
            name, _, value = item.partition("=")
            if name not in names:
                raise ValueError(f"unknown fault {name!r} in {text!r}; known: {', '.join(names)}")
            try:
                values[name] = tuple(float(v) for v in value.split("@")) if name.endswith("_s") \
                    else float(value)
            except ValueError:
                raise ValueError(f"fault {item!r}: give a number (windows: DURATION@START, e.g. 1.0@2.0)") from None
        return Faults(**values, seed=seed)

    @property
    def any(self) -> bool:
        return self != Faults(seed=self.seed)

    def without_aer(self) -> "Faults":
        """These faults but those of the AER link (loss, spurious events, jitter of the chip's
        output): what a controller without a chip (lookahead, direct, stepped) meets."""
        return replace(self, loss=0.0, spurious_hz=0.0, jitter_ms=0.0)

    def on_the_arm(self) -> "Faults":
        """These faults as a robot (the twin) serves them: its encoder's (noise, stuck), its feedback
        (a gap, packets late by the jitter), its reference packets (lost); an error for the AER
        link's, which are between chip and host."""
        aer = [name for name in AER_FAULTS if getattr(self, name)]
        if aer:
            raise ValueError(f"fault {', '.join(aer)} is on the AER link between chip and host, not on the arm; "
                             f"the twin takes {', '.join(n for n in ROBOT_FAULTS)}")
        return self

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def steps(self, dt_s: float) -> "FaultSteps":
        """These faults for a loop of step `dt_s`."""
        def window(w):
            return (NEVER, NEVER) if w is None else (int(round(w[1] / dt_s)), int(round((w[0] + w[1]) / dt_s)))

        return FaultSteps(float(self.loss), float(self.spurious_hz * dt_s), int(round(self.jitter_ms * 1e-3 / dt_s)),
                          float(self.encoder_noise_counts), *window(self.encoder_stuck_s),
                          *window(self.feedback_gap_s), float(self.drop_ref))


class FaultSteps(NamedTuple):
    """Faults in steps: probabilities, spurious events per channel and step, jitter (steps),
    encoder noise (counts), the stuck and gap windows [from, to) in steps, reference loss."""

    loss: float
    spurious_per_step: float
    jitter: int
    noise_counts: float
    stuck_from: int
    stuck_to: int
    gap_from: int
    gap_to: int
    drop_ref: float


AER_FAULTS = ("loss", "spurious_hz")
"""Faults of the AER link between the chip and the host."""
ROBOT_FAULTS = ("encoder_noise_counts", "encoder_stuck_s", "feedback_gap_s", "drop_ref", "jitter_ms")
"""Faults on a robot's side of the link (the twin applies these)."""

NO_FAULTS = Faults()
