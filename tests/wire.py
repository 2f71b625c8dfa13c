"""Real things on loopback for the wire tests: free ports and a Mosquitto broker."""

import shutil
import socket
import subprocess
import threading
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest


def free_port(kind=socket.SOCK_STREAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_free(port):
    """Whether a server could listen on 127.0.0.1:`port` (as Mosquitto does: connections of a
    closed one in TIME-WAIT do not hold it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class Broker:
    """A real Mosquitto on 127.0.0.1 (apt-get install mosquitto), restartable on the same port."""

    def __init__(self, tmp_path, port=None):
        exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
        if not shutil.which(exe):
            pytest.fail("mosquitto is not installed: apt-get install mosquitto")
        self.exe, self.port = exe, port or free_port()
        self.conf = tmp_path / "mosquitto.conf"
        self.conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
        self.proc = None

    def start(self):
        self.proc = subprocess.Popen([self.exe, "-c", str(self.conf)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), 0.2).close()
                return self
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self):
        self.proc.terminate()
        self.proc.wait(5)

    @property
    def address(self):
        return ("127.0.0.1", self.port)


def wait_for(condition, timeout_s=20.0, what="the condition"):
    """Poll `condition` until true; the timeout only bounds a failure."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {timeout_s:g} s")
        time.sleep(0.01)


@dataclass
class LoadReport:
    """What `run_load` saw: counts, latencies (s), and (monotonic s, the twin's physics ticks) at
    each owner move's `moved`."""

    commands: int
    owner_moves: int
    moved_lost: int
    owner_refused: int
    watcher_answers: Counter
    non_owner_moves: int
    move_latency_s: list
    refusal_latency_s: list
    ticks: list
    position_error_deg: float
    """The largest gap between where a `moved` said J1 was and the owner's point."""
    wall_s: float

    @staticmethod
    def percentiles_ms(latencies_s) -> dict:
        p = np.percentile(np.array(latencies_s) * 1e3, [50, 95, 99])
        return {"p50": round(float(p[0]), 1), "p95": round(float(p[1]), 1), "p99": round(float(p[2]), 1)}

    def physics_rate_hz(self) -> float:
        """Physics ticks per wall-clock second over the owner's moves (the twin's pace: 1 / TICK_S)."""
        (t0, n0), (t1, n1) = self.ticks[0], self.ticks[-1]
        return (n1 - n0) / (t1 - t0)


WATCHER_CYCLE = ("connect", "move", "apply", "cancel")
"""What each watcher asks, round and round; the twin refuses each, with an error reply (not a
disconnect: Servitization homes the arm on anyone's ARM_DISCONNECT, tests/test_scorbot.py)."""


def run_load(broker_address, clients=20, commands=10_000, min_moves=10, step_deg=2.0, timeout_s=30.0) -> LoadReport:
    """A twin with error replies under load: `clients - 1` watchers sharing `commands` requests the
    twin refuses (each waits for its error reply), while one owner moves J1 back and forth by
    `step_deg` (each move waits for its `moved`) until they are done, `min_moves` at least."""
    from spikearm.robot.joints import ENCODER_CENTRE, JOINTS
    from spikearm.scorbot import protocol as P
    from spikearm.scorbot.client import ArmClient, NoAnswer, Refused
    from spikearm.scorbot.twin import Twin

    twin = Twin(broker_address, name="EDScorbotSim", udp_ref_port=free_port(socket.SOCK_DGRAM),
                udp_feedback_port=free_port(socket.SOCK_DGRAM), home_s=0.2, extras=("error-replies",))
    twin.start().wait_ready()
    owner = ArmClient(broker_address, "EDScorbotSim", "owner", timeout_s=timeout_s).open()
    watchers = [ArmClient(broker_address, "EDScorbotSim", f"watcher-{k}", timeout_s=timeout_s,
                          dialect="servitization").open() for k in range(1, clients)]
    owner.metainfo()
    owner.connect(wait_home_s=timeout_s)
    per_watcher = commands // max(1, len(watchers))
    answers, refusal_latency_s = Counter(), []
    lock = threading.Lock()

    def watch(c):
        for k in range(per_watcher):
            what, t0 = WATCHER_CYCLE[k % len(WATCHER_CYCLE)], time.monotonic()
            try:
                if what in ("move", "apply"):
                    c.move([10.0, 0, 0, 0, 0, 0]) if what == "move" else c.apply([[10.0, 0, 0, 0, 0, 0]])
                    got = "error" if c.next_moved()["error"] else "moved"
                else:
                    getattr(c, what)()
                    got = "answered"
            except Refused:
                got = "error"
            except NoAnswer:
                got = "no answer"
            with lock:
                answers[got] += 1
                refusal_latency_s.append(time.monotonic() - t0)

    threads = [threading.Thread(target=watch, args=(c,), daemon=True) for c in watchers]
    t0 = time.monotonic()
    for th in threads:
        th.start()
    j1, dia = JOINTS["J1"], P.dialect("servitization")
    move_latency_s, ticks, lost, refused, error_deg, k = [], [], 0, 0, 0.0, 0
    while k < min_moves or any(th.is_alive() for th in threads):
        sent, value, k = time.monotonic(), step_deg * (k % 2), k + 1
        owner.move([value, 0, 0, 0, 0, 0])
        try:
            report = owner.next_moved()
        except NoAnswer:
            lost += 1
            continue
        move_latency_s.append(report["t"] - sent)
        ticks.append((report["t"], twin.ticks))
        if report["error"]:
            refused += 1
            continue
        expected = P.reported_deg(ENCODER_CENTRE + P.to_ref(value, j1, dia) * j1.counts_per_dsr, j1)
        error_deg = max(error_deg, abs(report["coordinates"][0] - expected))
    for th in threads:
        th.join()
    wall_s = time.monotonic() - t0
    non_owner = sum(cid != "owner" for cid, _ in twin.executed)
    for c in (owner, *watchers):
        c.close()
    twin.stop()
    return LoadReport(k + per_watcher * len(watchers), k, lost, refused, answers, non_owner,
                      move_latency_s, refusal_latency_s, ticks, error_deg, wall_s)
