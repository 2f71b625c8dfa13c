"""spikearm against a controller it did not write: edscorbot-c-cpp's simulated_server (robot
`EDScorbotSim`), built from its public source with its broker address set to 127.0.0.1.

Point SPIKEARM_EDSCORBOT_SIM at the binary (or put `simulated_server` on PATH); its broker port is
compiled in (1883), so the test runs its own Mosquitto on 127.0.0.1:1883 and is skipped when that
port is taken. README ("A real ED-Scorbot") says how to run it."""

import json
import os
import shutil
import subprocess
import threading

import paho.mqtt.client as mqtt
import pytest
from wire import Broker, port_free

from spikearm import loop
from spikearm.robot.joints import JOINTS
from spikearm.scorbot import protocol as P
from spikearm.scorbot import remote
from spikearm.scorbot.client import ArmClient, NoAnswer

SIM = os.environ.get("SPIKEARM_EDSCORBOT_SIM") or shutil.which("simulated_server")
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
def controller(tmp_path_factory):
    if not SIM:
        pytest.skip("edscorbot-c-cpp simulated_server not found: set SPIKEARM_EDSCORBOT_SIM (README, A real ED-Scorbot)")
    if not port_free(PORT):
        pytest.skip(f"127.0.0.1:{PORT} is taken; simulated_server's broker port is compiled in")
    broker = Broker(tmp_path_factory.mktemp("broker"), PORT).start()
    spy = Spy()
    sim = subprocess.Popen(["nice", "-n", "19", SIM], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert spy.metainfo.wait(30), "simulated_server did not publish its metainfo (is it built for 127.0.0.1?)"
        yield spy
    finally:
        sim.kill()  # its main loop may not see SIGTERM's flag
        sim.wait(10)
        spy.close()
        broker.stop()


def test_arm_client_connects_reads_metainfo_moves_in_degrees_and_disconnects(controller):
    with ArmClient(("127.0.0.1", PORT), ROBOT) as c, ArmClient(("127.0.0.1", PORT), ROBOT, timeout_s=1.0) as other:
        info = c.metainfo()
        assert c.dialect.name == "c-cpp"
        limits = P.limits_dsr(info, c.dialect, list(JOINTS.values()))
        assert [tuple(round(v) for v in lim) for lim in limits[:4]] == [(-450, 500), (-950, 800), (-350, 350), (-1500, 1600)]
        assert c.status()["signal"] == P.Signal.ARM_STATUS
        assert c.connect(wait_home_s=30)["client"] == {"id": c.id}
        with pytest.raises(NoAnswer, match="did not answer ARM_CONNECT within 1 s: is another client connected"):
            other.connect()
        c.move([10.0, -5.0, 0, 0, 0, 0], wait_s=0.5)
        moved = c.next_moved(30)
        assert moved["coordinates"] == [10.0, -5.0, 0, 0, 0, 0, 500.0] and not moved["error"]  # echoed, wait in ms
        assert c.disconnect()["signal"] == P.Signal.ARM_DISCONNECTED


def test_spiking_loop_over_mqtt_completes_one_move_at_a_time(controller):
    task = loop.JointTask(JOINTS["J1"], (0, 1, 2, 3), range_deg=(-20.0, 20.0))
    first = len(controller.messages)
    m = remote.run_mqtt(task, "127.0.0.1", PORT, ROBOT, seed=0, mismatch_cv=0.0).metrics[0]
    assert m.completed and m.reached == [0, 1, 2, 3]
    wire = [(t, msg) for t, msg in controller.messages[first:]
            if (t.endswith("/commands") and msg.get("signal") == 7) or t.endswith("/moved")]
    # each move answered before the next went out, and echoed intact (overlapping moves garble the echo)
    assert len(wire) >= 8 and [t.rsplit("/", 1)[1] for t, _ in wire] == ["commands", "moved"] * (len(wire) // 2)
    for (_, move), (_, moved) in zip(wire[::2], wire[1::2]):
        assert moved["content"] == move["point"]
    j1 = [P.to_ref(move["point"]["coordinates"][0], JOINTS["J1"], P.DIALECTS["c-cpp"]) for _, move in wire[::2]]
    assert j1[-1] == round(15.0 * JOINTS["J1"].dsr_per_deg)  # ends on the last point's cell centre
