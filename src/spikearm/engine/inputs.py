"""Input spike trains for virtual channels: times in seconds, channel numbers."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class InputSpikes:
    """Spikes sent to the chip: `times_s[k]` on input channel `channels[k]`."""

    times_s: np.ndarray
    channels: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.times_s, dtype=float).ravel()
        c = np.asarray(self.channels, dtype=np.int64).ravel()
        if t.shape != c.shape:
            raise ValueError(f"input spikes: {t.size} times but {c.size} channels; give one channel per time")
        if t.size and (not np.all(np.isfinite(t)) or t.min() < 0):
            bad = t[~np.isfinite(t) | (t < 0)][0]
            raise ValueError(f"input spike time {bad!r} s is invalid: times must be finite and ≥ 0")
        order = np.argsort(t, kind="stable")
        object.__setattr__(self, "times_s", t[order])
        object.__setattr__(self, "channels", c[order])

    @staticmethod
    def empty() -> "InputSpikes":
        return InputSpikes(np.zeros(0), np.zeros(0, dtype=np.int64))

    def shifted(self, dt_s: float) -> "InputSpikes":
        return InputSpikes(self.times_s + dt_s, self.channels)

    def __add__(self, other: "InputSpikes") -> "InputSpikes":
        return InputSpikes(np.concatenate([self.times_s, other.times_s]),
                           np.concatenate([self.channels, other.channels]))


def burst(channel: int, start_s: float, n_spikes: int = 10, interval_s: float = 1e-3) -> InputSpikes:
    """The hardware protocol's burst: `n_spikes` spikes `interval_s` apart from `start_s`."""
    return InputSpikes(start_s + interval_s * np.arange(n_spikes), np.full(n_spikes, channel))


def poisson(channels, rate_hz: float, start_s: float, stop_s: float, rng: np.random.Generator) -> InputSpikes:
    """Independent Poisson trains at `rate_hz` on each of `channels` over [start_s, stop_s)."""
    channels = np.asarray(channels, dtype=np.int64).ravel()
    if not (np.isfinite(rate_hz) and rate_hz >= 0):
        raise ValueError(f"Poisson rate {rate_hz!r} Hz must be finite and ≥ 0")
    total = rng.poisson(rate_hz * (stop_s - start_s) * len(channels))
    return InputSpikes(rng.uniform(start_s, stop_s, total), rng.choice(channels, total) if total else [])
