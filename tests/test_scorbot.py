"""The ED-Scorbot interfaces on the wire, as the real controllers speak them: a real Mosquitto
broker and real UDP sockets on loopback, the twin behaving like the controllers."""

import contextlib
import json
import socket
import struct
import threading
import time

import numpy as np
import paho.mqtt.client as mqtt
import pytest
from wire import Broker, free_port, wait_for

from spikearm.robot.joints import ENCODER_CENTRE, JOINTS
from spikearm.scorbot import protocol as P
from spikearm.scorbot import transports
from spikearm.scorbot.client import ArmClient, NoAnswer, UdpLink
from spikearm.scorbot.twin import HOME_ORDER, UDP_APPLY_S, Twin

J1 = JOINTS["J1"]
UDP = socket.SOCK_DGRAM
DEAD_BAND_DEG = 2.5
"""Where a joint comes to rest around its reference: the friction dead band, 1–2° on the real arm
and in the joint model fitted to it (docs/robot.md), with margin."""
C_CPP_METAINFO = {  # what edscorbot-c-cpp's simulated_server publishes (ref_to_angle of the DSR limits)
    "signal": 2, "name": "EDScorbotSim", "joints": [
        {"maximum": -166.66666666666666, "minimum": 150.0}, {"maximum": -85.1063829787234, "minimum": 101.06382978723404},
        {"maximum": -112.90322580645162, "minimum": 112.90322580645162}, {"maximum": -90.849272, "minimum": 85.1711925},
        {"maximum": 360.0, "minimum": -360.0}, {"maximum": 100.0, "minimum": 0.0}]}


@pytest.fixture
def broker(tmp_path):
    b = Broker(tmp_path).start()
    yield b
    b.stop()


def started_twin(broker, **kw):
    kw.setdefault("home_s", 0.2)
    kw.setdefault("udp_feedback_port", free_port(UDP))
    t = Twin(broker.address, name="EDScorbotSim", udp_ref_port=free_port(UDP), **kw)
    return t.start().wait_ready()


@contextlib.contextmanager
def running_twin(broker, **kw):
    t = started_twin(broker, **kw)
    try:
        yield t
    finally:
        t.stop()


@pytest.fixture
def twin(broker):
    with running_twin(broker) as t:
        yield t


def client(broker, cid=None, timeout_s=5.0):
    return ArmClient(broker.address, "EDScorbotSim", cid, timeout_s=timeout_s).open()


# ----- units, limits, dialects (no wire)
def test_every_reference_survives_the_controllers_degree_conversion_and_truncation():
    for name in ("J1", "J2", "J3", "J4"):
        jt, dia = JOINTS[name], P.DIALECTS["servitization"]
        refs = range(jt.dsr_min, jt.dsr_max + 1)
        assert [P.to_ref(P.to_wire(n, jt, dia), jt, dia) for n in refs] == list(refs)
    # the controllers' sign: +10 degrees on the wire is reference -30 on J1 (angle_to_ref = int(-3 * angle))
    assert P.to_ref(10.0, J1, P.DIALECTS["c-cpp"]) == -30
    assert P.to_wire(-30, J1, P.DIALECTS["c-cpp"]) == pytest.approx(10.1667, abs=1e-4)
    assert P.to_wire(-30, J1, P.DIALECTS["java"]) == -30.0  # the Java server takes DSR


def test_angles_read_back_use_the_controllers_counts_per_degree():
    j3 = JOINTS["J3"]
    assert P.reported_deg(ENCODER_CENTRE + 1277, j3) == pytest.approx(10.0)  # count_to_angle: 127.7 per degree
    assert P.reported_to_deg(10.0, j3) == pytest.approx(1277 / j3.counts_per_deg)  # the table's 132.5
    assert P.reported_to_deg(10.0, J1) == pytest.approx(10.0)  # J1: both 125.5


def test_metainfo_limits_are_normalised_to_ordered_dsr_and_the_dialect_detected():
    joints = list(JOINTS.values())
    dia = P.detect_dialect(C_CPP_METAINFO)
    assert dia.name == "c-cpp"
    limits = P.limits_dsr(C_CPP_METAINFO, dia, joints)
    assert [tuple(round(v) for v in lim) for lim in limits[:4]] == [(-450, 500), (-950, 800), (-350, 350), (-1500, 1600)]
    servitization = {"name": "EDScorbot", "joints": [{"name": "J1", "minimum": 155, "maximum": -155}]}
    assert P.detect_dialect(servitization).name == "servitization"
    assert P.limits_dsr(servitization, P.DIALECTS["servitization"], joints) == [(-465.0, 465.0)]
    java = {"name": "EDScorbot", "joints": [{"minimum": -450, "maximum": 500}]}
    assert P.detect_dialect(java).name == "java"
    assert P.limits_dsr(java, P.DIALECTS["java"], joints) == [(-450.0, 500.0)]
    with pytest.raises(P.ProtocolError, match="needs numeric minimum and maximum"):
        P.limits_dsr({"joints": [{"min": 1}]}, dia, joints)
    with pytest.raises(ValueError, match="unknown controller dialect 'ros'; known: c-cpp, servitization"):
        P.dialect("ros")


def test_the_wait_goes_out_in_the_dialects_unit():
    assert P.point([1, 2], 0.5, P.DIALECTS["servitization"]) == {"coordinates": [1.0, 2.0, 500.0]}
    assert P.point([1, 2], 0.5, P.DIALECTS["mocked"])["coordinates"][-1] == pytest.approx(500000.0)
    assert P.is_error({"errorState": True}) and not P.is_error({"error": False})


# ----- MQTT against the twin
@pytest.mark.parametrize("dialect,named,j1", [("servitization", True, (150.0, -166.6667)),
                                             ("c-cpp", False, (150.0, -166.6667)),
                                             ("java", False, (-450, 500))])
def test_metainfo_is_shaped_as_each_controller_family_sends_it(broker, dialect, named, j1):
    with running_twin(broker, dialect=dialect) as _, client(broker) as c:
        info = c.metainfo()
        assert c.dialect.name == dialect  # detected from the reply alone
    assert info["name"] == "EDScorbotSim" and len(info["joints"]) == 6
    assert ("name" in info["joints"][0]) is named
    assert (info["joints"][0]["minimum"], info["joints"][0]["maximum"]) == pytest.approx(j1, abs=1e-4)


def test_connect_home_move_in_degrees_and_moved_reads_the_counters_back(twin, broker):
    with client(broker, "owner") as c:
        c.metainfo()
        assert c.status()["signal"] == P.Signal.ARM_STATUS  # no owner in it, as real controllers send it
        assert c.connect(wait_home_s=20)["client"] == {"id": "owner"}
        c.move([-10.0, 5.0, 0, 0, 0, 0])
        moved = c.next_moved(30)
    ref_j1, ref_j2 = int(-3 * -10.0), int(-9.4 * 5.0)
    assert (ref_j1, ref_j2) == (30, -47)
    # within the joints' friction dead band (1–2° on the real arm, and in the joint model)
    angles = twin.positions_dsr()[:2] / [J1.dsr_per_deg, JOINTS["J2"].dsr_per_deg]
    assert angles == pytest.approx([ref_j1 / J1.dsr_per_deg, ref_j2 / JOINTS["J2"].dsr_per_deg], abs=DEAD_BAND_DEG)
    # six angles from the encoder counters (count_to_angle): the controllers' own sign, not the command's
    assert len(moved["coordinates"]) == 6 and not moved["error"]
    assert moved["coordinates"][0] == pytest.approx(ref_j1 * J1.counts_per_dsr / J1.counts_per_deg, abs=DEAD_BAND_DEG)
    assert list(twin.executed) == [("owner", moved["coordinates"])]


def test_refusals_are_silent_and_surface_as_clear_timeouts(twin, broker):
    with client(broker, "owner") as a, client(broker, "intruder", timeout_s=1.0) as b:
        a.metainfo()
        a.connect(wait_home_s=20)
        with pytest.raises(NoAnswer, match="did not answer ARM_CONNECT within 1 s: is another client connected"):
            b.connect()
        b.dialect = a.dialect
        b.move([10.0, 0, 0, 0, 0, 0])  # not the owner
        a.move([-10.0, 0, 0, 0, 0, 0])
        a.move([-20.0, 0, 0, 0, 0, 0])  # arrives while the first move runs: ignored
        first = a.next_moved(30)
        a.move([-5.0, 0, 0, 0, 0, 0])
        second = a.next_moved(30)
    assert sorted(twin.refused) == [  # in any order: the two clients' messages may cross at the broker
        ("ARM_CONNECT", "intruder", "the arm is owned by 'owner'"),
        ("ARM_MOVE_TO_POINT", "intruder", "client 'intruder' does not own the arm (owner: 'owner')"),
        ("ARM_MOVE_TO_POINT", "owner", "the arm is moving; the request is ignored")]
    assert first["coordinates"][0] == pytest.approx(int(30) * J1.counts_per_dsr / J1.counts_per_deg, abs=DEAD_BAND_DEG)
    assert second["coordinates"][0] == pytest.approx(int(15) * J1.counts_per_dsr / J1.counts_per_deg, abs=DEAD_BAND_DEG)
    assert len(twin.executed) == 2


def test_error_replies_and_position_stream_are_extras_only(broker):
    with running_twin(broker, extras=("error-replies", "position-stream")) as twin, \
            client(broker, "owner") as a, client(broker, "intruder") as b:
        a.metainfo()
        a.connect(wait_home_s=20)
        b.dialect = a.dialect
        b.move([10.0, 0, 0, 0, 0, 0])
        assert a.latest_position(5.0)[0] == pytest.approx(0.0, abs=0.5)
        a.move([9999.0, 0, 0, 0, 0, 0])  # far outside J1's limits
        refused = a.next_moved(5)
    assert refused["error"] and refused["coordinates"] is None
    assert any("J1 reference -29997 DSR is outside its limits [-450, 500]" in r[2] for r in twin.refused)
    with running_twin(broker) as twin, client(broker, "owner") as a:
        a.metainfo()
        a.connect(wait_home_s=20)
        a.move([9999.0, 0, 0, 0, 0, 0])
        wait_for(lambda: twin.refused, what="the refusal")
        a.move([-10.0, 0, 0, 0, 0, 0])
        assert not a.next_moved(30)["error"]  # the one reply is the move's: no error reply came before it
        with pytest.raises(NoAnswer, match="real controllers send none"):
            a.latest_position(0.2)


def test_trajectory_points_are_reported_after_their_wait_and_cancel_stops_it(twin, broker):
    with client(broker, "owner") as a:
        a.metainfo()
        a.connect(wait_home_s=20)
        far = [[-10.0 * k, 0, 0, 0, 0, 0] for k in range(1, 6)]
        a.apply(far, wait_s=0.4)  # 400 on the wire (ms)
        first, second = a.next_moved(30), a.next_moved(30)
        assert second["t"] - first["t"] >= 0.3  # 400 ms, not 400 µs
        assert a.cancel()["signal"] == P.Signal.ARM_CANCELED_TRAJECTORY
        wait_for(lambda: not twin.busy, what="the trajectory to end")
    assert 2 <= len(twin.executed) < len(far)
    held = (30 * len(twin.executed), 30 * (len(twin.executed) + 1))  # the last reported, or the one under way
    wait_for(lambda: min(abs(twin.positions_dsr()[0] - h) for h in held) <= 3, what="J1 holding a point")


def test_disconnect_homes_again_in_the_order_j3_j2_j1_j4(broker, tmp_path):
    fb = free_port(UDP)
    twin = started_twin(broker, udp_feedback_port=fb, home_s=1.2)
    link = UdpLink("127.0.0.1", free_port(UDP), fb)
    try:
        with client(broker, "owner") as a:
            a.metainfo()
            a.connect(wait_home_s=30)
            a.move([-10.0, -10.0, -10.0, -5.0, 0, 0])
            a.next_moved(30)
            a.disconnect()
            back = {}

            def all_home():
                counts = link.latest(2.0)
                for name, c in zip(("J1", "J2", "J3", "J4"), counts):
                    if abs(c - ENCODER_CENTRE) / JOINTS[name].counts_per_deg < DEAD_BAND_DEG and name not in back:
                        back[name] = time.monotonic()
                return len(back) == 4

            wait_for(all_home, 30, "the home search")
        assert sorted(back, key=back.get) == list(HOME_ORDER)
        wait_for(lambda: twin.homed, what="ARM_HOME_SEARCHED")
    finally:
        link.close()
        twin.stop()


def test_motion_during_the_home_search_is_ignored(broker):
    with running_twin(broker, home_s=3.0) as twin, client(broker, "owner") as a:
        a.metainfo()
        a.connect()
        a.move([-10.0, 0, 0, 0, 0, 0])
        wait_for(lambda: twin.refused, what="the refusal")
    assert "searching home" in twin.refused[0][2] and not twin.executed


def test_owner_vanishing_mid_trajectory_stops_the_arm_and_frees_it(twin, broker):
    a = client(broker, "owner")
    a.metainfo()
    a.connect(wait_home_s=20)
    far = [[-10.0 * k, 0, 0, 0, 0, 0] for k in range(1, 7)]
    a.apply(far, wait_s=0.5)
    a.next_moved(30)
    a.close(abrupt=True)  # no clean disconnect: the broker sends its will
    wait_for(lambda: twin.owner is None, what="the will's disconnect")
    assert len(twin.executed) < len(far)
    wait_for(lambda: twin.homed, what="the home search after the disconnect")
    with client(broker, "next") as b:
        assert b.connect()["client"] == {"id": "next"}


def test_broker_restart_is_survived(twin, broker):
    broker.stop()
    wait_for(lambda: not twin.ready.is_set(), what="the twin noticing the broker gone")
    broker.start()
    twin.wait_ready(20)
    with client(broker) as c:
        assert c.metainfo()["name"] == "EDScorbotSim"


def test_malformed_messages_are_ignored_and_the_twin_keeps_serving(twin, broker):
    raw = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
    raw.connect(*broker.address)
    raw.loop_start()
    for payload in (b"{not json", json.dumps({"signal": 99}).encode(), json.dumps({"signal": 7}).encode()):
        raw.publish(P.commands_topic("EDScorbotSim"), payload, qos=1).wait_for_publish(5)
    raw.loop_stop()
    with client(broker) as c:
        assert c.metainfo()["name"] == "EDScorbotSim"
    assert [r[2] for r in twin.refused] == ["ARM_MOVE_TO_POINT needs client: {id}, a string of 1 to 256 characters"]


def test_nothing_answering_is_a_clear_timeout():
    with pytest.raises(NoAnswer, match="no MQTT broker at 127.0.0.1"):
        ArmClient(("127.0.0.1", free_port()), "EDScorbot", timeout_s=0.5).open()
    link = UdpLink("127.0.0.1", free_port(UDP), free_port(UDP))
    try:
        with pytest.raises(NoAnswer, match="no feedback from 127.0.0.1"):
            link.latest(0.3)
    finally:
        link.close()


# ----- UDP: the bridge as it behaves
def test_the_twin_bridge_drops_the_first_packet_truncates_and_applies_one_packet_per_68_ms(twin):
    tx = socket.socket(socket.AF_INET, UDP)
    try:
        for refs in ([100, 0, 0, 0], [10.7, 0, 0, 0], [20.2, -3.9, 0, 0], [30, 0, 0, 0], [5000, 0, 0, 0]):
            tx.sendto(struct.pack("<4f", *refs), ("127.0.0.1", twin.udp_ref_port))
        wait_for(lambda: len(twin.udp_applied) == 3 and twin.rejected_udp == 1, what="three packets applied")
    finally:
        tx.close()
    assert [r for _, r in twin.udp_applied] == [[10, 0, 0, 0], [20, -3, 0, 0], [30, 0, 0, 0]]
    t = [t for t, _ in twin.udp_applied]
    assert min(np.diff(t)) >= UDP_APPLY_S - 0.005  # queued packets wait for the one before
    wait_for(lambda: abs(twin.positions_dsr()[0] - 30) <= 3, what="J1 at reference 30")


def test_udp_link_refuses_bad_references_and_keeps_only_the_newest_counters():
    fb = free_port(UDP)
    link = UdpLink("127.0.0.1", free_port(UDP), fb, limits=[(J1.dsr_min, J1.dsr_max)] * 4)
    try:
        with pytest.raises(ValueError, match="joint 1 reference 900 DSR is outside its limits"):
            link.send([900, 0, 0, 0])
        with pytest.raises(ValueError, match="joint 2 reference 1.5 is not a whole DSR value"):
            link.send([0, 1.5, 0, 0])
        with socket.socket(socket.AF_INET, UDP) as robot:
            for k in range(3):
                robot.sendto(struct.pack("<4f", 100 + k, 0, 0, 0), ("127.0.0.1", fb))
            robot.sendto(b"\x00\x01", ("127.0.0.1", fb))  # truncated: ignored
        # loopback delivers each datagram within its sendto: all four wait in the socket now
        assert link.latest(5.0) == [102.0, 0.0, 0.0, 0.0]  # the newest; the older ones dropped
    finally:
        link.close()


def test_udp_transport_primes_then_sends_whole_references_on_change_at_most_every_interval():
    from spikearm import loop

    robot = socket.socket(socket.AF_INET, UDP)
    robot.bind(("127.0.0.1", 0))
    fb = free_port(UDP)
    stop = threading.Event()

    def stream_counters():  # the robot's counters: J1 at reference 20
        with socket.socket(socket.AF_INET, UDP) as s:
            while not stop.wait(0.01):
                s.sendto(struct.pack("<4f", ENCODER_CENTRE + 20 * J1.counts_per_dsr, ENCODER_CENTRE, ENCODER_CENTRE,
                                     ENCODER_CENTRE), ("127.0.0.1", fb))

    threading.Thread(target=stream_counters, daemon=True).start()
    task = loop.JointTask(J1, (0, 1), range_deg=(-20.0, 20.0))
    tr = transports.UdpTransport(task, "127.0.0.1", robot.getsockname()[1], fb, min_interval_s=0.1)
    try:
        assert tr.angle_deg(1.0) == pytest.approx(20 * J1.counts_per_dsr / J1.counts_per_deg, abs=0.01)
        t0 = time.monotonic()
        for k in range(60):  # a new value every call
            tr.command(20 + k + 0.4)
            time.sleep(0.01)
        elapsed = time.monotonic() - t0
        time.sleep(0.1)
        for _ in range(5):
            tr.command(tr.sent[0])  # no change: nothing goes out
        robot.settimeout(0.5)
        packets = []
        try:
            while True:
                packets.append(struct.unpack("<4f", robot.recv(64)))
        except socket.timeout:
            pass
    finally:
        stop.set()
        tr.close()
        robot.close()
    assert packets[0] == (20.0, 0.0, 0.0, 0.0)  # the priming packet: where the joints are
    sent = [p[0] for p in packets[1:]]
    assert sent and all(v == int(v) for v in sent) and sent == sorted(set(sent))
    assert len(sent) <= elapsed / 0.1 + 1


def test_udp_transport_sends_an_unchanged_reference_again_every_second():
    from spikearm import loop

    robot = socket.socket(socket.AF_INET, UDP)
    robot.bind(("127.0.0.1", 0))
    fb = free_port(UDP)
    with socket.socket(socket.AF_INET, UDP) as s:  # one counter packet: the joints at their zeros
        task = loop.JointTask(J1, (0, 1), range_deg=(-20.0, 20.0))
        threading.Timer(0.2, lambda: s.sendto(struct.pack("<4f", *[ENCODER_CENTRE] * 4), ("127.0.0.1", fb))).start()
        tr = transports.UdpTransport(task, "127.0.0.1", robot.getsockname()[1], fb)
    robot.settimeout(5.0)
    try:
        assert struct.unpack("<4f", robot.recv(64))[0] == 0.0  # the priming packet
        time.sleep(transports.UDP_MIN_INTERVAL_S)
        tr.command(30.0)  # a change, once the bridge's interval has passed: out at once
        assert struct.unpack("<4f", robot.recv(64))[0] == 30.0
        t0 = time.monotonic()
        repeats = []
        while time.monotonic() - t0 < 2.5:
            tr.command(30.0)  # unchanged
            robot.settimeout(0.01)
            try:
                repeats.append((time.monotonic() - t0, struct.unpack("<4f", robot.recv(64))[0]))
            except socket.timeout:
                pass
    finally:
        tr.close()
        robot.close()
    assert repeats and all(v == 30.0 for _, v in repeats)
    assert repeats[0][0] >= transports.UDP_RESEND_S - 0.05  # not sooner than the resend period
    assert len(repeats) <= 2.5 / transports.UDP_RESEND_S + 1


@pytest.mark.parametrize("silent_after", [0, 150, 300], ids=["never", "on-the-way", "mid-trajectory"])
def test_a_silent_robot_ends_the_run_with_the_reason(silent_after):
    # the robot falls silent after a given number of position reads: before the first, while the
    # joint is brought to its first point, or during the trajectory — an event the test sets, not a clock
    from lockstep_robot import LockstepRobot

    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    robot = LockstepRobot(J1, silent_after=silent_after)
    result = remote.run_remote(task, robot, seed=0, mismatch_cv=0.0, paced=False)
    m = result.metrics[0]
    assert result.status == ("no feedback",) and not m.completed
    assert "no feedback" in m.reason and "0.5 s" in m.reason
    assert robot.reads == silent_after  # it ended at the first read that got no answer
    assert len(result.t_s) <= max(0, silent_after - 20)  # no sample after the silence (20+ reads reach the start)


def test_a_udp_robot_that_never_answers_ends_the_run_with_the_reason():
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    result = remote.run_udp(task, "127.0.0.1", free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM),
                            seed=0, mismatch_cv=0.0)
    m = result.metrics[0]
    assert result.status == ("no feedback",) and not m.completed and m.reached == []
    assert "no feedback from 127.0.0.1" in m.reason


def test_an_mqtt_robot_that_never_answers_ends_the_run_with_the_reason():
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    result = remote.run_mqtt(task, "127.0.0.1", free_port(), "EDScorbot", seed=0, mismatch_cv=0.0)
    m = result.metrics[0]
    assert result.status == ("no feedback",) and not m.completed and m.reached == []
    assert "no MQTT broker at 127.0.0.1" in m.reason


def test_robot_address():
    with pytest.raises(ValueError, match="use udp://HOST"):
        transports.parse_robot("tcp://robot")
    assert transports.parse_robot("udp://10.0.0.5") == ("udp", "10.0.0.5", 25000)
    assert transports.parse_robot("mqtt://broker:1884/EDScorbot") == ("mqtt", "broker", 1884, "EDScorbot")
    with pytest.raises(ValueError, match="mqtt://HOST"):
        transports.parse_robot("mqtt://broker")  # no robot name


# ----- the spiking loop on the wire
def test_spiking_loop_drives_the_twin_over_udp_in_real_time(broker):
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 1, 2, 3), range_deg=(-60.0, 60.0))
    simulated = loop.run([task], "snn", seed=0, mismatch_cv=0.0).metrics[0]
    with running_twin(broker) as twin:
        t0 = time.monotonic()
        wire = remote.run_udp(task, "127.0.0.1", twin.udp_ref_port, twin.udp_feedback_port, seed=0,
                              mismatch_cv=0.0).metrics[0]
        wall = time.monotonic() - t0
    assert wire.completed and wire.reached == simulated.reached == [0, 1, 2, 3]
    assert wire.limit_violations == 0
    assert wall > wire.completion_s  # paced to wall-clock time, not faster
    applied = [t for t, _ in twin.udp_applied]
    assert len(applied) >= 2 and min(np.diff(applied)) >= 0.07 - 0.005  # never faster than the bridge applies


def test_feedback_gap_holds_the_reference_and_ends_the_run(broker):
    from spikearm import loop
    from spikearm.scorbot import remote

    twin = started_twin(broker)
    stopper = threading.Thread(target=lambda: (wait_for(lambda: len(twin.udp_applied) >= 2, 60), twin.stop()))
    stopper.start()
    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    m = remote.run_udp(task, "127.0.0.1", twin.udp_ref_port, twin.udp_feedback_port, seed=0, mismatch_cv=0.0).metrics[0]
    stopper.join()
    assert not m.completed and m.status == "no feedback" and "within 0.5 s" in m.reason


@pytest.mark.parametrize("dialect", ["servitization", "mocked", "java"])
def test_spiking_loop_over_mqtt_advances_on_moved_and_never_moves_while_moving(broker, dialect):
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 1, 2, 3), range_deg=(-20.0, 20.0))
    with running_twin(broker, dialect=dialect) as twin:
        result = remote.run_mqtt(task, *broker.address, "EDScorbotSim", seed=0, mismatch_cv=0.0)
        wire = result.metrics[0]
        wait_for(lambda: twin.owner is None, what="the loop giving the arm back")
        assert twin.angles_deg()[0] == pytest.approx(15.0, abs=1.0)  # on the last point's cell centre
    assert wire.completed and wire.reached == [0, 1, 2, 3]
    assert result.settings["transport"] == f"mqtt://127.0.0.1:{broker.port}/EDScorbotSim"
    assert not twin.refused  # not one move sent while another ran
    if twin.dialect.readback == "encoder":  # six angles read from the counters
        j1 = [c[0] for _, c in twin.executed]
        start = int(np.argmin(j1))  # down to the first point's cell, then up one cell per move
        assert j1[start:] == pytest.approx([-15.0, -5.0, 5.0, 15.0], abs=DEAD_BAND_DEG)
        assert np.all(np.diff(j1[:start + 1]) < 0) and wire.limit_violations == 0


def test_the_twin_reports_its_encoder_through_the_fault_model_reproducibly():
    """Its counters as the simulated loop's encoder faults have them: frozen in the stuck window,
    none in the feedback gap, noisy with the same draws for the same seed."""
    from spikearm.loop import coupling as C
    from spikearm.loop.faults import Faults

    faults = Faults(encoder_stuck_s=(0.2, 0.1), feedback_gap_s=(0.1, 0.5))  # ticks 10-30 stuck, 50-60 silent
    t = Twin(udp_feedback_port=free_port(UDP), udp_ref_port=free_port(UDP), faults=faults)
    reported, reached = [], []
    for tick in range(70):
        t._s.theta_rad[0] = np.deg2rad(tick * 0.1)  # J1 turning 10 °/s
        reached.append(t._sense(tick))
        reported.append(t.reported_counts()[0])
    true = [t.counts()[0]]
    assert reported[8] < reported[9] == reported[29] < reported[30]  # frozen from tick 10 to 29, as at tick 9
    assert len(set(reported[9:30])) == 1 and reported[69] == true[0]
    assert reached.index(False) == 50 and reached[50:60] == [False] * 10 and all(reached[60:])

    def noisy(seed):
        n = Twin(udp_feedback_port=free_port(UDP), udp_ref_port=free_port(UDP),
                 faults=Faults(encoder_noise_counts=3.0, seed=seed))
        C.seed_faults(n.faults.seed)
        return [(n._sense(tick), n.reported_counts()[0] - n.counts()[0])[1] for tick in range(50)]

    a, b, c = noisy(1), noisy(1), noisy(2)
    assert a == b and a != c and 1.5 < np.std(a) < 4.5


def test_the_twin_refuses_faults_of_the_aer_link(one_line_error):
    err = one_line_error(["twin", "--faults", "spurious_hz=2"])
    assert "fault spurious_hz is on the AER link" in err and "the twin takes encoder_noise_counts" in err


def test_a_twin_losing_every_reference_packet_never_moves(broker):
    from spikearm.loop.faults import Faults

    with running_twin(broker, faults=Faults(drop_ref=1.0)) as t:
        tx = socket.socket(socket.AF_INET, UDP)
        try:
            for refs in ([100, 0, 0, 0], [100, 0, 0, 0], [200, 0, 0, 0], [300, 0, 0, 0]):
                tx.sendto(struct.pack("<4f", *refs), ("127.0.0.1", t.udp_ref_port))
            wait_for(lambda: t.lost_refs == 3, what="three packets lost")  # the first one only starts the clock
        finally:
            tx.close()
        assert not t.udp_applied and abs(t.positions_dsr()[0]) < 1
