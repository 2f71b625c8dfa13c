"""The twin under load on a real Mosquitto on 127.0.0.1: 20 clients, one owner moving J1 back and
forth, the others asking what the twin refuses (it answers each with an error), 10 000 refused
commands while the owner moves. Prints the latency percentiles and what was lost.

    python benchmarks/wire_load.py [--clients 20] [--commands 10000] [--json PATH]

Everything runs in this one process (twin, clients, their MQTT threads), as in the test suite's
small version (tests/test_wire_load.py)."""

import argparse
import json
import os
import pathlib
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from spikearm.scorbot.twin import TICK_S  # noqa: E402

from wire import Broker, run_load  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=20)
    ap.add_argument("--commands", type=int, default=10_000, help="refused requests the watchers send in all")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    if args.clients < 2 or args.commands < 1:
        raise SystemExit("--clients must be ≥ 2 (an owner and a watcher), --commands ≥ 1")
    with tempfile.TemporaryDirectory() as tmp:
        broker = Broker(pathlib.Path(tmp)).start()
        try:
            r = run_load(broker.address, args.clients, args.commands)
        finally:
            broker.stop()
    figures = {"clients": args.clients, "commands": r.commands, "wall_s": round(r.wall_s, 1),
               "commands_per_s": round(r.commands / r.wall_s, 1), "owner_moves": r.owner_moves,
               "moved_lost": r.moved_lost, "owner_refused": r.owner_refused, "non_owner_moves": r.non_owner_moves,
               "watcher_answers": dict(r.watcher_answers), "position_error_deg": round(r.position_error_deg, 2),
               "move_to_moved_ms": r.percentiles_ms(r.move_latency_s),
               "refusal_ms": r.percentiles_ms(r.refusal_latency_s),
               "physics_ticks_per_s": round(r.physics_rate_hz(), 1),
               "physics_nominal_ticks_per_s": round(1 / TICK_S, 1)}
    width = max(map(len, figures))
    for key, value in figures.items():
        print(f"{key:<{width}}  {value}")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
