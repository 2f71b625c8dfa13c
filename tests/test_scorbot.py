"""The ED-Scorbot interfaces on the wire: a real Mosquitto broker and real UDP sockets on loopback."""

import json
import shutil
import socket
import struct
import subprocess
import time

import paho.mqtt.client as mqtt
import pytest

from spikearm.robot.joints import JOINTS
from spikearm.scorbot import protocol as P
from spikearm.scorbot.client import ArmClient, NoAnswer, UdpLink
from spikearm.scorbot.twin import Twin


def free_port(kind=socket.SOCK_STREAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Broker:
    """A real Mosquitto on 127.0.0.1 (installed by .ci/run), restartable on the same port."""

    def __init__(self, tmp_path):
        exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
        if not shutil.which(exe):
            pytest.fail("mosquitto is not installed: run .ci/run (it installs it) or apt-get install mosquitto")
        self.exe, self.port = exe, free_port()
        self.conf = tmp_path / "mosquitto.conf"
        self.conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
        self.proc = None

    def start(self):
        self.proc = subprocess.Popen([self.exe, "-c", str(self.conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 5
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


@pytest.fixture
def broker(tmp_path):
    b = Broker(tmp_path).start()
    yield b
    b.stop()


@pytest.fixture
def twin(broker):
    t = Twin(broker.address, name="EDScorbotSim", udp_ref_port=free_port(socket.SOCK_DGRAM),
             udp_feedback_port=free_port(socket.SOCK_DGRAM), home_s=0.3).start()
    yield t
    t.stop()


def client(broker, cid=None):
    return ArmClient(broker.address, "EDScorbotSim", cid, timeout_s=5.0).open()


def dsr(name, deg):
    return round(deg * JOINTS[name].dsr_per_deg)


POINTS = [[dsr("J1", a), dsr("J2", b), 0, 0, 0, 0, 0.0] for a, b in ((10, 0), (20, 5), (30, 10), (40, 15))]


def test_metainfo_lists_the_joints_with_their_limits(twin, broker):
    with client(broker) as c:
        info = c.metainfo()
    assert info["name"] == "EDScorbotSim"
    assert info["joints"][0] == {"minimum": -450, "maximum": 500}
    assert len(info["joints"]) == 6


def test_connect_home_trajectory_moved_and_a_second_client_rejected(twin, broker):
    with client(broker, "owner") as a, client(broker, "intruder") as b:
        a.connect(wait_home_s=10)
        with pytest.raises(PermissionError, match="owned by 'owner'"):
            b.connect()
        a.apply(POINTS)
        moved = [a.next_moved(15)["content"] for _ in POINTS]
        assert moved == POINTS  # every point once, in order
        assert abs(twin.positions_dsr()[0] - POINTS[-1][0]) <= 3
        assert [p for _, p in twin.executed] == POINTS


def test_cancel_stops_on_the_last_point_reached(twin, broker):
    with client(broker, "owner") as a:
        a.connect(wait_home_s=10)
        far = [[dsr("J1", 10 * k), 0, 0, 0, 0, 0, 0.0] for k in range(1, 7)]
        a.apply(far)
        first = a.next_moved(15)["content"]
        assert a.cancel()["error"] is False
        time.sleep(1.5)
        executed = [p for _, p in twin.executed]
        assert executed[0] == first and executed == far[:len(executed)] and len(executed) < len(far)
        assert abs(twin.positions_dsr()[0] - executed[-1][0]) <= 3  # holding the last point reached


@pytest.mark.parametrize("payload,reason", [
    (b"{not json", "not JSON"),
    (json.dumps({"signal": 99, "client": {"id": "x"}}).encode(), "unknown signal 99"),
    (json.dumps({"signal": 7, "client": {"id": "x"}, "point": {"coordinates": [0, 0]}}).encode(), "does not own"),
])
def test_malformed_and_unknown_messages_get_an_error_and_the_twin_keeps_serving(twin, broker, payload, reason):
    answers = []
    spy = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
    def on_message(c, u, m):
        try:
            answers.append(json.loads(m.payload))
        except ValueError:
            pass  # our own malformed message coming back

    spy.on_message = on_message
    spy.connect(*broker.address)
    spy.subscribe([(P.commands_topic("EDScorbotSim"), 1), (P.moved_topic("EDScorbotSim"), 1)])
    spy.loop_start()
    time.sleep(0.3)
    spy.publish(P.commands_topic("EDScorbotSim"), payload, qos=1)
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline and not any(a.get("error") and reason in a.get("reason", "") for a in answers):
        time.sleep(0.05)
    spy.loop_stop()
    assert any(a.get("error") and reason in a.get("reason", "") for a in answers), answers
    with client(broker) as c:
        assert c.status()["error"] is False


def test_bad_points_are_refused_whole(twin, broker):
    with client(broker, "owner") as a:
        a.connect(wait_home_s=10)
        a.apply([POINTS[0], [9999, 0, 0, 0, 0, 0, 0.0]])  # second point out of J1's DSR range
        refused = a.next_moved(5)
        assert refused["error"] and "outside its DSR range [-450, 500]" in refused["reason"]
        a.move([0, 0, 0])
        assert "6 joint values and a wait time" in a.next_moved(5)["reason"]
        time.sleep(0.5)
        assert twin.executed == []


def test_motion_before_home_search_is_refused(broker):
    with Twin(broker.address, name="EDScorbotSim", udp_ref_port=free_port(socket.SOCK_DGRAM),
              udp_feedback_port=free_port(socket.SOCK_DGRAM), home_s=3.0):
        with client(broker, "owner") as a:
            a.connect()
            a.move(POINTS[0])
            assert "searching home" in a.next_moved(5)["reason"]


def test_owner_vanishing_mid_trajectory_stops_the_arm_and_frees_it(twin, broker):
    a = client(broker, "owner")
    a.connect(wait_home_s=10)
    far = [[dsr("J1", 10 * k), 0, 0, 0, 0, 0, 0.0] for k in range(1, 7)]
    a.apply(far)
    a.next_moved(15)
    a.close(abrupt=True)  # no clean disconnect: the broker sends its will
    time.sleep(2.0)
    executed = [p for _, p in twin.executed]
    assert len(executed) < len(far) and executed == far[:len(executed)]
    with client(broker, "next") as b:
        assert b.connect()["error"] is False


def test_broker_restart_is_survived(twin, broker):
    broker.stop()
    time.sleep(0.5)
    broker.start()
    time.sleep(1.5)  # the twin reconnects and subscribes again
    with client(broker) as c:
        assert c.metainfo()["name"] == "EDScorbotSim"


def test_udp_link_streams_counters_and_refuses_out_of_limit_references(twin):
    link = UdpLink("127.0.0.1", twin.udp_ref_port, twin.udp_feedback_port,
                   limits=[(JOINTS[n].dsr_min, JOINTS[n].dsr_max) for n in ("J1", "J2", "J3", "J4")])
    try:
        with pytest.raises(ValueError, match="joint 1 reference 900 DSR is outside its limits"):
            link.send([900, 0, 0, 0])
        target = dsr("J1", 10)
        deadline = time.monotonic() + 6
        counts = None
        while time.monotonic() < deadline:
            link.send([target, 0, 0, 0])
            counts = link.receive(1.0)
            if counts and abs(counts[0] - (32768 + target * JOINTS["J1"].counts_per_dsr)) < 60:
                break
        assert counts and abs(counts[0] - (32768 + target * JOINTS["J1"].counts_per_dsr)) < 60
        # a raw out-of-limit or truncated packet is dropped by the twin, which keeps serving
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.sendto(struct.pack("<4f", 5000, 0, 0, 0), ("127.0.0.1", twin.udp_ref_port))
        raw.sendto(b"\x00\x01", ("127.0.0.1", twin.udp_ref_port))
        raw.close()
        time.sleep(0.3)
        assert twin.rejected_udp >= 2
        link.send([target, 0, 0, 0])
        assert link.receive(1.0) is not None
    finally:
        link.close()


def test_nothing_answering_is_a_clear_timeout(tmp_path):
    with pytest.raises(NoAnswer, match="no MQTT broker at 127.0.0.1"):
        ArmClient(("127.0.0.1", free_port()), "EDScorbot", timeout_s=0.5).open()
    link = UdpLink("127.0.0.1", free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM))
    try:
        with pytest.raises(NoAnswer, match="no feedback from 127.0.0.1"):
            link.receive(0.3)
    finally:
        link.close()


def test_spiking_loop_drives_the_twin_over_udp_in_real_time(broker):
    from spikearm import loop
    from spikearm.scorbot import remote

    ref, fb = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    task = loop.JointTask(JOINTS["J1"], (0, 1, 2, 3), range_deg=(-60.0, 60.0))
    simulated = loop.run([task], "snn", seed=0, mismatch_cv=0.0).metrics[0]
    with Twin(broker.address, udp_ref_port=ref, udp_feedback_port=fb):
        t0 = time.monotonic()
        wire = remote.run_udp(task, "127.0.0.1", ref, fb, seed=0, mismatch_cv=0.0).metrics[0]
        wall = time.monotonic() - t0
    assert wire.completed and wire.reached == simulated.reached == [0, 1, 2, 3]
    # paced by the wall clock over loopback UDP: on a loaded 2-core machine a late tick can let the
    # joint pause once more than in simulation (seen once in a CI run: 2 stops vs 1)
    assert wire.stops <= simulated.stops + 1
    assert wire.limit_violations == 0
    assert wall > wire.completion_s  # paced to wall-clock time, not faster


@pytest.mark.parametrize("silent_after", [0, 150, 300], ids=["never", "on-the-way", "mid-trajectory"])
def test_a_silent_robot_ends_the_run_with_the_reason(silent_after):
    # the robot falls silent after a given number of position reads: before the first, while the
    # joint is brought to its first point, or during the trajectory
    from lockstep_robot import LockstepRobot

    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(JOINTS["J1"], (0, 3), range_deg=(-60.0, 60.0))
    robot = LockstepRobot(JOINTS["J1"], silent_after=silent_after)
    result = remote.run_remote(task, robot, seed=0, mismatch_cv=0.0, paced=False)
    m = result.metrics[0]
    assert result.status == ("no feedback",) and not m.completed
    assert "no feedback" in m.reason and "0.5 s" in m.reason
    assert robot.reads == silent_after  # it ended at the first read that got no answer
    assert len(result.t_s) <= max(0, silent_after - 20)  # no sample after the silence (20+ reads reach the start)


def test_a_udp_robot_that_never_answers_ends_the_run_with_the_reason():
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(JOINTS["J1"], (0, 3), range_deg=(-60.0, 60.0))
    result = remote.run_udp(task, "127.0.0.1", free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM),
                            seed=0, mismatch_cv=0.0)
    m = result.metrics[0]
    assert result.status == ("no feedback",) and not m.completed and m.reached == []
    assert "no feedback from 127.0.0.1" in m.reason


def test_robot_address_must_be_udp():
    from spikearm.scorbot import transports

    with pytest.raises(ValueError, match="use udp://HOST"):
        transports.parse_robot("tcp://robot")
    assert transports.parse_robot("udp://10.0.0.5") == ("udp", "10.0.0.5", 25000)
    assert transports.parse_robot("mqtt://broker:1884/EDScorbot") == ("mqtt", "broker", 1884, "EDScorbot")
    with pytest.raises(ValueError, match="mqtt://HOST"):
        transports.parse_robot("mqtt://broker")  # no robot name


def test_spiking_loop_drives_the_twin_through_the_controller_protocol(broker):
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(JOINTS["J1"], (0, 1, 2, 3), range_deg=(-60.0, 60.0))
    simulated = loop.run([task], "snn", seed=0, mismatch_cv=0.0).metrics[0]
    with Twin(broker.address, udp_ref_port=free_port(socket.SOCK_DGRAM),
              udp_feedback_port=free_port(socket.SOCK_DGRAM), home_s=0.3) as twin:
        result = remote.run_mqtt(task, *broker.address, "EDScorbotSim", seed=0, mismatch_cv=0.0)
        assert twin.owner is None  # the loop gave the arm back
    wire = result.metrics[0]
    assert wire.completed and wire.reached == simulated.reached
    assert result.settings["transport"].startswith("mqtt://127.0.0.1")
    assert wire.limit_violations == 0
