"""The real-chip recordings, and the same statistics from the simulator for comparison.

Both sides are reduced to, per case, `{(population, index): (spike count, last spike − onset ms,
spikes in the first EARLY_MS)}` so that the chip and the model are compared with one piece of code.
Each case's stimulus is read from the recording itself (the input spikes it holds), so any
recording of a network described here replays on the model. `name` below is a key of RECORDINGS
or a Recording (e.g. from `of_network`).
"""

import ast
from dataclasses import dataclass, replace
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from .. import words
from ..chip.interface import ModelChip
from ..chip.settings import HARDWARE, RunSettings
from ..dynapse2 import limits
from ..dynapse2.table import table
from ..io import atomic_path
from ..network import parameters, topologies
from ..network.spec import compose
from .cases import Cases

EARLY_MS = 2.0
"""The onset window in which an AND unit decides (before its delayed GABA arrives): the spikes a
relay or inhibitor fires in it set the AND's balance. The recordings' stamps resolve 1 ms."""


@dataclass(frozen=True)
class Recording:
    """One recording: its file (in `spikearm.data`, or an absolute path) and the network it was made with, numbered as
    the authors' scripts number neurons — virtual groups from id 1 (0 is their dummy input), then
    real groups from the id after their dummy neuron on."""

    file: str
    network: object
    virtual: tuple
    """Virtual (input) populations in the order the script creates them."""
    real: tuple
    """Real populations in the order the script creates them."""
    fitted: bool
    """True: the calibration table is fitted to it; False: held out, a check that it generalises."""

    @property
    def ideal_chip(self) -> bool:
        """True when the network asks more CAM entries of a neuron than the chip has (the authors'
        16-entry synapses on rings of 8 and 16): replayed beyond the chip (docs/model.md)."""
        return bool(table(self.network).cam_entries().max() > limits.CAM_ENTRIES_PER_NEURON)

    def id_map(self) -> dict:
        """Recorded neuron id → (population, index)."""
        sizes = {p.name: p.size for p in self.network.populations}
        out, next_id = {}, 1
        for names in (self.virtual, self.real):
            for name in names:
                out.update({next_id + i: (name, i) for i in range(sizes[name])})
                next_id += sizes[name]
            next_id += 1  # the dummy neuron between the two
        return out


def _wta(file, positions, offsets, joints=1, fitted=False) -> Recording:
    """`joints` shifted WTAs on core 0 (the authors' WTA script), joint k shifted by offsets[k % len]."""
    if not isinstance(joints, int) or joints < 1:
        raise ValueError(f"joints {joints!r} must be an integer ≥ 1")
    if not offsets:
        raise ValueError("give at least one offset")
    nets = [topologies.shifted_wta(positions, offsets[k % len(offsets)], core_parameters=parameters.AUTHORS_WTA_CORE,
                                   repeat=parameters.AUTHORS_REPEAT) for k in range(joints)]
    if joints == 1:
        return Recording(file, nets[0], ("reference",), ("outR", "inR"), fitted)
    return Recording(file, compose({f"j{k}": net for k, net in enumerate(nets)}, core_stride=0),
                     tuple(f"j{k}.reference" for k in range(joints)),
                     tuple(f"j{k}.{p}" for k in range(joints) for p in ("outR", "inR")), fitted)


def _comparator(file, positions, fitted=False) -> Recording:
    """The authors' comparator script, with its biases."""
    net = topologies.comparator(positions, core_parameters=parameters.AUTHORS_COMPARATOR_RECORDING_CORE,
                                repeat=parameters.AUTHORS_REPEAT)
    return Recording(file, net, ("robot", "reference"), ("cmprobp", "cmprefp", "linh", "cmpout"), fitted)


def _interpolator(file, coarse, fine, offset, fine_threshold=None, fitted=False) -> Recording:
    """The authors' full network, with the paper's biases."""
    net = topologies.interpolator(coarse, fine, offset, fine_threshold=fine_threshold, repeat=parameters.AUTHORS_REPEAT,
                                  core_parameters=(parameters.AUTHORS_WTA_CORE, parameters.AUTHORS_FINE_COMPARATOR_CORE,
                                                   parameters.AUTHORS_COMPARATOR_CORE))
    return Recording(file, net,
                     ("robot_coarse", "robot_fine", "reference"),
                     ("outR", "inR", "cmprobp", "cmprefp", "linh", "cmpout", "fine",
                      "out_inA", "out_inB", "out_cmpA", "out_cmpB", "out_linh", "signal"), fitted)


RECORDINGS = {
    "wta_ring4_offset1": _wta("wta_ring4_offset1.txt", 4, (1,), fitted=True),
    "comparator_4pos": _comparator("comparator_4pos.txt", 4, fitted=True),
    "wta_ring4_offset3": _wta("wta_ring4_offset3.txt", 4, (3,)),
    "wta_ring16_offset3": _wta("wta_ring16_offset3.txt", 16, (3,)),
    "wta_4joints_ring4_offset1": _wta("wta_4joints_ring4_offset1.txt", 4, (1,), joints=4),
    "wta_4joints_ring8_offset3": _wta("wta_4joints_ring8_offset3.txt", 8, (3,), joints=4),
    "interpolator_4x4": _interpolator("interpolator_4x4.txt", 4, 4, 1, fine_threshold=1),
}
"""The authors' published DYNAP-SE2 recordings (data/README.md): the two the table is fitted to,
and five held out — another offset, a 16-ring, four rings of 4 and of 8 sharing one core, the
full network."""
NAMES = tuple(name for name, r in RECORDINGS.items() if r.fitted)
HELD_OUT = tuple(name for name, r in RECORDINGS.items() if not r.fitted)


@dataclass(frozen=True)
class CaseStats:
    """Per responding neuron of one case: (population, index) → (count, last spike after onset ms,
    spikes in the first EARLY_MS)."""

    neurons: dict

    def active(self) -> set:
        return {key for key, (count, _, _) in self.neurons.items() if count > 0}


def _stats(spikes) -> CaseStats:
    """`spikes`: (population, index, ms after the onset) of one case."""
    out = {}
    for p, i, t in spikes:
        count, last, early = out.get((p, i), (0, -np.inf, 0))
        out[(p, i)] = (count + 1, max(last, t), early + (t < EARLY_MS))
    return CaseStats(out)


def _reduced(cases) -> list:
    """Cases as `read` or `replay` give them → a list of CaseStats."""
    return [_stats(spikes) for _, spikes in cases]


def _recording(name) -> Recording:
    if isinstance(name, Recording):
        return name
    if name not in RECORDINGS:
        raise ValueError(f"unknown recording {name!r}; available: {', '.join(RECORDINGS)}")
    return RECORDINGS[name]


def _label(name) -> str:
    return name if isinstance(name, str) else Path(name.file).name


NETWORKS = ("wta", "comparator", "interpolator")
"""The authors' scripts whose networks a recording of one's own can come from."""


def of_network(path, network: str, positions=4, offsets=(1,), joints=1, coarse=4, fine=4,
               fine_threshold=None) -> Recording:
    """A recording of one's own (file `path`, the authors' format and numbering) of one of their
    scripts' networks, with that script's biases: "wta" (`joints` shifted WTAs of `positions` on
    core 0, joint k shifted by offsets[k % len(offsets)]), "comparator" (`positions`) or
    "interpolator" (the full network, C × F, offsets[0], f*). The file may not exist yet: `write`
    makes it from a run of `.network` on a board."""
    path = str(Path(path).resolve())
    if network == "wta":
        return _wta(path, positions, tuple(offsets), joints)
    if network == "comparator":
        return _comparator(path, positions)
    if network == "interpolator":
        return _interpolator(path, coarse, fine, tuple(offsets)[0], fine_threshold)
    raise ValueError(f"network {network!r} must be one of {', '.join(NETWORKS)}")


def _parse(text: str, file: str) -> tuple:
    """(events, timestamps) of a recording's text."""
    try:
        data = ast.literal_eval(text)
        return data["global_events"], data["global_timestamps"]
    except (ValueError, SyntaxError, TypeError, KeyError) as err:
        raise ValueError(f"{file}: not a recording in the authors' format (a Python literal with "
                         f"'global_events' and 'global_timestamps'): {err}") from None


@lru_cache(maxsize=None)
def _shipped(file: str) -> tuple:
    """A recording shipped in `spikearm.data`, parsed once (a fit reads each one thousands of times)."""
    return _parse(resources.files("spikearm.data").joinpath(file).read_text(), file)


def read(name) -> list:
    """Per case of the recording: (stimulus {virtual population: index}, the network's spikes as
    (population, index, ms after the onset)); the onset is the case's first input spike."""
    rec = _recording(name)
    file = Path(rec.file)
    if file.is_absolute() and not file.is_file():
        raise ValueError(f"recording {file}: no such file")
    events, stamps = _parse(file.read_text(), rec.file) if file.is_absolute() else _shipped(rec.file)
    id_map, virtual = rec.id_map(), set(rec.virtual)
    n_virtual = sum(1 for pop, _ in id_map.values() if pop in virtual)
    known = set(id_map) | {0, n_virtual + 1}  # with the two dummies
    cases = []
    for ids, times in zip(events, stamps):
        unknown = sorted(set(ids) - known)
        if unknown:
            raise ValueError(f"{rec.file}: neuron ids {unknown[:5]} are not in the network described "
                             f"(ids 1..{max(id_map)}); check its sizes (positions, joints, coarse, fine)")
        inputs = [(id_map[i], t) for i, t in zip(ids, times) if id_map.get(i, ("?",))[0] in virtual]
        stimulus = {}
        for (pop, index), _ in inputs:
            if stimulus.setdefault(pop, index) != index:
                raise ValueError(f"{rec.file}: a case drives {pop} at {stimulus[pop]} and {index}; "
                                 "one-hot inputs only")
        if not inputs:
            raise ValueError(f"{rec.file}: case {len(cases)} holds no input spike; every case starts with "
                             f"the bursts it sends")
        onset = min(t for _, t in inputs)
        cases.append((stimulus, [(*id_map[i], float(t - onset)) for i, t in zip(ids, times)
                                 if i in id_map and id_map[i][0] not in virtual]))
    return cases


def write(recording: Recording, cases) -> None:
    """A run of `recording.network` on a board as its file, in the authors' format and numbering
    (for `spikearm calibrate --recording`): `cases` holds per case the monitored spikes as
    (time µs, population, index), its input spikes included (`samna_board.run` gives them so)."""
    ids = {key: i for i, key in recording.id_map().items()}
    events, stamps = [], []
    for k, case in enumerate(cases):
        unknown = sorted({(pop, index) for _, pop, index in case} - set(ids))
        if unknown:
            raise ValueError(f"case {k}: {unknown[0]} is not a neuron or input of the recording's network "
                             f"(populations {', '.join(sorted({p for p, _ in ids}))})")
        events.append([ids[(pop, index)] for _, pop, index in case])
        stamps.append([t / 1e3 for t, _, _ in case])
    with atomic_path(recording.file) as tmp:
        tmp.write_text(repr({"global_events": events, "global_timestamps": stamps}) + "\n")


def replay(name, settings: RunSettings = RunSettings()) -> list:
    """The recording's cases on the chip model — its stimuli, the hardware protocol — as `read`
    gives them; a network beyond the chip's CAM (`Recording.ideal_chip`) on an ideal chip."""
    rec = _recording(name)
    sim = replace(settings, protocol=HARDWARE, ideal_chip=rec.ideal_chip).simulator(rec.network)
    chip = sim.chip
    names = np.empty(chip.n_neurons, dtype=object)
    index = np.empty(chip.n_neurons, dtype=np.int64)
    for pop, sl in chip.neuron_slices.items():
        names[sl] = pop
        index[sl] = np.arange(sl.stop - sl.start)
    cases, runner = [], Cases(ModelChip(sim=sim), HARDWARE, sim.dt_s)
    for stimulus, _ in read(name):
        record, _, start = runner.run(stimulus)
        cases.append((stimulus, [(names[i], int(index[i]), (t - start) * 1e3)
                                 for i, t in zip(record.ids, record.times_s)]))
    return cases


def load(name) -> list:
    """The recording `name` as a list of CaseStats."""
    return _reduced(read(name))


def simulate(name, settings: RunSettings = RunSettings()) -> list:
    """The recording's cases replayed on the chip model, reduced like `load`."""
    return _reduced(replay(name, settings))


def population_medians(cases: list) -> dict:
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


def compare(name, settings: RunSettings = RunSettings(), replayed=None) -> dict:
    """Recorded vs simulated: per-population summaries and the fraction of cases whose set of
    responding neurons is identical. `replayed`: `replay(name, settings)`, if already run."""
    replayed = replay(name, settings) if replayed is None else replayed
    recorded, simulated = load(name), _reduced(replayed)
    same = [r.active() == s.active() for r, s in zip(recorded, simulated)]
    ideal = {"ideal_chip": True} if _recording(name).ideal_chip else {}
    return {"recording": _label(name), **ideal, "recorded": population_medians(recorded),
            "simulated": population_medians(simulated), "cases": len(recorded), "same_responders": float(np.mean(same)),
            "mismatched_cases": [k for k, ok in enumerate(same) if not ok]}


@dataclass(frozen=True, eq=False)
class ReplayComparison:
    """A recording beside the model's replay of it: both sides' cases as `read` gives them, and
    `compare`'s figures (`compared`)."""

    recording: Recording
    label: str
    settings: RunSettings
    recorded: list
    replayed: list
    compared: dict

    def to_dict(self) -> dict:
        return dict(self.compared)

    def summary(self) -> str:
        """How many cases have the chip's responding neurons, then per population the model's
        median count and last spike against the chip's."""
        n = self.compared["cases"]
        k = n - len(self.compared["mismatched_cases"])
        lines = [f"{self.label} ({'fitted' if self.recording.fitted else 'held out'}): same responding neurons in "
                 f"{k / n:.0%} of {words.count(n, 'case')}"]
        for pop, rec in self.compared["recorded"].items():
            sim = self.compared["simulated"].get(pop, {"count": 0.0, "duration_ms": 0.0})
            lines.append(f"  {pop:10s} count chip {rec['count']:5.1f} model {sim['count']:5.1f} "
                         f"({sim['count'] / rec['count'] - 1:+.0%})   last spike chip {rec['duration_ms']:5.1f} ms "
                         f"model {sim['duration_ms']:5.1f} ms "
                         f"({sim['duration_ms'] / max(rec['duration_ms'], 1.0) - 1:+.0%})")
        return "\n".join(lines)


def comparison(name, settings: RunSettings = RunSettings()) -> ReplayComparison:
    """The recording `name` against its replay on the model (replayed once, for `compare` and the figure)."""
    replayed = replay(name, settings)
    return ReplayComparison(_recording(name), _label(name), settings, read(name), replayed,
                            compare(name, settings, replayed))
