"""Wall time per simulated second against network size, spikearm and Brian2 (cython target).

    python benchmarks/scaling.py [--no-peer] [--json PATH] [--png PATH]

Networks of 1 … 3 226 instances of the paper's interpolator (31 … 100 006 neurons), each with its
own mismatch (CV 0.2), dt 25 µs, under two loads: `bursts`, the full-network sweep's first case
(bursts, 500 ms read-out, 100 ms gap: mostly quiet, as in the sweeps and the Monte Carlo yield),
and `poisson`, 100 Hz Poisson spikes on every input (always busy). Each point runs in its own child
process (see run.py). Brian2 runs its cython target (its generated code is compiled once and
cached, where cpp_standalone compiles every network anew), timed after a warm-up step.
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
INSTANCES = (1, 10, 100, 1000, 3226)
PEER_MAX_INSTANCES = 1000
"""Brian2 is run up to this size (its 100 006-neuron points take minutes on two shared cores)."""
LOADS = {"bursts": 0.6, "poisson": 0.2}
"""Load → simulated seconds."""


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
        t = time.perf_counter()
        spikes = int(sim.count_spikes(duration, inputs).sum())
        wall = time.perf_counter() - t
    else:
        sys.path.insert(0, HERE)
        import peer_brian2

        with tempfile.TemporaryDirectory() as work:
            out = peer_brian2.run(chip, inputs, duration, 25e-6, engine, workdir=work)
        wall, spikes = out["run_s"], out["spikes"]
    return {"neurons": chip.n_neurons, "simulated_s": duration, "wall_s": wall, "spikes": spikes,
            "wall_per_simulated_s": wall / duration}


def spawn(instances, load, engine):
    cmd = [sys.executable, os.path.abspath(__file__), "--child", f"{instances},{load},{engine}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        return {"error": (proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    styles = {"spikearm": "o-", "cython": "s--"}
    colours = {"bursts": "tab:blue", "poisson": "tab:red"}
    for engine in styles:
        for load in LOADS:
            pts = sorted((r["neurons"], r["wall_per_simulated_s"]) for r in rows
                         if r["engine"] == engine and r["load"] == load and "error" not in r)
            if pts:
                label = f"{'spikearm' if engine == 'spikearm' else 'Brian2 ' + engine}, {load}"
                ax.plot(*zip(*pts), styles[engine], color=colours[load], label=label)
    ax.axhline(1.0, color="grey", lw=0.8, ls=":")
    ax.text(35, 1.1, "real time", color="grey", fontsize=8)
    ax.set(xscale="log", yscale="log", xlabel="neurons (interpolator instances × 31)",
           ylabel="wall s per simulated s", title="spikearm against Brian2, dt 25 µs, CV 0.2")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-peer", action="store_true", help="spikearm only (no Brian2)")
    ap.add_argument("--json", default=os.path.join(HERE, "scaling.json"))
    ap.add_argument("--png", default=os.path.join(HERE, "scaling.png"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        instances, load, engine = args.child.split(",")
        return print(json.dumps(child(int(instances), load, engine)))
    engines = ["spikearm"] + ([] if args.no_peer else ["cython"])
    rows = []
    for instances in INSTANCES:
        for load in LOADS:
            for engine in engines:
                if engine != "spikearm" and instances > PEER_MAX_INSTANCES:
                    continue
                row = {"instances": instances, "load": load, "engine": engine, **spawn(instances, load, engine)}
                print(json.dumps(row), file=sys.stderr, flush=True)
                rows.append(row)
    with open(args.json, "w") as f:
        json.dump({"rows": rows}, f, indent=1)
    plot(rows, args.png)


if __name__ == "__main__":
    main()
