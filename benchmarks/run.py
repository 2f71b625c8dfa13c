"""spikearm against Brian2 on the same chip model, side by side in one run (see benchmarks/README.md).

    python benchmarks/run.py [--quick] [--json PATH] [--cases paper,arm64,...] [--baseline SRC]

Each case runs in its own child process per engine and repetition (so peak memory is the case's
own), engines alternating: spikearm, Brian2 cpp_standalone on one thread and with OpenMP on every
core, Brian2 cython, spikearm, ... — each timed around its run alone: one thread by CPU time on both
sides, every core by the wall clock on both sides (docs in benchmarks/README.md).
Medians are reported; a ratio is printed only when both engines' total spike counts agree
within 5 %. `--baseline SRC` also runs the spikearm found in the source directory SRC (e.g. an
export of main's `src/`) in the same alternation, for a before/after ratio of one run.
"""

import argparse
import importlib.util
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CASES = ("paper", "paper_busy", "arm64", "large", "montecarlo", "loop1", "loop6", "loop_yield")
PEERED = {"paper", "paper_busy", "arm64"}
THREADS = os.cpu_count() or 1
"""Brian2 cpp_standalone runs each peered case on one thread without OpenMP (timed by CPU time, as
spikearm's `cpu_s`) and with OpenMP on every core (timed by the wall clock, as spikearm's `wall_s`);
spikearm steps one network on one thread."""
SPIKE_TOLERANCE = 0.05


def _network(name, quick):
    """(chip arrays, input spikes, simulated seconds, dt) of a network case."""
    from spikearm.chip.instance import from_spec
    from spikearm.chip.settings import RunSettings
    from spikearm.engine.inputs import poisson
    from spikearm.experiments.sweeps import sweep_interpolator
    from spikearm.network import spec, topologies

    if name == "paper":  # the full-network sweep's stimuli, replayed open loop
        sweep = sweep_interpolator(4, 4, 1, None, RunSettings(seed=0))
        chip = from_spec(sweep.network, seed=0, mismatch_cv=sweep.settings.mismatch_cv)  # the instance it ran on
        return chip, sweep.inputs, sweep.record.stop_s, 25e-6
    if name == "paper_busy":  # the same network never quiet: Poisson 200 Hz on every input channel, 2 s
        chip = from_spec(topologies.interpolator(), seed=0, mismatch_cv=0.2)
        return chip, poisson(np.arange(chip.n_inputs), 200.0, 0.0, 2.0, np.random.default_rng(0)), 2.0, 25e-6
    positions, joints = {"arm64": (64, 6), "large": (256, 66)}[name]
    part = spec.compose({"wta": topologies.shifted_wta(positions, 1), "cmp": topologies.comparator(positions)})
    net = topologies.joints([part] * joints)
    chip = from_spec(net, seed=0, mismatch_cv=0.2, ideal_chip=True)  # speed cases: larger than a board
    duration = {"arm64": 2.0 if quick else 10.0, "large": 1.0}[name]
    inputs = poisson(np.arange(chip.n_inputs), 100.0, 0.0, duration, np.random.default_rng(0))
    return chip, inputs, duration, 1e-4


def child_spikearm(name, quick):
    from spikearm.engine import Simulator

    if name == "montecarlo":
        return _montecarlo(quick)
    if name == "loop_yield":
        return _loop_yield(quick)
    if name.startswith("loop"):
        return _loop(int(name[4:]), quick)
    t_build = time.perf_counter()
    chip, inputs, duration, dt = _network(name, quick)
    sim = Simulator(chip, dt)
    sim.run(10 * dt)  # compiled kernels load from the cache; not timed
    sim.reset()
    build_s = time.perf_counter() - t_build
    t, cpu = time.perf_counter(), time.process_time()
    if name == "large" and hasattr(sim, "count_spikes"):  # 84 M spikes: counted, not kept
        spikes = int(sim.count_spikes(duration, inputs).sum())
    else:
        spikes = int(sim.run(duration, inputs).ids.size)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    return {"neurons": chip.n_neurons, "synapses": chip.n_synapses, "simulated_s": duration,
            "wall_s": wall, "cpu_s": cpu, "spikes": spikes, "build_s": build_s}


def _montecarlo(quick):
    """Instances batched in one block-diagonal network (each with its own mismatch), two threads."""
    from concurrent.futures import ThreadPoolExecutor

    from spikearm.chip.instance import from_spec
    from spikearm.chip.settings import RunSettings
    from spikearm.engine import Simulator
    from spikearm.experiments.sweeps import sweep_interpolator
    from spikearm.network import topologies

    instances = 200 if quick else 1000
    threads = 2
    stim = sweep_interpolator(4, 4, 1, None, RunSettings(seed=0)).inputs
    first = stim.times_s < 1.0
    per = instances // threads
    sims = []
    for k in range(threads):
        chip = from_spec(topologies.joints([topologies.interpolator()] * per), seed=k, mismatch_cv=0.2,
                         ideal_chip=True)  # hundreds of instances: far more than a board holds
        n_in = chip.n_inputs // per
        from spikearm.engine import InputSpikes
        times = np.tile(stim.times_s[first], per)
        chans = (stim.channels[first][None, :] + n_in * np.arange(per)[:, None]).ravel()
        sims.append((Simulator(chip, 25e-6), InputSpikes(times, chans)))
    for sim, _ in sims:
        sim.run(250e-6)
        sim.reset()
    t = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:
        recs = list(pool.map(lambda s: s[0].run(1.0, s[1]), sims))
    wall = time.perf_counter() - t
    return {"neurons": sum(s.chip.n_neurons for s, _ in sims), "synapses": sum(s.chip.n_synapses for s, _ in sims),
            "simulated_s": 1.0, "instances": instances, "wall_s": wall, "spikes": int(sum(r.ids.size for r in recs)),
            "instance_s_per_wall_s": instances / wall}


def _loop(n_joints, quick):
    from spikearm import loop
    from spikearm.robot.joints import JOINTS

    names = ("J1", "J2", "J3", "J4", "J5", "J6")[:n_joints]
    tasks = [loop.JointTask(JOINTS[n], (0, 3) * 6, 4, 4, 1) for n in names]
    loop.run(tasks[:1], "snn", max_s=0.01)  # load the compiled loop
    t = time.perf_counter()
    result = loop.run(tasks, "snn", max_s=10.0)
    wall = time.perf_counter() - t
    return {"neurons": result.chip.n_neurons, "synapses": result.chip.n_synapses, "simulated_s": float(result.t_s[-1]),
            "wall_s": wall, "spikes": int(result.spikes.ids.size)}


def _loop_yield(quick):
    """`spikearm yield --network loop --bias 2:DESC_IGAIN_P=0,24`: J1's suite (the robust preset's
    network) on 500 (quick: 100) instances, a Dask worker per core, wall clock (the workers' CPU is
    not this process's); `spikes` holds the instances that complete."""
    from spikearm import loop
    from spikearm.experiments.montecarlo import BiasAxis, run_yield
    from spikearm.network.parameters import PRESETS
    from spikearm.robot.joints import JOINTS

    instances = 100 if quick else 500
    task = loop.JointTask(JOINTS["J1"], (0, 1), 4, 4, 1, redundancy=PRESETS["robust"])
    chip = loop.run([task], "snn", max_s=0.01).chip
    t = time.perf_counter()
    result = run_yield("loop", [BiasAxis.parse("2:DESC_IGAIN_P=0,24")], instances, 0.2, "local",
                       redundancy=PRESETS["robust"])
    wall = time.perf_counter() - t
    return {"neurons": chip.n_neurons, "synapses": chip.n_synapses, "simulated_s": 0.0, "instances": instances,
            "wall_s": wall, "spikes": int(result.ok.sum()), "instances_per_wall_s": instances / wall}


def child_brian2(name, quick, engine):
    sys.path.insert(0, HERE)
    import peer_brian2

    chip, inputs, duration, dt = _network(name, quick)
    target, threads = ("cpp_standalone", THREADS) if engine == "cpp_all" else (engine, 0)
    with tempfile.TemporaryDirectory() as work:
        out = peer_brian2.run(chip, inputs, duration, dt, target, workdir=work, threads=threads)
    return {"wall_s": out["run_s"], "compile_s": out["compile_s"], "spikes": out["spikes"]}


def child(args):
    if args.engine == "spikearm":
        out = child_spikearm(args.child, args.quick)
    else:
        out = child_brian2(args.child, args.quick, args.engine)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def spawn(case, engine, quick, baseline=None):
    """Run one case in a child process; `engine` "baseline" is spikearm imported from `baseline`."""
    env = dict(os.environ)
    if engine == "baseline":
        env["PYTHONPATH"] = os.pathsep.join([baseline] + [p for p in [env.get("PYTHONPATH")] if p])
        engine = "spikearm"
    cmd = [sys.executable, os.path.abspath(__file__), "--child", case, "--engine", engine]
    cmd += ["--quick"] if quick else []
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def median(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.median(vals)) if vals else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two repetitions, shorter arm64, 200 Monte Carlo instances")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--no-peer", action="store_true", help="spikearm only (no Brian2)")
    ap.add_argument("--baseline", help="also run the spikearm of this source directory (before/after)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--engine", default="spikearm", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args)
    cases = [c for c in args.cases.split(",") if c]
    unknown = set(cases) - set(CASES)
    if unknown:
        ap.error(f"unknown cases {sorted(unknown)}; choose from {', '.join(CASES)}")
    peer = not args.no_peer
    if peer:
        if importlib.util.find_spec("brian2") is None:
            ap.error("Brian2 is not installed: pip install -e '.[bench]' (or run with --no-peer)")
    reps = 2 if args.quick else 3
    results = []
    for case in cases:
        engines = (["spikearm"] + (["baseline"] if args.baseline else [])
                   + (["cpp_standalone", "cpp_all", "cython"] if peer and case in PEERED else []))
        runs = {e: [] for e in engines}
        for _ in range(reps if case != "large" else 1):
            for e in engines:
                runs[e].append(spawn(case, e, args.quick, args.baseline))
                print(f"  {case:10s} {e:15s} {runs[e][-1]}", file=sys.stderr, flush=True)
        ok = [r for r in runs["spikearm"] if "error" not in r]
        if not ok:
            results.append({"name": case, "error": runs["spikearm"][0]["error"]})
            continue
        row = {"name": case, "neurons": ok[0]["neurons"], "synapses": ok[0]["synapses"],
               "simulated_s": ok[0]["simulated_s"], "spikearm_s": median(ok, "wall_s"),
               "spikearm_cpu_s": median(ok, "cpu_s"),
               "spikearm_spikes": ok[0]["spikes"], "brian2_cpp_s": None, "brian2_cpp_compile_s": None,
               "brian2_cpp_all_s": None, "brian2_cython_s": None, "ratio_vs_brian2_cpp": None,
               "ratio_vs_brian2_cpp_all": None, "ratio_vs_brian2_cython": None, "brian2_threads": THREADS,
               "peak_rss_mb": max(r["peak_rss_mb"] for r in ok), "notes": []}
        if case == "montecarlo":
            row["instance_s_per_wall_s"] = median(ok, "instance_s_per_wall_s")
        if case == "loop_yield":
            row["instances_per_wall_s"] = median(ok, "instances_per_wall_s")
        base = [r for r in runs.get("baseline", []) if "error" not in r]
        if base:
            row["baseline_s"] = median(base, "wall_s")
            row["baseline_spikes"] = base[0]["spikes"]
            row["baseline_peak_rss_mb"] = max(r["peak_rss_mb"] for r in base)
            row["speedup_vs_baseline"] = row["baseline_s"] / row["spikearm_s"]
        for e, key in (("cpp_standalone", "brian2_cpp"), ("cpp_all", "brian2_cpp_all"), ("cython", "brian2_cython")):
            good = [r for r in runs.get(e, []) if "error" not in r]
            if not good:
                if e in runs:
                    row["notes"].append(f"{e}: {runs[e][0].get('error')}")
                continue
            spikes = good[0]["spikes"]
            row[f"{key}_s"] = median(good, "wall_s")
            if e == "cpp_standalone":
                row["brian2_cpp_compile_s"] = median(good, "compile_s")
            mine = median(ok, "cpu_s") if e == "cpp_standalone" else row["spikearm_s"]  # CPU vs CPU, wall vs wall
            if abs(spikes - row["spikearm_spikes"]) <= SPIKE_TOLERANCE * max(row["spikearm_spikes"], 1) and mine:
                row[f"ratio_vs_{key}"] = row[f"{key}_s"] / mine
            else:
                row["notes"].append(f"{e}: {spikes} spikes vs spikearm {row['spikearm_spikes']} "
                                    "(> 5 % apart): no ratio")
        results.append(row)
    machine = {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
               "date": time.strftime("%Y-%m-%d")}
    print_table(results, machine)
    if args.json:
        sys.path.insert(0, os.path.join(HERE, "..", "src"))
        from spikearm.io import write_json
        write_json(args.json, {"machine": machine, "cases": results})


def print_table(results, machine):
    fmt = lambda v, spec=".3g": "-" if v is None else format(v, spec)  # noqa: E731
    print(f"machine: {machine['platform']}, {machine['cpus']} CPUs, Python {machine['python']}, {machine['date']}")
    print(f"the run alone; spikearm on one thread; vs cpp: Brian2 cpp_standalone without OpenMP, both by CPU time; "
          f"vs {THREADS}t: with OpenMP on {THREADS} threads, both by the wall clock; cython by the wall clock")
    print(f"{'case':11s} {'neurons':>8s} {'synapses':>9s} {'sim s':>6s} {'spikearm s':>10s} {'x real':>7s} "
          f"{'b2 cpp s':>9s} {f'cpp {THREADS}t s':>9s} {'(compile)':>9s} {'b2 cython s':>11s} {'vs cpp':>7s} "
          f"{f'vs {THREADS}t':>7s} {'vs cython':>9s} {'RSS MB':>7s}")
    for r in results:
        if "error" in r:
            print(f"{r['name']:11s} error: {r['error']}")
            continue
        real = r["simulated_s"] / r["spikearm_s"] if r["simulated_s"] else None  # a yield simulates many runs
        print(f"{r['name']:11s} {r['neurons']:8d} {r['synapses']:9d} {r['simulated_s']:6.2f} "
              f"{fmt(r['spikearm_s']):>10s} {fmt(real):>7s} {fmt(r['brian2_cpp_s']):>9s} "
              f"{fmt(r.get('brian2_cpp_all_s')):>9s} {fmt(r['brian2_cpp_compile_s']):>9s} "
              f"{fmt(r['brian2_cython_s']):>11s} "
              f"{fmt(r['ratio_vs_brian2_cpp']):>7s} {fmt(r.get('ratio_vs_brian2_cpp_all')):>7s} "
              f"{fmt(r['ratio_vs_brian2_cython']):>9s} {r['peak_rss_mb']:7.0f}")
        if r.get("instance_s_per_wall_s"):
            print(f"{'':11s} Monte Carlo: {r['instance_s_per_wall_s']:.0f} instance-seconds per wall second")
        if r.get("instances_per_wall_s"):
            print(f"{'':11s} yield: {r['instances_per_wall_s']:.1f} closed-loop chip instances per wall second "
                  f"({r['spikearm_spikes']} completed)")
        if r.get("baseline_s"):
            print(f"{'':11s} baseline: {r['baseline_s']:.3g} s, {r['baseline_spikes']} spikes, "
                  f"{r['baseline_peak_rss_mb']:.0f} MB: {r['speedup_vs_baseline']:.3g}x faster now")
        for note in r["notes"]:
            print(f"{'':11s} note: {note}")


if __name__ == "__main__":
    main()
