"""The twin under load: one owner moving, nineteen watchers being refused, a real broker. The
full 10 000 commands and the latency figures are `benchmarks/wire_load.py`'s; this is its small run."""

import numpy as np

from spikearm.robot.joints import JOINTS
from spikearm.scorbot.twin import ARRIVED_DSR

import test_scorbot
from wire import run_load

broker = test_scorbot.broker  # the fixture


def test_twenty_clients_lose_no_moved_move_nothing_for_a_watcher_and_the_physics_keeps_going(broker):
    r = run_load(broker.address, clients=20, commands=950, min_moves=10)
    assert r.commands - r.owner_moves == 950 and r.owner_moves >= 10
    assert r.moved_lost == 0 and r.owner_refused == 0 and len(r.move_latency_s) == r.owner_moves
    assert r.watcher_answers == {"error": r.commands - r.owner_moves}  # each refused, with its error reply
    assert r.non_owner_moves == 0
    assert np.all(np.diff([n for _, n in r.ticks]) > 0)  # every move needed the physics, and it ran
    j1 = JOINTS["J1"]
    assert r.position_error_deg < 1.5 * ARRIVED_DSR * j1.counts_per_dsr / j1.controller_counts_per_deg
    print(f"\nload: {r.commands} commands in {r.wall_s:.1f} s; owner move→moved "
          f"{r.percentiles_ms(r.move_latency_s)} ms; refusals {r.percentiles_ms(r.refusal_latency_s)} ms")
