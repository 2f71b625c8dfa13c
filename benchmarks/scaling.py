"""Time per simulated second against network size (and instances), spikearm and Brian2 cpp_standalone.

    python benchmarks/scaling.py [--no-peer] [--json PATH] [--png PATH]

Networks of 1 … 3 226 instances of the paper's interpolator (31 … 100 006 neurons), each with its
own mismatch (CV 0.2), dt 25 µs, under two loads: `bursts`, the full-network sweep's first case
(bursts, 500 ms read-out, 100 ms gap: mostly quiet, as in the sweeps and the Monte Carlo yield),
and `poisson`, 100 Hz Poisson spikes on every input (always busy). Each point runs in its own child
process (see run.py). Brian2 runs cpp_standalone (its compile is not timed) on one thread without
OpenMP, timed by CPU time as spikearm is in that comparison, and with OpenMP on every core, timed by
the wall clock as spikearm is in that one (spikearm steps one network on one thread). A ratio
counts only where both engines' spike counts agree within run.py's tolerance.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from run import SPIKE_TOLERANCE, THREADS  # noqa: E402

INSTANCES = (1, 10, 100, 1000, 3226)
NEURONS_PER_INSTANCE = 31
PEER_MAX_INSTANCES = 1000
"""Brian2 is run up to this size (its 100 006-neuron points take minutes on two shared cores)."""
LOADS = {"bursts": 0.6, "poisson": 0.2}
"""Load → simulated seconds."""
PEERS = {"cpp_standalone": 0, "cpp_all": THREADS}
"""Brian2's runs → OpenMP threads (0: none, timed by CPU time; else by the wall clock)."""


def clock(engine) -> str:
    """The row key an engine's time is compared by: Brian2 with OpenMP by the wall clock, else CPU time."""
    return "wall_s" if PEERS.get(engine) else "cpu_s"


def _network(instances, load):
    """(chip arrays, input spikes, simulated seconds) of a point."""
    from spikearm.chip.instance import from_spec
    from spikearm.chip.settings import RunSettings
    from spikearm.engine import InputSpikes
    from spikearm.engine.inputs import poisson
    from spikearm.experiments.sweeps import sweep_interpolator
    from spikearm.network import topologies

    chip = from_spec(topologies.joints([topologies.interpolator()] * instances), seed=0, mismatch_cv=0.2,
                     ideal_chip=True)  # up to 3 226 instances: far more than a board holds
    duration = LOADS[load]
    if load == "poisson":
        return chip, poisson(np.arange(chip.n_inputs), 100.0, 0.0, duration, np.random.default_rng(0)), duration
    stim = sweep_interpolator(4, 4, 1, None, RunSettings(seed=0)).inputs
    first = stim.times_s < duration
    per = chip.n_inputs // instances
    chans = (stim.channels[first][None, :] + per * np.arange(instances)[:, None]).ravel()
    return chip, InputSpikes(np.tile(stim.times_s[first], instances), chans), duration


def child(instances, load, engine):
    chip, inputs, duration = _network(instances, load)
    if engine == "spikearm":
        from spikearm.engine import Simulator

        sim = Simulator(chip, 25e-6)
        sim.run(250e-6)  # compiled kernels load from the cache; not timed
        sim.reset()
        t, cpu = time.perf_counter(), time.process_time()
        spikes = int(sim.count_spikes(duration, inputs).sum())
        wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    else:
        import peer_brian2

        with tempfile.TemporaryDirectory() as work:
            out = peer_brian2.run(chip, inputs, duration, 25e-6, "cpp_standalone", workdir=work,
                                  threads=PEERS[engine])
        spikes, timed = out["spikes"], out["run_s"]
        wall, cpu = (timed, None) if PEERS[engine] else (None, timed)
    return {"neurons": chip.n_neurons, "simulated_s": duration, "wall_s": wall, "cpu_s": cpu, "spikes": spikes}


def spawn(instances, load, engine):
    cmd = [sys.executable, os.path.abspath(__file__), "--child", f"{instances},{load},{engine}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        return {"error": (proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def ratios(rows) -> list:
    """Per size and load, Brian2's time over spikearm's (one thread) where the spike counts agree:
    Brian2 on one thread by CPU time, on every core by the wall clock, spikearm by the same clock; a
    row per ratio."""
    out = []
    mine = {(r["instances"], r["load"]): r for r in rows if r["engine"] == "spikearm" and "error" not in r}
    for r in rows:
        mate = mine.get((r["instances"], r["load"]))
        if r["engine"] == "spikearm" or "error" in r or mate is None:
            continue
        key = clock(r["engine"])
        agree = abs(r["spikes"] - mate["spikes"]) <= SPIKE_TOLERANCE * max(mate["spikes"], 1)
        out.append({"instances": r["instances"], "load": r["load"], "engine": r["engine"], "neurons": r["neurons"],
                    "clock": key, "spikes": [mate["spikes"], r["spikes"]],
                    "ratio": r[key] / mate[key] if agree and mate[key] else None})
    return out


STYLES = {"spikearm": ("o-", "spikearm, 1 thread, CPU s"), "cpp_standalone": ("s--", "Brian2 cpp, 1 thread, CPU s"),
          "cpp_all": ("^:", f"Brian2 cpp, {THREADS} threads, wall s")}
COLOURS = {"bursts": "tab:blue", "poisson": "tab:red"}


def plot(rows, path):
    """Time per simulated second against size; beside it, Brian2's time over spikearm's where rated."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    rated = [q for q in ratios(rows) if q["ratio"]]
    fig, panels = plt.subplots(1, 2 if rated else 1, figsize=(11 if rated else 6.4, 4.4), squeeze=False)
    ax = panels[0, 0]
    for engine, (style, label) in STYLES.items():
        key = clock(engine)
        for load in LOADS:
            pts = sorted((r["neurons"], r[key] / r["simulated_s"]) for r in rows
                         if r["engine"] == engine and r["load"] == load and "error" not in r)
            if pts:
                ax.plot(*zip(*pts), style, color=COLOURS[load], label=f"{label}, {load}")
    ax.axhline(1.0, color="grey", lw=0.8, ls=":")
    ax.text(35, 1.1, "real time", color="grey", fontsize=8)
    ax.set(xscale="log", yscale="log", xlabel="neurons", ylabel="s per simulated s", ylim=(1e-5, None),
           title="time per simulated second, dt 25 µs, CV 0.2")
    if rated:
        rx = panels[0, 1]
        for r_engine in PEERS:
            style, label = STYLES[r_engine]
            for load in LOADS:
                pts = sorted((q["neurons"], q["ratio"]) for q in rated if q["engine"] == r_engine and q["load"] == load)
                if pts:
                    rx.plot(*zip(*pts), style, color=COLOURS[load], label=f"{label}, {load}")
        rx.axhline(1.0, color="grey", lw=0.8, ls=":")
        rx.set(xscale="log", yscale="log", xlabel="neurons", ylabel="Brian2 cpp time / spikearm time",
               title="Brian2's time / spikearm's on 1 thread (spikes agree)")
    for a in fig.axes:
        top = a.secondary_xaxis("top", functions=(lambda n: n / NEURONS_PER_INSTANCE,
                                                  lambda i: i * NEURONS_PER_INSTANCE))
        top.set_xlabel("interpolator instances", fontsize=8)
        for axis in (a.xaxis, top.xaxis):
            axis.set_minor_formatter(NullFormatter())
        a.grid(True, which="both", lw=0.3)
        a.legend(fontsize=7, loc="lower right" if a is ax else "upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-peer", action="store_true", help="spikearm only (no Brian2)")
    ap.add_argument("--json", default=os.path.join(HERE, "scaling.json"))
    ap.add_argument("--png", default=os.path.join(HERE, "scaling.png"))
    ap.add_argument("--instances", default=",".join(map(str, INSTANCES)), help="sizes, in interpolator instances")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        instances, load, engine = args.child.split(",")
        return print(json.dumps(child(int(instances), load, engine)))
    engines = ["spikearm"] + ([] if args.no_peer else list(PEERS))
    rows = []
    for instances in map(int, args.instances.split(",")):
        for load in LOADS:
            for engine in engines:
                if engine != "spikearm" and instances > PEER_MAX_INSTANCES:
                    continue
                row = {"instances": instances, "load": load, "engine": engine, **spawn(instances, load, engine)}
                print(json.dumps(row), file=sys.stderr, flush=True)
                rows.append(row)
    machine = {"cpus": os.cpu_count(), "load_average": os.getloadavg(), "date": time.strftime("%Y-%m-%d")}
    sys.path.insert(0, os.path.join(HERE, "..", "src"))
    from spikearm.io import write_json

    write_json(args.json, {"machine": machine, "rows": rows, "ratios": ratios(rows)})
    plot(rows, args.png)


if __name__ == "__main__":
    main()
