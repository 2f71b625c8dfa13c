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

from spikearm.robot.joints import ENCODER_CENTRE, JOINTS
from spikearm.scorbot import protocol as P
from spikearm.scorbot import transports
from spikearm.scorbot.client import Access, ArmClient, NoAnswer, UdpLink, Unreachable
from spikearm.scorbot.twin import BEHAVIOURS, HOME_ORDER, TICK_S, Twin

from wire import Broker, free_port, wait_for

J1 = JOINTS["J1"]
UDP = socket.SOCK_DGRAM
DEAD_BAND_DEG = 2.5
"""Where a joint comes to rest around its reference: the friction dead band, 1–2° on the real arm
and in the joint model fitted to it (docs/robot.md), with margin."""
C_CPP_METAINFO = {  # what edscorbot-c-cpp's simulated_server publishes (ref_to_angle of the DSR limits)
    "signal": 2, "name": "EDScorbotSim", "joints": [
        {"maximum": -166.66666666666666, "minimum": 150.0},
        {"maximum": -85.1063829787234, "minimum": 101.06382978723404},
        {"maximum": -112.90322580645162, "minimum": 112.90322580645162}, {"maximum": -90.849272, "minimum": 85.1711925},
        {"maximum": 360.0, "minimum": -360.0}, {"maximum": 100.0, "minimum": 0.0}]}
SERVITIZATION_METAINFO = {  # ED_Scorbot_Servitization's metainfo.cpp through JointInfo::to_json: no names
    "signal": 2, "name": "EDScorbotSim", "joints": [
        {"maximum": -155.0, "minimum": 155.0}, {"maximum": 110.0, "minimum": -60.0},
        {"maximum": 80.0, "minimum": -145.0}, {"maximum": 90.0, "minimum": -90.0},
        {"maximum": 180.0, "minimum": -180.0}, {"maximum": 180.0, "minimum": -180.0}]}
JAVA_METAINFO = {  # edscorbot-java-mqtt's Constants.joints through gson: DSR, whole numbers
    "signal": 2, "name": "EDScorbotSim", "joints": [
        {"minimum": -450, "maximum": 500}, {"minimum": -950, "maximum": 800}, {"minimum": -350, "maximum": 350},
        {"minimum": -1500, "maximum": 1600}, {"minimum": -360, "maximum": 360}, {"minimum": 0, "maximum": 100}]}
METAINFO = {"c-cpp": C_CPP_METAINFO, "mocked": C_CPP_METAINFO, "servitization": SERVITIZATION_METAINFO,
            "java": JAVA_METAINFO}
"""What each controller family publishes on `metainfo` (mocked_server's METAINFOS are c-cpp's)."""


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
    assert [tuple(round(v) for v in lim) for lim in limits[:4]] == [
        (-450, 500), (-950, 800), (-350, 350), (-1500, 1600)]
    # told apart by their limit tables (Servitization sends no joint names)
    assert P.detect_dialect(SERVITIZATION_METAINFO).name == "servitization"
    servitization = P.limits_dsr(SERVITIZATION_METAINFO, P.DIALECTS["servitization"], joints)[:4]
    assert [v for lim in servitization for v in lim] == pytest.approx(
        [-465.0, 465.0, -1034.0, 564.0, -248.0, 449.5, -1585.04, 1585.04], abs=0.01)
    assert P.detect_dialect(JAVA_METAINFO).name == "java"
    assert P.limits_dsr(JAVA_METAINFO, P.DIALECTS["java"], joints)[0] == (-450.0, 500.0)
    # a table a lab edited: told by its units and the order of each driven joint's minimum and maximum
    edited_java = {"joints": [{"minimum": -400, "maximum": 450}] + [{"minimum": 0, "maximum": 1}] * 5}
    assert P.detect_dialect(edited_java).name == "java"  # whole numbers, each minimum first
    edited_servitization = {"joints": [{"minimum": 150.0, "maximum": -150.0}]
                            + [{"minimum": -50.0, "maximum": 90.0}] * 3}
    assert P.detect_dialect(edited_servitization).name == "servitization"  # J1's alone swapped, 4 joints listed
    swapped = {"signal": 2, "name": "EDScorbot", "joints": [{"minimum": 100, "maximum": -100}] * 6}
    dia, why = P.recognise_dialect(swapped)
    assert dia.name == "c-cpp" and why.startswith("metainfo limits are no known controller's table (edited?): "
                                                  "read as c-cpp (degrees, every driven joint's") and "--dialect" in why
    mixed = {"joints": [{"minimum": -1.5, "maximum": 2.5}, {"minimum": 3.0, "maximum": 1.0}] * 3}
    dia, why = P.recognise_dialect(mixed)
    assert dia.name == "c-cpp" and "degrees, the safest reading" in why  # never DSR unless it says so
    assert P.recognise_dialect(C_CPP_METAINFO) == (P.DIALECTS["c-cpp"], None)  # an exact table: no warning
    with pytest.raises(P.ProtocolError, match="needs numeric minimum and maximum"):
        P.limits_dsr({"joints": [{"min": 1}]}, dia, joints)
    with pytest.raises(ValueError, match="unknown controller dialect 'ros'; known: c-cpp, servitization"):
        P.dialect("ros")


def test_the_wait_goes_out_in_the_dialects_unit():
    assert P.point([1, 2], 0.5, P.DIALECTS["servitization"]) == {"coordinates": [1.0, 2.0, 500.0]}
    assert P.point([1, 2], 0.5, P.DIALECTS["mocked"])["coordinates"][-1] == pytest.approx(500000.0)
    assert P.is_error({"errorState": True}) and not P.is_error({"error": False})


# ----- MQTT against the twin
@pytest.mark.parametrize("dialect", ["servitization", "c-cpp", "mocked", "java"])
def test_metainfo_is_exactly_what_each_controller_family_sends(broker, dialect):
    with running_twin(broker, dialect=dialect) as _, client(broker) as c:
        info = c.metainfo()
        detected = c.dialect.name
    want = METAINFO[dialect]
    assert set(info) == set(want) and info["name"] == want["name"]
    assert [set(j) for j in info["joints"]] == [set(j) for j in want["joints"]]  # minimum and maximum, no name
    for got, exp in zip(info["joints"], want["joints"]):
        assert (got["minimum"], got["maximum"]) == pytest.approx((exp["minimum"], exp["maximum"]), rel=1e-6)
        assert all(isinstance(got[k], int) == isinstance(exp[k], int) for k in exp)  # Java's whole numbers
    assert detected == ("c-cpp" if dialect == "mocked" else dialect)  # from the reply alone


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
    # J1–J4 from the encoder counters (count_to_angle): the controllers' own sign, not the command's;
    # J5, J6 unset, as readJoints leaves them (null on the wire)
    assert len(moved["coordinates"]) == 6 and not moved["error"]
    assert moved["coordinates"][0] == pytest.approx(ref_j1 * J1.counts_per_dsr / J1.counts_per_deg, abs=DEAD_BAND_DEG)
    assert np.isnan(moved["coordinates"][4:]).all()
    assert list(twin.executed) == [("owner", moved["coordinates"][:4] + [None, None])]


@pytest.mark.parametrize("dialect", ["servitization", "c-cpp"])
def test_refusals_are_silent_and_surface_as_clear_timeouts(broker, dialect):
    with running_twin(broker, dialect=dialect) as twin, client(broker, "owner") as a, \
            client(broker, "intruder", timeout_s=1.0) as b:
        a.metainfo()
        a.connect(wait_home_s=20)
        with pytest.raises(NoAnswer, match="did not answer ARM_CONNECT within 1 s: is another client connected"):
            b.connect()
        b.dialect = a.dialect
        b.move([10.0, 0, 0, 0, 0, 0])  # not the owner
        a.move([-10.0, 0, 0, 0, 0, 0])
        a.move([-20.0, 0, 0, 0, 0, 0])  # arrives while the first move runs: Servitization ignores it
        answers = [a.next_moved(30)]
        if dialect == "c-cpp":  # the second move's echo, empty, before the next move sets the shared point
            wait_for(lambda: len(twin.executed) == 2, what="the second echo")
        a.move([-5.0, 0, 0, 0, 0, 0])
        answers.append(a.next_moved(30))
    busy = [] if dialect == "c-cpp" else [("ARM_MOVE_TO_POINT", "owner", "the arm is moving; the request is ignored")]
    assert sorted(twin.refused) == sorted([  # in any order: the two clients' messages may cross at the broker
        ("ARM_CONNECT", "intruder", "the arm is owned by 'owner'"),
        ("ARM_MOVE_TO_POINT", "intruder", "client 'intruder' does not own the arm (owner: 'owner')"), *busy])
    if dialect == "c-cpp":  # both moves carried out; their echoes share one point: the second's, then none
        assert [m["coordinates"][0] for m in answers] == [-20.0, -5.0]
        assert [v[:1] for _, v in twin.executed] == [[-20.0], [], [-5.0]]  # the empty echo, which clients drop
    else:  # read from the counters: where each answered move left J1
        refs = [30, 15]
        assert [m["coordinates"][0] for m in answers] == pytest.approx(
            [r * J1.counts_per_dsr / J1.counts_per_deg for r in refs], abs=DEAD_BAND_DEG)
        assert len(twin.executed) == len(answers)


def test_status_is_an_answer_to_anyone_even_naming_the_owner_as_the_java_server_does(broker):
    with running_twin(broker, dialect="java") as twin, client(broker, "owner") as a, client(broker, "watcher") as b:
        a.metainfo()
        assert "client" not in b.status()  # no owner: gson leaves the null out
        a.connect(wait_home_s=30)
        status = b.status()
        assert status["client"] == {"id": "owner"} and status["errorState"] is False and twin.owner == "owner"


@pytest.mark.parametrize("unset", ["null", "NaN", '"?"'], ids=["null", "NaN", "string"])
def test_a_read_back_with_j5_j6_unset_is_taken_as_long_as_j1_to_j4_are_numbers(broker, unset):
    # Servitization's readJoints leaves J5 and J6 unset: whatever the memory held (null once nlohmann writes NaN)
    def payload(j4):
        return (f'{{"client": {{"id": "owner"}}, "error": false, '
                f'"content": {{"coordinates": [1.0, 2.0, 3.0, {j4}, {unset}, {unset}]}}}}').encode()

    raw = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
    raw.connect(*broker.address)
    raw.loop_start()
    try:
        with client(broker, "owner") as c:
            taken = []
            # until the client's subscription is in place: each round, J4 not a number, then a number
            for _ in range(60):
                for j4 in ("null", "4.0"):
                    raw.publish(P.moved_topic("EDScorbotSim"), payload(j4), qos=1).wait_for_publish(5)
                with contextlib.suppress(NoAnswer):
                    taken = [c.next_moved(0.5)]
                    break
            taken += list(transports.iter_queue(c.moved))
    finally:
        raw.loop_stop()
    assert taken
    for m in taken:  # J4 null is never taken; J5, J6 unset are
        assert m["coordinates"][:4] == [1.0, 2.0, 3.0, 4.0] and np.isnan(m["coordinates"][4:]).all()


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


def home_arrival_order(link, names):
    """Joints `names` in the order their encoders (the twin's UDP feedback on `link`) come back
    within DEAD_BAND_DEG of their centre during a home search."""
    back = {}

    def all_back():
        for name, c in zip(("J1", "J2", "J3", "J4"), link.latest(2.0)):
            near = abs(c - ENCODER_CENTRE) / JOINTS[name].counts_per_deg < DEAD_BAND_DEG
            if name in names and name not in back and near:
                back[name] = time.monotonic()
        return len(back) == len(names)

    wait_for(all_back, 30, "the home search")
    return sorted(back, key=back.get)


@contextlib.contextmanager
def moved_off_home(broker, **kw):
    """(twin, its UDP feedback link, the owner's client) after the owner has homed the arm and sent
    J1–J4 to −10, −10, −10, −5° (not waited for); the twin home-searches in 1.2 s."""
    fb = free_port(UDP)
    twin = started_twin(broker, udp_feedback_port=fb, home_s=1.2, **kw)
    link = UdpLink("127.0.0.1", free_port(UDP), fb)
    try:
        with client(broker, "owner") as a:
            a.metainfo()
            a.connect(wait_home_s=30)
            a.move([-10.0, -10.0, -10.0, -5.0, 0, 0])
            yield twin, link, a
    finally:
        link.close()
        twin.stop()


def test_disconnect_homes_again_in_the_order_j3_j2_j1_j4(broker, tmp_path):
    with moved_off_home(broker) as (twin, link, a):
        a.next_moved(30)
        a.disconnect()
        order = home_arrival_order(link, ("J1", "J2", "J3", "J4"))
        assert order == list(HOME_ORDER)
        wait_for(lambda: twin.homed, what="ARM_HOME_SEARCHED")


def test_mocked_homes_j2_j3_j1_and_leaves_j4(broker):
    with moved_off_home(broker, dialect="mocked") as (twin, link, a):
        wait_for(lambda: abs(abs(twin.angles_deg()[3]) - 5.0) < 1.0 and abs(abs(twin.angles_deg()[1]) - 10.0) < 1.0,
                 30, "the move")  # (the controllers' angles: signs as their angle_to_ref gives them)
        a.disconnect()  # mocked does not home on disconnect: the next connect does
        a.connect()
        order = home_arrival_order(link, ("J1", "J2", "J3"))
        wait_for(lambda: twin.homed, what="ARM_HOME_SEARCHED")
        assert order == list(BEHAVIOURS["mocked"].home_order) == ["J2", "J3", "J1"]
        assert abs(twin.angles_deg()[3]) == pytest.approx(5.0, abs=1.0)  # J4 is not searched


@pytest.mark.parametrize("dialect", ["servitization", "c-cpp"])
def test_a_move_during_the_home_search_is_carried_out_as_the_controllers_do(broker, dialect):
    # no controller checks for a home search before it moves (Servitization: only executing_trajectory)
    with running_twin(broker, home_s=30.0, dialect=dialect) as twin, client(broker, "owner") as a:
        a.metainfo()
        a.connect()
        a.move([-10.0, 0, 0, 0, 0, 0])
        moved = a.next_moved(30)
        assert not moved["error"] and not twin.homed and not twin.refused


@pytest.mark.parametrize("dialect", list(BEHAVIOURS))
def test_moved_comes_the_controllers_move_time_after_the_move_never_sooner(broker, dialect):
    # a move to where the arm already is: settled at once, answered only after the controller's usleep
    with running_twin(broker, dialect=dialect) as twin, client(broker, "owner") as a:
        a.metainfo()
        a.connect(wait_home_s=30)
        sent = twin.ticks
        a.move([0.0, 0, 0, 0, 0, 0])
        a.next_moved(30)
        answered = twin.ticks
    assert answered - sent >= round(BEHAVIOURS[dialect].move_s / TICK_S)  # in the arm's own time


def test_the_c_cpp_home_search_takes_its_4_s(broker):
    with running_twin(broker, dialect="c-cpp", home_s=None) as twin, client(broker, "owner") as a:
        a.metainfo()
        start = twin.ticks
        a.connect(wait_home_s=60)
        assert twin.ticks - start >= round(4.0 / TICK_S)


class HomeWatch:
    """The ARM_HOME_SEARCHED messages on the robot's commands topic, as (client id) in order."""

    def __init__(self, broker):
        self.seen, self.ready = [], threading.Event()
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
        self.c.on_message = lambda c, u, m: self._take(json.loads(m.payload))
        self.c.on_subscribe = lambda *a: self.ready.set()
        self.c.connect(*broker.address)
        self.c.subscribe(P.commands_topic("EDScorbotSim"), 1)
        self.c.loop_start()
        assert self.ready.wait(10)

    def _take(self, msg):
        if msg.get("signal") == P.Signal.ARM_HOME_SEARCHED:
            self.seen.append(P.client_id(msg))

    def close(self):
        self.c.disconnect()
        self.c.loop_stop()


@pytest.mark.parametrize("dialect", ["servitization", "c-cpp"])
def test_any_clients_disconnect_homes_servitization_and_none_homes_c_cpp(broker, dialect):
    watch = HomeWatch(broker)
    try:
        with running_twin(broker, dialect=dialect, home_s=3.0) as twin, client(broker, "owner") as a, \
                client(broker, "intruder", timeout_s=1.0) as b:
            a.metainfo()
            a.connect(wait_home_s=30)
            wait_for(lambda: watch.seen == ["owner"], what="the connect's home search")
            with pytest.raises(NoAnswer):
                b.disconnect()  # not the owner: no answer
            assert a.status()["signal"] == P.Signal.ARM_STATUS  # requests are handled in order: the disconnect is done
            if dialect == "servitization":  # homes all the same, and says so to the owner, still the owner
                wait_for(lambda: watch.seen == ["owner", "owner"],
                         what="the home search after the intruder's disconnect")
                assert twin.owner == "owner"
            else:  # a home search would take 3 s of the arm's time: none is under way
                assert twin.homed and not twin.busy and watch.seen == ["owner"]
    finally:
        watch.close()


def test_owner_vanishing_mid_trajectory_frees_the_arm_which_homes_while_the_trajectory_runs_on(twin, broker):
    # as on Servitization: the will's ARM_DISCONNECT frees the arm and starts a home search; nothing
    # cancels the trajectory's thread, which sends its remaining points' references as it goes
    a = client(broker, "owner")
    a.metainfo()
    a.connect(wait_home_s=20)
    far = [[-10.0 * k, 0, 0, 0, 0, 0] for k in range(1, 7)]
    a.apply(far, wait_s=0.5)
    a.next_moved(30)
    a.close(abrupt=True)  # no clean disconnect: the broker sends its will
    wait_for(lambda: twin.owner is None, what="the will's disconnect")
    wait_for(lambda: len(twin.executed) == len(far) and twin.homed and not twin.busy,
             what="the trajectory and the home")
    with client(broker, "next") as b:
        assert b.connect()["client"] == {"id": "next"}


def test_only_a_client_that_took_the_arm_leaves_a_will(broker):
    # Servitization homes on anyone's ARM_DISCONNECT: a watcher that vanishes must not send one
    seen, echo = [], threading.Event()
    spy = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
    spy.on_message = lambda c, u, m: echo.set() if m.topic == "spy/echo" else seen.append(P.decode(m.payload))
    spy.connect(*broker.address)
    spy.subscribe([(P.commands_topic("EDScorbotSim"), 1), ("spy/echo", 1)])
    spy.loop_start()
    try:
        watcher, owner = client(broker, "watcher"), client(broker, "owner", timeout_s=0.5)
        with pytest.raises(NoAnswer):  # no arm on this broker: the request goes out unanswered
            owner.connect()
        watcher.close(abrupt=True)
        for _ in range(2):  # two round trips through the broker: it has read the watcher's end by then
            echo.clear()
            spy.publish("spy/echo", b"{}", qos=1)
            assert echo.wait(10)
        owner.close(abrupt=True)
        wait_for(lambda: any(m["signal"] == P.Signal.ARM_DISCONNECT for m in seen), what="the owner's will")
        gone = [P.client_id(m) for m in seen if m["signal"] == P.Signal.ARM_DISCONNECT]
        assert gone == ["owner"]
    finally:
        spy.disconnect()
        spy.loop_stop()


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
    assert min(np.diff(t)) >= P.UDP_APPLY_S - 0.005  # queued packets wait for the one before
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


def udp_transport_at_zero(**kw):
    """(UdpTransport for J1 whose counters said the joints are at their zeros, the robot's socket it sends to)."""
    from spikearm import loop

    robot = socket.socket(socket.AF_INET, UDP)
    robot.bind(("127.0.0.1", 0))
    fb = free_port(UDP)
    with socket.socket(socket.AF_INET, UDP) as s:  # one counter packet: the joints at their zeros
        task = loop.JointTask(J1, (0, 1), range_deg=(-20.0, 20.0))
        threading.Timer(0.2, lambda: s.sendto(struct.pack("<4f", *[ENCODER_CENTRE] * 4), ("127.0.0.1", fb))).start()
        tr = transports.UdpTransport(task, "127.0.0.1", robot.getsockname()[1], fb, **kw)
    robot.settimeout(5.0)
    return tr, robot


def test_udp_transport_sends_an_unchanged_reference_again_every_second():
    tr, robot = udp_transport_at_zero()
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
    from spikearm import loop
    from spikearm.scorbot import remote

    from lockstep_robot import LockstepRobot

    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    robot = LockstepRobot(J1, silent_after=silent_after)
    result = remote.run_remote(task, robot, seed=0, mismatch_cv=0.0, paced=False)
    m = result.metrics[0]
    assert result.status == ("no feedback",) and not m.completed
    assert "no feedback" in m.reason and "0.5 s" in m.reason
    assert robot.reads == silent_after  # it ended at the first read that got no answer
    assert len(result.t_s) <= max(0, silent_after - 20)  # no sample after the silence (20+ reads reach the start)


def test_the_udp_loop_sends_references_no_faster_than_the_interval_it_is_given(broker):
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 1, 2, 3), range_deg=(-20.0, 20.0))
    with running_twin(broker) as twin:
        t0 = time.monotonic()
        m = remote.run_udp(task, "127.0.0.1", twin.udp_ref_port, twin.udp_feedback_port, min_interval_s=0.25,
                           seed=0, mismatch_cv=0.0).metrics[0]
        wall = time.monotonic() - t0
        applied = len(twin.udp_applied)
    assert m.completed and m.reached == [0, 1, 2, 3]
    assert 2 <= applied <= wall / 0.25 + 1  # the sender's own spacing: however late they arrive, no more than this
    with pytest.raises(ValueError, match="UDP reference interval 50 ms is faster than the bridge applies a packet"):
        remote.run_udp(task, "127.0.0.1", twin.udp_ref_port, twin.udp_feedback_port, min_interval_s=0.05)


def test_the_udp_interval_is_set_on_the_command_line_and_checked(one_line_error):
    err = one_line_error(["run", "--joint", "J1", "--trajectory", "0,1", "--robot", f"udp://127.0.0.1:{free_port(UDP)}",
                          "--udp-interval-ms", "20"])
    assert "UDP reference interval 20 ms is faster than the bridge applies a packet (68 ms" in err
    err = one_line_error(["run", "--joint", "J1", "--trajectory", "0,1", "--robot", "mqtt://127.0.0.1/EDScorbot",
                          "--udp-interval-ms", "100"])
    assert "--udp-interval-ms paces the UDP link; drop it for mqtt://" in err
    err = one_line_error(["run", "--joint", "J1", "--trajectory", "0,1", "--robot", f"udp://127.0.0.1:{free_port(UDP)}",
                          "--udp-interval-ms", "nan"])
    assert "UDP reference interval nan ms is not a time; give at least 68 ms" in err
    for extra in (["--udp-interval-ms", "100"], ["--dialect", "mocked"]):
        err = one_line_error(["run", "--joint", "J1", "--trajectory", "0,1", *extra])
        assert "--udp-interval-ms, --dialect and --mqtt-ca are for a robot link; add --robot or drop them" in err
    err = one_line_error(["run", "--joint", "J1", "--trajectory", "0,1", "--robot", f"udp://127.0.0.1:{free_port(UDP)}",
                          "--dialect", "mocked"])
    assert "--dialect names an MQTT controller's family; drop it for udp://" in err


def test_an_interval_longer_than_the_resend_period_holds_changes_and_repeats_alike():
    tr, robot = udp_transport_at_zero(min_interval_s=1.5)
    try:
        assert struct.unpack("<4f", robot.recv(64))[0] == 0.0  # the priming packet
        primed = time.monotonic()
        got = None
        while got is None:
            tr.command(30.0)  # a change, at once: held for the interval, not let out by the 1 s resend
            robot.settimeout(0.01)
            try:
                got = (time.monotonic() - primed, struct.unpack("<4f", robot.recv(64))[0])
            except socket.timeout:
                pass
    finally:
        tr.close()
        robot.close()
    assert got[1] == 30.0 and got[0] >= 1.5 - 0.05


def test_a_udp_robot_that_never_answers_is_unreachable_and_nothing_is_sent():
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    with socket.socket(socket.AF_INET, UDP) as robot:  # a robot port that hears, but never streams counters
        robot.bind(("127.0.0.1", 0))
        robot.setblocking(False)
        feedback_port = free_port(UDP)
        with pytest.raises(Unreachable, match=f"no counters from a robot at 127.0.0.1 on this host's UDP port "
                                              f"{feedback_port} within 2 s; nothing sent"):
            remote.run_udp(task, "127.0.0.1", robot.getsockname()[1], feedback_port, seed=0, mismatch_cv=0.0)
        with pytest.raises(BlockingIOError):
            robot.recv(64)  # not one packet came


def test_an_mqtt_robot_with_no_broker_is_unreachable():
    from spikearm import loop
    from spikearm.scorbot import remote

    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    port = free_port()
    with pytest.raises(Unreachable, match=f"no MQTT broker at 127.0.0.1:{port} \\(refused or unreachable\\)"):
        remote.run_mqtt(task, "127.0.0.1", port, "EDScorbot", seed=0, mismatch_cv=0.0)


def test_robot_address():
    with pytest.raises(ValueError, match="use udp://HOST"):
        transports.parse_robot("tcp://robot")
    assert transports.parse_robot("udp://10.0.0.5") == ("udp", "10.0.0.5", 25000)
    assert transports.parse_robot("mqtt://broker:1884/EDScorbot") == ("mqtt", "broker", 1884, "EDScorbot", Access())
    assert transports.parse_robot("mqtts://lab@broker/EDScorbot") == ("mqtt", "broker", 8883, "EDScorbot",
                                                                      Access("lab", True))
    with pytest.raises(ValueError, match=r"mqtt\[s\]://\[USER@\]HOST"):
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


@pytest.mark.parametrize("dialect", list(BEHAVIOURS))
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
    assert result.settings.transport == f"mqtt://127.0.0.1:{broker.port}/EDScorbotSim"
    assert not twin.refused  # not one move sent while another ran
    if twin.dialect.readback == "encoder":  # J1–J4 read from the counters
        j1 = [c[0] for _, c in twin.executed]
        start = int(np.argmin(j1))  # down to the first point's cell, then up one cell per move
        up = np.array(j1[start:])  # mocked_server reads 125 ms after a move, mid-way: the point is asked again
        for centre in (-15.0, -5.0, 5.0, 15.0):  # a read-back in every cell passed
            assert np.min(np.abs(up - centre)) <= DEAD_BAND_DEG
        if twin.behaviour.move_s >= 2:  # read when the arm has stopped: one read-back per cell, in order
            assert up == pytest.approx([-15.0, -5.0, 5.0, 15.0], abs=DEAD_BAND_DEG)
            assert np.all(np.diff(j1[:start + 1]) < 0)
        assert wire.limit_violations == 0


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
