"""Where a benchmark case spends its compiled time, by compiled function (see benchmarks/README.md).

    python benchmarks/hotspots.py CASE [--frequency HZ]     # CASE as in run.py: paper, loop1, ...

Runs the case of `run.py` under Linux `perf record` in a child that compiles spikearm afresh (an
empty Numba cache: functions loaded from the cache keep no symbols) and then writes perf's map
of its compiled functions (/tmp/perf-PID.map), so `perf report` names them. Prints each compiled
function's share of the samples taken in compiled code (spikearm's functions and the math
library they call); the compile itself, in LLVM and Python, is left out.
"""

import argparse
import collections
import gc
import glob
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
MATH = ("__ieee754_exp_fma", "__ieee754_log_fma", "__exp1", "exp", "log", "__ieee754_exp", "__ieee754_log")
"""The math library's entry points compiled code calls (np.exp, np.log)."""


def numba_name(symbol: str) -> str:
    """`spikearm.engine.kernel.catch_up` for Numba's mangled `_ZN8spikearm6engine6kernel8catch_upB3v38…`."""
    if not symbol.startswith("_ZN"):
        return symbol
    parts, rest = [], symbol[3:]
    while (m := re.match(r"(\d+)", rest)) is not None:
        n = int(m.group(1))
        parts.append(rest[len(m.group(1)):len(m.group(1)) + n])
        rest = rest[len(m.group(1)) + n:]
    return ".".join(parts) or symbol


def write_perf_map():
    """perf's map of every function compiled in this process: start, size (up to the next one), name.
    Reads Numba's compiled libraries (`_final_module`, not public API: a library loaded from the
    cache has none, hence the fresh cache)."""
    from numba.core.registry import CPUDispatcher

    starts = {}
    for obj in gc.get_objects():
        if isinstance(obj, CPUDispatcher):
            for cres in obj.overloads.values():
                lib = cres.library
                for fn in lib._final_module.functions:
                    if not fn.is_declaration and (address := lib.get_pointer_to_function(fn.name)):
                        starts[address] = fn.name
    ordered = sorted(starts)
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as fh:
        for a, b in zip(ordered, ordered[1:] + [ordered[-1] + 4096]):
            fh.write(f"{a:x} {min(b - a, 1 << 20):x} {starts[a]}\n")


def child(case):
    sys.path.insert(0, HERE)
    import run

    print(run.child_spikearm(case, quick=True), file=sys.stderr)
    write_perf_map()


def samples(report: str) -> collections.Counter:
    """Per compiled function (Python wrappers folded in), its samples in `perf report --stdio -n`."""
    out = collections.Counter()
    for line in report.splitlines():
        m = re.match(r"\s*[\d.]+%\s+(\d+)\s+\[\.\]\s+(\S+)", line)
        if m is None:
            continue
        name = numba_name(m.group(2))
        if name.startswith("cpython."):
            name = name[len("cpython."):]
        if name.startswith("spikearm.") or m.group(2) in MATH:
            out[name] += int(m.group(1))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?")
    ap.add_argument("--frequency", type=int, default=10000, help="samples per second (perf record -F)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args.child)
    sys.path.insert(0, HERE)
    import run

    if args.case not in run.CASES:
        ap.error(f"name a case: {', '.join(run.CASES)}")
    if shutil.which("perf") is None:
        ap.error("Linux perf is not installed (Debian: apt install linux-perf)")
    maps_before = set(glob.glob("/tmp/perf-*.map"))
    with tempfile.TemporaryDirectory() as work:
        data = os.path.join(work, "perf.data")
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(work, "numba"))
        subprocess.run(["perf", "record", "-q", "-F", str(args.frequency), "-o", data, "--", sys.executable,
                        os.path.abspath(__file__), "--child", args.case], env=env, check=True)
        report = subprocess.run(["perf", "report", "-i", data, "--stdio", "-n", "--no-children", "--sort", "symbol"],
                                capture_output=True, text=True, check=True).stdout
    for path in set(glob.glob("/tmp/perf-*.map")) - maps_before:  # the child's map, read by the report
        os.remove(path)
    found = samples(report)
    total = sum(found.values())
    if not total:
        sys.exit("perf saw no compiled code: is /proc/sys/kernel/perf_event_paranoid above 2?")
    print(f"{args.case}: {total} samples in compiled code, by function")
    for name, n in found.most_common():
        print(f"  {100 * n / total:5.1f} %  {name}")


if __name__ == "__main__":
    main()
