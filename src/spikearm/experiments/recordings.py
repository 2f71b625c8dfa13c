"""The shared real-chip recordings, and the same statistics from the simulator for comparison.

Both sides are reduced to, per case, `{(population, index): (spike count, last spike − onset ms,
spikes in the first EARLY_MS)}` so that the chip and the model are compared with one piece of code.
"""

import ast
from dataclasses import dataclass, replace
from importlib import resources

import numpy as np

from ..network import parameters
from .protocol import HARDWARE, RunSettings
from .sweeps import sweep_comparator, sweep_wta

# recording name → (neuron id → (population, index)), and the virtual (input) populations
ID_MAPS = {
    "wta_ring4_offset1": {**{1 + i: ("reference", i) for i in range(4)},
                          **{6 + i: ("outR", i) for i in range(4)},
                          **{10 + i: ("inR", i) for i in range(4)}},
    "comparator_4pos": {**{1 + i: ("robot", i) for i in range(4)},
                        **{5 + i: ("reference", i) for i in range(4)},
                        **{10 + i: ("cmprobp", i) for i in range(4)},
                        **{14 + i: ("cmprefp", i) for i in range(4)},
                        **{18 + i: ("linh", i) for i in range(4)},
                        **{22 + i: ("cmpout", i) for i in range(4)}},
}
INPUTS = {"reference", "robot"}
NAMES = tuple(ID_MAPS)
EARLY_MS = 2.0
"""The onset window in which an AND unit decides (before its delayed GABA arrives): the spikes a
relay or inhibitor fires in it set the AND's balance. The recordings' stamps resolve 1 ms."""


@dataclass(frozen=True)
class CaseStats:
    """Per responding neuron of one case: (population, index) → (count, last spike after onset ms,
    spikes in the first EARLY_MS)."""

    neurons: dict

    def active(self) -> set:
        return {key for key, (count, _, _) in self.neurons.items() if count > 0}


def _stats(pops, idx, times_ms, onset_ms) -> CaseStats:
    out = {}
    for p, i, t in zip(pops, idx, times_ms):
        count, last, early = out.get((p, i), (0, -np.inf, 0))
        out[(p, i)] = (count + 1, max(last, t - onset_ms), early + (t - onset_ms < EARLY_MS))
    return CaseStats(out)


def load(name: str) -> list:
    """The recording `name` as a list of CaseStats (network neurons only; inputs give the onset)."""
    if name not in ID_MAPS:
        raise ValueError(f"unknown recording {name!r}; available: {', '.join(NAMES)}")
    text = resources.files("spikearm.data").joinpath(f"{name}.txt").read_text()
    data = ast.literal_eval(text)
    id_map = ID_MAPS[name]
    cases = []
    for ids, times in zip(data["global_events"], data["global_timestamps"]):
        onset = min(t for i, t in zip(ids, times) if id_map.get(i, ("?",))[0] in INPUTS)
        keep = [(id_map[i], t) for i, t in zip(ids, times) if i in id_map and id_map[i][0] not in INPUTS]
        cases.append(_stats([k[0] for k, _ in keep], [k[1] for k, _ in keep], [t for _, t in keep], onset))
    return cases


def simulate(name: str, settings: RunSettings = RunSettings()) -> list:
    """The recording's experiment run on the chip model with the recorded stimulus timing, reduced like `load`."""
    settings = replace(settings, protocol=HARDWARE)
    if name == "wta_ring4_offset1":
        result = sweep_wta(4, 1, "wrap", settings)
    elif name == "comparator_4pos":
        result = sweep_comparator(4, settings, core_parameters=parameters.COMPARATOR_RECORDING_CORE)
    else:
        raise ValueError(f"unknown recording {name!r}; available: {', '.join(NAMES)}")
    chip, rec = result.chip, result.record
    names = np.empty(chip.n_neurons, dtype=object)
    index = np.empty(chip.n_neurons, dtype=np.int64)
    for pop, sl in chip.neuron_slices.items():
        names[sl] = pop
        index[sl] = np.arange(sl.stop - sl.start)
    cases = []
    for start in result.case_starts_s:
        w = rec.window(start, start + settings.protocol.case_s)
        cases.append(_stats(names[w.ids], index[w.ids], w.times_s * 1e3, start * 1e3))
    return cases


def summary(cases: list) -> dict:
    """Per population: median spike count and median last-spike time (ms) of responding neurons."""
    per = {}
    for case in cases:
        for (pop, _), (count, last, _) in case.neurons.items():
            per.setdefault(pop, []).append((count, last))
    return {pop: {"count": float(np.median([c for c, _ in v])),
                  "duration_ms": float(np.median([d for _, d in v])), "responses": len(v)}
            for pop, v in sorted(per.items())}


SPREAD_POPULATIONS = ("outR", "inR", "cmprobp", "cmprefp", "linh")
"""Populations whose units answer every input the same way (one-hot relays and rings): their
spread across units measures the chip's per-neuron mismatch. (The AND output `cmpout` sits at
threshold, so its counts vary for other reasons.)"""


def spread(cases: list) -> dict:
    """Per population: coefficient of variation, across its neurons, of each neuron's mean spike
    count over the cases it responds in."""
    per = {}
    for case in cases:
        for (pop, i), (count, _, _) in case.neurons.items():
            per.setdefault(pop, {}).setdefault(i, []).append(count)
    out = {}
    for pop, units in sorted(per.items()):
        means = np.array([np.mean(v) for v in units.values()])
        out[pop] = float(means.std() / means.mean())
    return out


def compare(name: str, settings: RunSettings = RunSettings()) -> dict:
    """Recorded vs simulated: per-population summaries and the fraction of cases whose set of
    responding neurons is identical."""
    recorded, simulated = load(name), simulate(name, settings)
    same = [r.active() == s.active() for r, s in zip(recorded, simulated)]
    return {"recording": name, "recorded": summary(recorded), "simulated": summary(simulated),
            "cases": len(recorded), "same_responders": float(np.mean(same)),
            "mismatched_cases": [k for k, ok in enumerate(same) if not ok]}
