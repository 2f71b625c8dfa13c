"""A network as a PyNN model (simulator-independent: NEST, SpiNNaker through sPyNNaker), and a chip
of the host's interface (chip.interface.Chip) that runs it.

Two mappings (PRESETS):
- `derived`: each population a LIF point neuron with one exponential current receptor per dendrite
  (AMPA, NMDA, GABA, SHUNT), from the chip model's LIF form (platforms.lif, its losses there):
  v_rest = v_reset = −65 mV and v_thresh = −50 mV stand for the LIF's rest and threshold, cm so
  that a synapse's jump in nA moves v as the chip's moves I_mem, tau_m, tau_refrac and each
  dendrite's tau_syn the chip's, delays the chip's (at least a time step), time step the model's;
- `paper`: the authors' SpiNNaker model of their interpolator — IF_curr_exp, cm 0.27 nF, tau_m 3 ms,
  tau_refrac 1 ms, tau_syn 0.3 ms, every synapse 6.0 nA (excitatory for AMPA and NMDA, inhibitory
  for GABA and SHUNT), delays 1 ms, 1 ms time step; rest and reset −60 mV, threshold −57.5 mV (the
  group's SpiNNaker neurons that "fire a spike when they receive a spike", their sPyMem code).
"""

import shutil
from pathlib import Path

import numpy as np

from ..dynapse2 import limits
from ..io import atomic_path, write_json
from . import lif, pynn_build

BACKENDS = {"nest": "nest", "spinnaker": "spiNNaker"}
"""`--chip pynn:NAME` → the PyNN backend module pyNN.<module>."""
INSTALL = {"nest": "pip install pyNN nest-simulator",
           "spinnaker": "pip install sPyNNaker, then configure the board in ~/.spynnaker.cfg "
                        "(spinnakermanchester.github.io)"}
PRESETS = ("derived", "paper")
LEAD_STEPS = 3
"""A spike source's spikes set now play from this many time steps ahead (PyNN takes a delay off them);
an event due sooner is played then, on the time grid."""
V_REST_MV, V_THRESH_MV = -65.0, -50.0
AUTHORS_CELL = {"cm": 0.27, "tau_m": 3.0, "tau_refrac": 1.0, "tau_syn_E": 0.3, "tau_syn_I": 0.3, "v_rest": -60.0,
                "v_reset": -60.0, "v_thresh": -57.5}
AUTHORS_WEIGHT_NA, AUTHORS_DELAY_MS, AUTHORS_STEP_MS = 6.0, 1.0, 1.0
"""The authors' SpiNNaker interpolator, as reported from their public code's SpiNNaker/ folder (not in
any source here; the threshold from the group's sPyMem)."""
BURST_SPACING_STEPS = int(AUTHORS_CELL["tau_refrac"] / AUTHORS_STEP_MS) + 1
"""`paper`: a burst's spikes on one channel go this many steps apart — a SpiNNaker spike source sends
one spike a step, and the authors' relays, refractory for 1 ms, answer one every other step."""


def _derived_population(g):
    k_mV_per_A = (V_THRESH_MV - V_REST_MV) / (g.threshold_A - g.v_rest_A)
    tau_m_ms = g.tau_mem_s * 1e3
    params = {"tau_m": tau_m_ms, "cm": tau_m_ms / (k_mV_per_A * g.r * 1e-9), "v_rest": np.full(g.size, V_REST_MV),
              "v_thresh": np.full(g.size, V_THRESH_MV), "v_reset": np.full(g.size, V_REST_MV),
              "tau_refrac": g.refractory_s * 1e3}
    return params


def model(network, preset="derived", seed=0, mismatch_cv=0.0, dt_s=25e-6) -> dict:
    """`network` (a spec) as a PyNN model description (platforms.pynn_build's JSON, PyNN's units),
    by `preset` (PRESETS), from its chip instance (`seed`, `mismatch_cv`: nominal by default)."""
    return _model(lif.lif_network(network, seed, mismatch_cv), preset, seed, mismatch_cv, dt_s)


def _model(net, preset, seed, mismatch_cv, dt_s) -> dict:
    """`model` of the LIF form `net` (lif.LIFNetwork)."""
    if preset not in PRESETS:
        raise ValueError(f"PyNN mapping {preset!r}: use one of {', '.join(PRESETS)}")
    paper = preset == "paper"
    step_ms = AUTHORS_STEP_MS if paper else dt_s * 1e3
    receptors = {g.name: sorted({p.dendrite for p in net.projections if p.target == g.name}) for g in net.groups}
    pops = []
    for g in net.groups:
        if paper:
            pops.append({"name": g.name, "size": g.size, "cell": "IF_curr_exp", "parameters": AUTHORS_CELL})
            continue
        # PyNN's point neurons take one tau_syn per receptor and population: the mean (mismatch aside, the core's)
        tau = {d: float(g.tau_syn_s[limits.DENDRITES.index(d)].mean() * 1e3) for d in receptors[g.name]}
        pops.append({"name": g.name, "size": g.size, "cell": "LIF", "receptors": tau,
                     "parameters": {k: np.maximum(v, step_ms).tolist() if k == "tau_refrac" else v.tolist()
                                    for k, v in _derived_population(g).items()}})
    projections = []
    for p in net.projections:
        post, pre = np.nonzero(p.weight_A)
        if paper:
            receptor = "excitatory" if lif.SIGN[p.dendrite] > 0 else "inhibitory"  # PyNN: inhibitory currents < 0
            weight, delay = np.full(len(pre), AUTHORS_WEIGHT_NA * lif.SIGN[p.dendrite]), AUTHORS_DELAY_MS
        else:
            receptor, weight, delay = p.dendrite, p.weight_A[post, pre] * 1e9, max(p.delay_s * 1e3, step_ms)
        projections.append({"source": p.source, "target": p.target, "receptor": receptor, "pre": pre.tolist(),
                            "post": post.tolist(), "weight_nA": weight.tolist(), "delay_ms": delay})
    return {"kind": "spikearm.pynn", "preset": preset, "timestep_ms": step_ms, "seed": seed,
            "mismatch_cv": mismatch_cv, "lost": list(lif.LOST),
            "inputs": [{"name": n, "size": s} for n, s in net.inputs.items()], "populations": pops,
            "projections": projections}


def write(path, description) -> Path:
    """Write a PyNN model description to `path` (JSON) and its runner (platforms/pynn_build.py) beside
    it as PATH's stem + .py; returns the runner's path."""
    path = Path(path)
    write_json(path, description)
    runner = path.with_suffix(".py")
    with atomic_path(runner) as tmp:
        shutil.copyfile(pynn_build.__file__, tmp)
    return runner


def runtime(backend):
    """The PyNN backend module for `--chip pynn:BACKEND`, or one line saying how to get it."""
    if backend not in BACKENDS:
        raise ValueError(f"--chip pynn:{backend}: use pynn:{' or pynn:'.join(BACKENDS)}")
    try:
        return pynn_build.backend(BACKENDS[backend])
    except ImportError as err:
        raise RuntimeError(f"--chip pynn:{backend} needs PyNN with its {backend} backend ({err}): "
                           f"{INSTALL[backend]}") from None


class PyNNChip:
    """A network's PyNN model on a backend behind the host's chip interface: inputs are queued
    (`send`), played and simulated up to `wait_until`'s time, spikes read back (`receive`) with the
    chip model's neuron ids (its `layout`). Through PyNN's calls alone (NestChip: NEST's own)."""

    lead_us, margin_us = 0, 0

    def __init__(self, model, layout, backend="nest", spacing_steps=0):
        self.sim = runtime(backend)
        self.name = f"pynn:{backend}"
        self.layout, self.model = layout, model
        self.step_ms = self.model["timestep_ms"]
        self.spacing_steps = spacing_steps
        self.pops = pynn_build.build(self.sim, self.model, record=self.records)
        self._queued, self._set = [], {}  # events to send (µs, channel); per channel, the steps set to play
        self._inputs = [(name, s) for name, s in self.layout.input_slices.items()]
        self._now_ms = 0.0

    @staticmethod
    def of(model, layout, backend="nest", spacing_steps=0) -> "PyNNChip":
        """A PyNN model description (pynn_build's JSON) with its `layout` on `backend` (NEST: NestChip);
        a burst's spikes on one channel go at least `spacing_steps` steps apart."""
        return (NestChip if backend == "nest" else PyNNChip)(model, layout, backend, spacing_steps)

    records = True
    """Do the populations record their spikes through PyNN (what `receive` reads)?"""

    def apply(self, config: dict) -> None:
        raise ValueError("a PyNN model is built from the network itself, not from a DYNAP-SE2 configuration")

    def send(self, channels, times_us) -> None:
        self._queued += zip(np.asarray(times_us, float).tolist(), np.asarray(channels, np.int64).tolist())

    def now_us(self) -> int:
        return int(round(self._now_ms * 1e3))

    def wait_until(self, t_us: int) -> None:
        end_ms = np.floor(t_us * 1e-3 / self.step_ms + 1e-9) * self.step_ms
        if end_ms <= self._now_ms:
            return
        due = sorted(e for e in self._queued if e[0] * 1e-3 < end_ms)
        self._queued = [e for e in self._queued if e[0] * 1e-3 >= end_ms]
        first = int(np.rint(self._now_ms / self.step_ms)) + LEAD_STEPS
        by_channel = {}
        for t_us_, channel in due:
            by_channel.setdefault(channel, []).append(t_us_)
        for channel, times_us in by_channel.items():
            steps = [k for k in self._set.get(channel, []) if k >= first]  # set before, not yet played
            for t_us_ in times_us:
                k = max(int(np.ceil(t_us_ * 1e-3 / self.step_ms - 1e-9)), first)
                steps.append(max(k, steps[-1] + self.spacing_steps) if steps else k)
            self._set[channel] = steps
            name, s = next((n, s) for n, s in self._inputs if s.start <= channel < s.stop)
            self._play(name, channel - s.start, [round(k * self.step_ms, 6) for k in steps])
        self._advance(end_ms)
        self._now_ms = end_ms

    def _play(self, population, index, times_ms) -> None:
        self.pops[population][index].spike_times = self.sim.Sequence(times_ms)

    def _advance(self, end_ms) -> None:
        self.sim.run_until(end_ms)

    def receive(self) -> tuple:
        times, ids = [], []
        for name, s in self.layout.neuron_slices.items():
            for index, t_ms in pynn_build.spikes(self.pops[name]):
                times.append(int(round(t_ms * 1e3)))
                ids.append(s.start + index)
        order = np.argsort(times, kind="stable")
        return np.array(times, np.int64)[order], np.array(ids, np.int64)[order]

    def close(self) -> None:
        self.sim.end()


class NestChip(PyNNChip):
    """PyNNChip on NEST, built through PyNN but played, stepped and read through NEST itself: PyNN's
    per-call clock and delay reads (NEST's kernel status, ≈ 1–10 ms each, growing as a run goes) and
    its get_data (≈ 17 ms a population) would cost seconds per simulated second."""

    records = False

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        nest = self.nest = self.sim.nest
        self._recorder, self._to_id = nest.Create("spike_recorder"), {}
        for name, s in self.layout.neuron_slices.items():
            nodes = self.pops[name].node_collection
            nest.Connect(nodes, self._recorder)
            self._to_id.update({int(node): s.start + k for k, node in enumerate(nodes.tolist())})
        self._generators = {name: self.pops[name].node_collection_source for name in self.layout.input_slices}
        self._delay_ms = nest.GetKernelStatus("min_delay")  # PyNN's sources reach their parrots this late
        self._started = False

    def _play(self, population, index, times_ms) -> None:
        self._generators[population][index].set(spike_times=[t - self._delay_ms for t in times_ms])

    def _advance(self, end_ms) -> None:
        if not self._started:  # PyNN's first run connects the sources' parrots and runs a delay ahead
            self.sim.run_until(end_ms)
            self._started = True
        else:
            self.nest.Simulate(end_ms - self._now_ms)

    def receive(self) -> tuple:
        events = self._recorder.get("events")
        self._recorder.set(n_events=0)
        times = np.rint(np.asarray(events["times"], float) * 1e3).astype(np.int64)
        ids = np.array([self._to_id[int(n)] for n in events["senders"]], np.int64)
        order = np.argsort(times, kind="stable")
        return times[order], ids[order]


def chip(network, backend="nest", preset="derived", seed=0, mismatch_cv=0.0, dt_s=25e-6) -> PyNNChip:
    """`network`'s PyNN model (its chip instance `seed`, `mismatch_cv`; time step `dt_s`) on `backend`
    behind the chip interface (NEST: NestChip)."""
    if preset == "paper" and mismatch_cv:
        raise ValueError(f"the authors' SpiNNaker model (--preset paper) has no device mismatch, not "
                         f"{mismatch_cv:g}: give --mismatch 0")
    net = lif.lif_network(network, seed, mismatch_cv)
    return PyNNChip.of(_model(net, preset, seed, mismatch_cv, dt_s), net.layout, backend,
                       BURST_SPACING_STEPS if preset == "paper" else 0)
