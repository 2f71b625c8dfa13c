"""spikearm against robot software it did not write: edscorbot-c-cpp's simulated_server (robot
`EDScorbotSim`), built from its public source with its broker address set to 127.0.0.1, and the
lab's UDP bridge, `udp_sendRef.py` (RTC-research-group/ED-Scorbot, Accuracy-Precision_Tests/utils).

Point SPIKEARM_EDSCORBOT_SIM at the binary (or put `simulated_server` on PATH), and
SPIKEARM_UDP_BRIDGE at udp_sendRef.py with SPIKEARM_UDP_BRIDGE_PYTHON at a Python that has the
robot's paho-mqtt 1.x (the script's `mqtt.Client("subscriber_client")` is refused by paho 2). Both
reach their broker on port 1883 (compiled in; the script's `client.connect` takes the default), so
each test runs its own Mosquitto on 127.0.0.1:1883 and is skipped when that port is taken. The
bridge runs as written, with the settings of its CONFIG block pointed at this host and its
`./sendRef` (the FPGA's SPID driver) a stand-in that logs what it is given. docs/scorbot.md says
how to run them."""

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time

import paho.mqtt.client as mqtt
import pytest

from spikearm import loop
from spikearm.chip.interface import Target
from spikearm.robot import joints as J
from spikearm.robot.joints import JOINTS
from spikearm.scorbot import protocol as P
from spikearm.scorbot import remote
from spikearm.scorbot.client import ArmClient, NoAnswer, UdpLink
from spikearm.scorbot.transports import UDP_MIN_INTERVAL_S, RobotLink, UdpTransport

from wire import Broker, free_port, port_free, wait_for

SIM = os.environ.get("SPIKEARM_EDSCORBOT_SIM") or shutil.which("simulated_server")
BRIDGE = os.environ.get("SPIKEARM_UDP_BRIDGE")
BRIDGE_PYTHON = os.environ.get("SPIKEARM_UDP_BRIDGE_PYTHON", sys.executable)
COUNTERS_TOPIC = "EDScorbot/trajectory"
"""Where the robot publishes its encoder counters, a bare list (the bridge forwards the first four)."""
PORT = 1883
ROBOT = "EDScorbotSim"


class Spy:
    """Everything on the robot's topics, in arrival order."""

    def __init__(self):
        self.messages, self.metainfo = [], threading.Event()
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
        self.c.on_message = self._on_message
        self.c.connect("127.0.0.1", PORT)
        self.c.subscribe([("metainfo", 1), (f"{ROBOT}/#", 1)])
        self.c.loop_start()

    def _on_message(self, client, userdata, m):
        msg = json.loads(m.payload)
        self.messages.append((m.topic, msg))
        if m.topic == "metainfo" and msg.get("signal") == 2:
            self.metainfo.set()

    def close(self):
        self.c.disconnect()
        self.c.loop_stop()


@pytest.fixture(scope="module")
def broker(tmp_path_factory):
    """A Mosquitto on 127.0.0.1:1883, the port both programs reach their broker on."""
    if not port_free(PORT):
        pytest.skip(f"127.0.0.1:{PORT} is taken; simulated_server's and the bridge's broker port is 1883")
    b = Broker(tmp_path_factory.mktemp("broker"), PORT).start()
    yield b
    b.stop()


@pytest.fixture(scope="module")
def controller(request):
    if not SIM:
        pytest.skip("edscorbot-c-cpp simulated_server not found: "
                    "set SPIKEARM_EDSCORBOT_SIM (docs/scorbot.md)")
    request.getfixturevalue("broker")
    spy = Spy()
    sim = subprocess.Popen(["nice", "-n", "19", SIM], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert spy.metainfo.wait(30), "simulated_server did not publish its metainfo (is it built for 127.0.0.1?)"
        yield spy
    finally:
        sim.kill()  # its main loop may not see SIGTERM's flag
        sim.wait(10)
        spy.close()


def test_arm_client_connects_reads_metainfo_moves_in_degrees_and_disconnects(controller):
    with ArmClient(("127.0.0.1", PORT), ROBOT) as c, ArmClient(("127.0.0.1", PORT), ROBOT, timeout_s=1.0) as other:
        info = c.metainfo()
        assert c.dialect.name == "c-cpp"
        limits = P.limits_dsr(info, c.dialect, list(JOINTS.values()))
        assert [tuple(round(v) for v in lim) for lim in limits[:4]] == [
            (-450, 500), (-950, 800), (-350, 350), (-1500, 1600)]
        assert c.status()["signal"] == P.Signal.ARM_STATUS
        assert c.connect(wait_home_s=30)["client"] == {"id": c.id}
        with pytest.raises(NoAnswer, match="did not answer ARM_CONNECT within 1 s: is another client connected"):
            other.connect()
        c.move([10.0, -5.0, 0, 0, 0, 0], wait_s=0.5)
        moved = c.next_moved(30)
        assert moved["coordinates"] == [10.0, -5.0, 0, 0, 0, 0, 500.0] and not moved["error"]  # echoed, wait in ms
        assert c.disconnect()["signal"] == P.Signal.ARM_DISCONNECTED


@pytest.mark.parametrize("chip", ["model", "virtual"])
def test_spiking_loop_over_mqtt_completes_one_move_at_a_time(controller, chip):
    """The chip model, or the virtual board in the loop, driving the c-cpp controller."""
    task = loop.JointTask(JOINTS["J1"], (0, 1, 2, 3), range_deg=(-20.0, 20.0))
    first = len(controller.messages)
    m = remote.closed_loop([task], "snn", RobotLink("mqtt", "127.0.0.1", PORT, ROBOT), seed=0, mismatch_cv=0.0,
                           chip=Target.parse(chip)).metrics[0]
    assert m.completed and m.reached == [0, 1, 2, 3]
    wire = [(t, msg) for t, msg in controller.messages[first:]
            if (t.endswith("/commands") and msg.get("signal") == 7) or t.endswith("/moved")]
    # each move answered before the next went out, and echoed intact (overlapping moves garble the echo)
    assert len(wire) >= 8 and [t.rsplit("/", 1)[1] for t, _ in wire] == ["commands", "moved"] * (len(wire) // 2)
    for (_, move), (_, moved) in zip(wire[::2], wire[1::2]):
        assert moved["content"] == move["point"]
    j1 = [P.to_ref(move["point"]["coordinates"][0], JOINTS["J1"], P.DIALECTS["c-cpp"]) for _, move in wire[::2]]
    assert j1[-1] == round(15.0 * JOINTS["J1"].dsr_per_deg)  # ends on the last point's cell centre


# ----- the lab's UDP bridge, udp_sendRef.py
STAND_IN_SENDREF = """#!/bin/sh
echo "$1 $2" >> sendref.log
sleep 0.017
"""
"""`./sendRef JOINT REF` as the bridge calls it, four at once per packet: logged, ≈ 68 ms per packet in all."""


def configured(source: str, settings: dict) -> str:
    """udp_sendRef.py with the assignments of its CONFIG block set to `settings` (each there once)."""
    for name, value in settings.items():
        source, n = re.subn(rf"^{name} = .*$", f"{name} = {value!r}", source, count=1, flags=re.M)
        assert n == 1, f"udp_sendRef.py has no single '{name} = ...' line: not the bridge these tests know"
    return source


class Counters(threading.Thread):
    """The robot's side of MQTT: encoder counters (six, a bare list) on COUNTERS_TOPIC every 10 ms."""

    def __init__(self, counts):
        super().__init__(daemon=True)
        self.counts, self.stop = counts, threading.Event()
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
        self.c.connect("127.0.0.1", PORT)
        self.c.loop_start()

    def run(self):
        while not self.stop.wait(0.01):
            self.c.publish(COUNTERS_TOPIC, json.dumps(self.counts))

    def close(self):
        self.stop.set()
        self.join(5)
        self.c.disconnect()
        self.c.loop_stop()


@pytest.fixture
def bridge(request, tmp_path):
    """(reference port, feedback port, work directory) of udp_sendRef.py running on the broker."""
    if not BRIDGE:
        pytest.skip("udp_sendRef.py not given: set SPIKEARM_UDP_BRIDGE (docs/scorbot.md)")
    probe = subprocess.run([BRIDGE_PYTHON, "-c", "import paho.mqtt.client as m; m.Client('probe')"],
                           capture_output=True, text=True)
    if probe.returncode:
        pytest.skip(f"{BRIDGE_PYTHON} cannot run the bridge (it needs paho-mqtt < 2): set SPIKEARM_UDP_BRIDGE_PYTHON")
    request.getfixturevalue("broker")
    ref_port, fb_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    with open(BRIDGE) as fh:
        source = configured(fh.read(), {"TCP_DEST_IP": "127.0.0.1", "broker_address": "127.0.0.1",
                                        "RECEIVE_PORT": ref_port, "SEND_PORT": fb_port, "dir_path": str(tmp_path)})
    (tmp_path / "udp_sendRef.py").write_text(source)
    (tmp_path / "sendRef").write_text(STAND_IN_SENDREF)
    (tmp_path / "sendRef").chmod(0o755)
    proc = subprocess.Popen([BRIDGE_PYTHON, "-u", "udp_sendRef.py"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        yield ref_port, fb_port, tmp_path
    finally:
        proc.kill()
        proc.wait(10)


def receiving(link) -> bool:
    try:
        link.latest(0.2)
        return True
    except NoAnswer:
        return False


def bound(udp_port) -> bool:
    """Whether a program holds UDP `udp_port` (the bridge binds its reference port in a thread of its own)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", udp_port))
        except OSError:
            return True
    return False


def forwarding(ref_port, fb_port) -> bool:
    link = UdpLink("127.0.0.1", ref_port, fb_port)
    try:
        return receiving(link)
    finally:
        link.close()


def test_the_bridge_forwards_the_robots_counters_as_udp_link_reads_them(bridge):
    ref_port, fb_port, _ = bridge
    robot = Counters([32768.0, 33000.0, 32500.0, 32768.0, 111.0, 222.0])
    robot.start()
    link = UdpLink("127.0.0.1", ref_port, fb_port)
    try:
        wait_for(lambda: receiving(link), 30, "the bridge forwarding counters")
        assert link.latest(2.0) == [32768.0, 33000.0, 32500.0, 32768.0] and link.ignored == 0
    finally:
        link.close()
        robot.close()


def test_the_bridge_applies_each_reference_after_the_one_that_primes_it(bridge):
    ref_port, fb_port, work = bridge
    joints = [JOINTS[n] for n in P.DRIVEN_JOINTS]
    at_dsr = [100, -200, 50, 300]  # where the robot is: the priming packet holds these
    robot = Counters([J.ENCODER_CENTRE + d * jt.counts_per_dsr for d, jt in zip(at_dsr, joints)] + [0.0, 0.0])
    robot.start()
    task = loop.JointTask(JOINTS["J1"], (0, 1), range_deg=(-20.0, 20.0))
    udp = None
    try:
        wait_for(lambda: forwarding(ref_port, fb_port), 30, "the bridge forwarding counters")
        wait_for(lambda: bound(ref_port), 30, "the bridge listening for references")  # else the priming packet is lost
        udp = UdpTransport(task, "127.0.0.1", ref_port, fb_port)
        assert udp.sent == at_dsr
        commanded = [150, 151, -40]
        for ref in commanded:
            time.sleep(UDP_MIN_INTERVAL_S)
            udp.command(ref)
            assert udp.sent[0] == ref
        log = work / "sendref.log"
        wait_for(lambda: log.exists() and len(log.read_text().split("\n")) > 4 * len(commanded), 30,
                 "the bridge applying three packets")
        applied = [tuple(map(int, line.split())) for line in log.read_text().splitlines()]
        by_joint = {j: [ref for jj, ref in applied if jj == j] for j in (1, 2, 3, 4)}
        assert by_joint[1] == commanded  # the priming packet (J1 at 100) is the one the bridge drops
        assert all(by_joint[j] == [at_dsr[j - 1]] * len(commanded) for j in (2, 3, 4))
    finally:
        if udp:
            udp.close()
        robot.close()
