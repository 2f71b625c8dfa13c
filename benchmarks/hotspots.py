"""Where a benchmark case spends its compiled time, by compiled function (see benchmarks/README.md).

    python benchmarks/hotspots.py CASE [--frequency HZ] [--blocks N]   # CASE as in run.py: paper, loop1, ...

Runs the case of `run.py` under Linux `perf record` in a child that compiles spikearm afresh (an
empty Numba cache: functions loaded from the cache keep no symbols) and then writes perf's map
of its compiled functions (/tmp/perf-PID.map), so `perf report` names them. Prints each compiled
function's share of the samples taken in compiled code (spikearm's functions and the math
library they call); the compile itself, in LLVM and Python, is left out.

`--blocks N` also prints the N hottest basic blocks of the hottest spikearm function, with the
samples of each instruction: the step and the closed loop inline everything into one function
each, so this is where their time shows. The child saves each spikearm function's machine code;
`objdump` (Debian: binutils) disassembles it.
"""

import argparse
import bisect
import collections
import ctypes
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


def write_perf_map(code_dir):
    """perf's map of every function compiled in this process: start, size (up to the next one), name.
    Reads Numba's compiled libraries (`_final_module`, not public API: a library loaded from the
    cache has none, hence the fresh cache). Each spikearm function's machine code goes to
    `code_dir`/START.bin (hex start), read no further than its mapping in /proc/self/maps."""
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
            size = min(b - a, 1 << 20, mapped_end(a) - a)
            fh.write(f"{a:x} {size:x} {starts[a]}\n")
            if numba_name(starts[a]).startswith("spikearm."):
                with open(os.path.join(code_dir, f"{a:x}.bin"), "wb") as out:
                    out.write(ctypes.string_at(a, size))


def mapped_end(address: int) -> int:
    """The end of the memory mapping of this process that holds `address`."""
    with open("/proc/self/maps") as fh:
        for line in fh:
            lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
            if lo <= address < hi:
                return hi
    raise ValueError(f"address {address:#x} is not mapped")


def child(case, code_dir):
    sys.path.insert(0, HERE)
    import run

    print(run.child_spikearm(case, quick=True), file=sys.stderr)
    write_perf_map(code_dir)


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


def hottest_blocks(ips, code_dir, n_blocks):
    """The `n_blocks` hottest basic blocks (runs of instructions up to a jump, call or return) of
    the spikearm function with the most samples among `ips` (sampled instruction addresses), as
    (samples, [(samples, instruction text)]), and that function's samples in all."""
    sizes = {int(os.path.basename(f)[:-4], 16): os.path.getsize(f) for f in glob.glob(os.path.join(code_dir, "*.bin"))}
    functions = sorted(sizes)
    per_function, hits = collections.Counter(), collections.Counter()
    for ip in ips:
        k = bisect.bisect_right(functions, ip) - 1
        if k >= 0 and ip - functions[k] < sizes[functions[k]]:
            per_function[functions[k]] += 1
            hits[ip] += 1
    if not per_function:
        return [], 0
    start, total = per_function.most_common(1)[0]
    listing = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64", f"--adjust-vma={start:#x}",
                              os.path.join(code_dir, f"{start:x}.bin")], capture_output=True, text=True,
                             check=True).stdout
    blocks, block = [], []
    for line in listing.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\t(?:[0-9a-f]{2} )+\s*\t(.*)", line)
        if m is None:
            continue
        text = m.group(2)
        block.append((hits.get(int(m.group(1), 16), 0), text))
        if text.startswith(("j", "call", "ret")):
            blocks.append(block)
            block = []
    blocks.append(block)
    ranked = sorted(blocks, key=lambda b: -sum(v for v, _ in b))[:n_blocks]
    return [(sum(v for v, _ in b), b) for b in ranked], total


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?")
    ap.add_argument("--frequency", type=int, default=10000, help="samples per second (perf record -F)")
    ap.add_argument("--blocks", type=int, default=0, metavar="N",
                    help="also the N hottest basic blocks of the hottest spikearm function, by instruction")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--code-dir", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args.child, args.code_dir)
    sys.path.insert(0, HERE)
    import run

    if args.case not in run.CASES:
        ap.error(f"name a case: {', '.join(run.CASES)}")
    if shutil.which("perf") is None:
        ap.error("Linux perf is not installed (Debian: apt install linux-perf)")
    if args.blocks and shutil.which("objdump") is None:
        ap.error("--blocks needs objdump (Debian: apt install binutils)")
    if args.blocks < 0:
        ap.error(f"--blocks {args.blocks} must be ≥ 0 (the number of basic blocks to print)")
    maps_before = set(glob.glob("/tmp/perf-*.map"))
    with tempfile.TemporaryDirectory() as work:
        data = os.path.join(work, "perf.data")
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(work, "numba"))
        code_dir = os.path.join(work, "code")
        os.mkdir(code_dir)
        subprocess.run(["perf", "record", "-q", "-F", str(args.frequency), "-o", data, "--", sys.executable,
                        os.path.abspath(__file__), "--child", args.case, "--code-dir", code_dir], env=env, check=True)
        report = subprocess.run(["perf", "report", "-i", data, "--stdio", "-n", "--no-children", "--sort", "symbol"],
                                capture_output=True, text=True, check=True).stdout
        if args.blocks:
            script = subprocess.run(["perf", "script", "-i", data, "-F", "ip"], capture_output=True, text=True,
                                    check=True).stdout
            blocks, in_function = hottest_blocks([int(x, 16) for x in script.split()], code_dir, args.blocks)
    for path in set(glob.glob("/tmp/perf-*.map")) - maps_before:  # the child's map, read by the report
        os.remove(path)
    found = samples(report)
    total = sum(found.values())
    if not total:
        sys.exit("perf saw no compiled code: is /proc/sys/kernel/perf_event_paranoid above 2?")
    print(f"{args.case}: {total} samples in compiled code, by function")
    for name, n in found.most_common():
        print(f"  {100 * n / total:5.1f} %  {name}")
    if args.blocks and blocks:
        print(f"\nthe hottest function's {args.blocks} hottest basic blocks ({in_function} samples in it):")
        for n, block in blocks:
            print(f"  {100 * n / in_function:5.1f} %  ({len(block)} instructions)")
            for v, text in block:
                print(f"      {v:6d}  {text}")


if __name__ == "__main__":
    main()
