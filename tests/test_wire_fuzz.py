"""Hostile input on the wire: the twin and the clients each get hundreds of malformed messages,
generated from tables (message templates × every place in them × bad values, raw payloads, UDP
packets of every wrong size and value). Each is ignored or refused as the dialect and extras say,
the process keeps serving, memory stays bounded, and nothing from a non-owner moves the arm."""

import json
import math
import random
import socket
import struct
import threading
import tracemalloc
from collections import Counter

import paho.mqtt.client as mqtt
import pytest

from spikearm.robot.joints import ENCODER_CENTRE, JOINTS
from spikearm.scorbot import protocol as P
from spikearm.scorbot import transports
from spikearm.scorbot.client import COUNTER_MAX, QUEUE_LIMIT, ArmClient, UdpLink
from spikearm.scorbot.protocol import Signal
from spikearm.scorbot.twin import BEHAVIOURS

import test_scorbot
from test_scorbot import client, running_twin
from wire import free_port, wait_for

broker = test_scorbot.broker  # the fixture
ROBOT = "EDScorbotSim"
UDP = socket.SOCK_DGRAM
MB = 2 ** 20
DELETE = object()
BAD = {"null": None, "bool": True, "string": "12", "list": [], "object": {}, "nan": math.nan, "inf": math.inf,
       "-inf": -math.inf, "huge": 1e308, "-huge": -1e308, "bigint": 10 ** 400, "1MB": "x" * MB, "missing": DELETE}
"""Values put in every place of a template: wrong types, non-finite and huge numbers, 1 MB, absent."""
PAYLOADS = {"empty": b"", "not JSON": b"{not json", "truncated": P.encode(Signal.ARM_CONNECT, "x")[:9],
            "not UTF-8": b"\xff\xfe\x00{", "number": b"42", "string": b'"move"', "null": b"null", "list": b"[7]",
            "trailing garbage": P.encode(Signal.ARM_CONNECT, "x") + b"}}", "nested 1MB": b"[" * MB,
            "1MB of spaces": b" " * MB + b"{", "1MB of bytes": random.Random(0).randbytes(MB),
            "no signal": b'{"client": {"id": "x"}}'}
"""Payloads that are not a message at all."""
SIGNALS = {**{k: v for k, v in BAD.items() if v is not DELETE}, "zero": 0, "14": 14, "-1": -1, "2^64": 2 ** 64,
           "7.5": 7.5, "'7'": "7"}
"""Values of `signal` that name no signal."""


def places(node, at=()):
    """Every place in a JSON template (dict entries and list items), outermost first."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        yield at + (key,)
        yield from places(value, at + (key,))


def put(template, place, value):
    """A deep copy of `template` with `value` at `place` (DELETE: without it)."""
    msg = json.loads(json.dumps(template))
    node = msg
    for key in place[:-1]:
        node = node[key]
    if value is DELETE:
        del node[place[-1]]
    else:
        node[place[-1]] = value
    return msg


def mutations(template, under=(), skip=(), bad=BAD, keep_lengths=False):
    """(place and bad value, message) for every place of `template` under `under` and not under
    one of `skip`, each `bad` value in turn (`keep_lengths`: no list item left out)."""
    for place in places(template):
        if place[:len(under)] != under or any(place[:len(s)] == s for s in skip):
            continue
        for name, value in bad.items():
            if not (keep_lengths and value is DELETE and isinstance(place[-1], int)):
                yield f"{'.'.join(map(str, place))}={name}", put(template, place, value)


def payload(msg) -> bytes:
    return json.dumps(msg).encode()  # NaN and Infinity as Python writes them: what a careless sender sends


# ----- the twin
def requests(cid):
    point = {"coordinates": [-10.0, 5.0, 0.0, 0.0, 0.0, 0.0, 100.0]}
    return {"connect": {"signal": 5, "client": {"id": cid}},
            "move": {"signal": 7, "client": {"id": cid}, "point": point},
            "apply": {"signal": 8, "client": {"id": cid}, "trajectory": {"points": [point, point]}},
            "cancel": {"signal": 9, "client": {"id": cid}},
            "disconnect": {"signal": 11, "client": {"id": cid}}}


def twin_cases():
    """(kind, topic, payload, expected) with expected "ignored" (no answer) or "refused"."""
    commands = P.commands_topic(ROBOT)
    for topic in (commands, P.METAINFO_TOPIC):
        for name, raw in PAYLOADS.items():
            yield "not a message", f"{topic}: {name}", topic, raw, "ignored"
        for name, sig in SIGNALS.items():
            yield ("unknown signal", f"{topic}: signal={name}", topic,
                   payload({"signal": sig, "client": {"id": "x"}}), "ignored")
    for sig in map(Signal, sorted(ANSWERS)):
        yield "an answer, not a request", sig.name, commands, P.encode(sig, "spoof"), "ignored"
    owner = requests("owner")
    for what, under in (("move", ("point",)), ("apply", ("trajectory",))):  # apply: its first point good
        keep = what == "apply"  # a trajectory short of a point is still one
        for name, msg in mutations(owner[what], under, skip=[("trajectory", "points", 0)], keep_lengths=keep):
            yield "the owner's malformed point", f"{what} {name}", commands, payload(msg), "refused"
    for n in (0, 5, 8, 100_000):
        msg = put(owner["move"], ("point", "coordinates"), [0.0] * n)
        yield "the owner's malformed point", f"move with {n} values", commands, payload(msg), "refused"
    for what, template in requests("intruder").items():  # refused for who sends them, whatever they hold
        yield "a non-owner's request", what, commands, payload(template), "refused"
        for name, msg in mutations(template, skip=[("point",), ("trajectory",)]):
            expected = "ignored" if name.startswith("signal=") else "refused"
            yield "a non-owner's request", f"{what} {name}", commands, payload(msg), expected


ANSWERS = {int(s) for s in set(Signal) - P.REQUESTS}


class Spy:
    """A raw MQTT client on the robot's topics: publishes hostile messages, records the requests
    (signal, client) and the answers (topic, signal or None, client, error) that pass, in short."""

    def __init__(self, broker):
        self.answers, self.requests, self.seen = [], [], threading.Event()
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
        self.c.on_message = self._on_message
        self.c.on_subscribe = lambda *a: self.seen.set()
        self.c.connect(*broker.address)
        self.c.subscribe([(P.METAINFO_TOPIC, 1), (P.commands_topic(ROBOT), 1), (P.moved_topic(ROBOT), 1)])
        self.c.loop_start()
        assert self.seen.wait(10), "the spy's subscription"

    def _on_message(self, client, userdata, m):
        try:
            msg = P.parse(m.payload)
        except P.ProtocolError:
            return
        if not isinstance(msg, dict):
            return
        sig, cid = msg.get("signal"), P.client_id(msg)
        sig = sig if isinstance(sig, int) and not isinstance(sig, bool) and sig in set(Signal) else None
        if m.topic == P.moved_topic(ROBOT) or (sig in ANSWERS and cid != "spoof"):
            error = msg.get("error", msg.get("errorState")) is True
            self.answers.append((m.topic, sig if sig in ANSWERS else None, cid, error))
        elif sig is not None:
            self.requests.append((sig, cid))

    def publish(self, topic, data):
        self.c.publish(topic, data, qos=1).wait_for_publish(10)

    def close(self):
        self.c.disconnect()
        self.c.loop_stop()


def settle(spy, twin, k, replies):
    """Wait until the twin has dealt with everything published so far: two requests it refuses
    (answered on `commands` and on `moved`) sent last; with `replies`, until their answers are back."""
    spy.publish(P.commands_topic(ROBOT), P.encode(Signal.ARM_CONNECT, f"sentinel-{k}"))
    spy.publish(P.commands_topic(ROBOT), P.encode(Signal.ARM_MOVE_TO_POINT, f"sentinel-{k}", point={}))
    wait_for(lambda: any(r[:2] == ("ARM_MOVE_TO_POINT", f"sentinel-{k}") for r in twin.refused), 60, "the sentinel")
    if replies:
        wait_for(lambda: sum(cid == f"sentinel-{k}" for _, _, cid, _ in spy.answers) == 2, 60, "the sentinel's answers")


@pytest.mark.parametrize("extras,dialect", [((), "servitization"), (("error-replies",), "servitization"),
                                            (("error-replies",), "java")], ids=["silent", "error-replies", "java"])
def test_the_twin_ignores_or_refuses_every_hostile_message_and_the_arm_stays(broker, extras, dialect):
    replies = "error-replies" in extras
    homes = BEHAVIOURS[dialect].homes_on_disconnect
    with running_twin(broker, extras=extras, dialect=dialect) as twin, client(broker, "owner") as owner:
        owner.metainfo()
        owner.connect(wait_home_s=20)
        owner.move([-10.0, 0, 0, 0, 0, 0])
        owner.next_moved(30)
        refs, executed = twin.references_dsr(), list(twin.executed)
        spy = Spy(broker)
        try:
            cases = list(twin_cases())
            tracemalloc.start()
            before = tracemalloc.get_traced_memory()[0]
            table, sent = {}, Counter()
            for k, kind in enumerate(dict.fromkeys(c[0] for c in cases)):
                first = len(spy.answers)
                mine = [c for c in cases if c[0] == kind]
                for _, _, topic, data, _ in mine:
                    spy.publish(topic, data)
                settle(spy, twin, k, replies)
                if homes and kind == "a non-owner's request":  # Servitization homes on anyone's disconnect
                    wait_for(lambda: twin.homed, 60, "the home search")
                    refs[:4] = 0
                got = [a for a in spy.answers[first:] if not (a[2] or "").startswith("sentinel")
                       and not (homes and a[1] == Signal.ARM_HOME_SEARCHED)]  # ... and tells the owner
                table[kind] = (len(mine), Counter(e for *_, e in mine), Counter(
                    "error" if error else Signal(sig).name if sig else "moved" for _, sig, _, error in got))
                sent.update(e for *_, e in mine)
                assert twin.references_dsr().tolist() == refs.tolist() and list(twin.executed) == executed, kind
            grown = tracemalloc.get_traced_memory()[0] - before
            tracemalloc.stop()
        finally:
            spy.close()
        print(f"\ntwin ({dialect}, {', '.join(extras) or 'silent'}): kind: cases, expected, answers")
        for kind, row in table.items():
            print(f"  {kind}: {row[0]}, {dict(row[1])}, {dict(row[2])}")
        for kind, (n, expected, answers) in table.items():
            assert answers == (Counter({"error": expected["refused"]}) if replies and expected["refused"]
                               else Counter()), kind
        assert sum(sent.values()) >= 100 and sent["refused"] >= 100
        assert grown < 16 * MB, f"the twin kept {grown / MB:.0f} MB of what it refused"
        assert len(twin.refused) <= 1000
        # the owner's refused points came back to it as error replies (or not at all), and nothing else
        reports = list(transports.iter_queue(owner.moved))
        assert all(r["error"] and r["coordinates"] is None for r in reports)
        assert len(reports) == (table["the owner's malformed point"][0] if replies else 0)
        before = twin.angles_deg()[0]
        owner.move([-5.0, 0, 0, 0, 0, 0])  # still serving: a good request is answered
        moved = owner.next_moved(30)
        j1, dia = JOINTS["J1"], twin.dialect
        assert not moved["error"]
        if dia.readback == "command":  # the point echoed
            assert moved["coordinates"][0] == -5.0
        else:  # read from the counter: where the arm is, on its way to the reading at the target
            on_target = P.reported_deg(ENCODER_CENTRE + P.to_ref(-5.0, j1, dia) * j1.counts_per_dsr, j1)
            assert moved["coordinates"][0] == pytest.approx(twin.angles_deg()[0], abs=0.5)
            assert abs(moved["coordinates"][0] - on_target) < 0.8 * abs(before - on_target)
        assert twin.references_dsr()[0] == P.to_ref(-5.0, j1, dia)
        with client(broker) as other:
            assert other.metainfo()["name"] == ROBOT


def udp_cases(lo_hi, good, sizes=(65, 100, 256, 1000, 1472, 9000, 65507)):
    """(name, datagram) of every wrong size up to 64 bytes and `sizes`, and of every value out of
    range (`lo_hi`) at every position of an otherwise `good` packet."""
    rng = random.Random(0)
    for n in [*range(16), *range(17, 65), *sizes]:
        yield f"{n} bytes", rng.randbytes(n)
    for k, (lo, hi) in enumerate(lo_hi):
        for name, v in {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "1e30": 1e30, "-1e30": -1e30,
                        "float32 max": 3.4e38, "float32 min": -3.4e38, "below": lo - 1, "above": hi + 1}.items():
            values = [good] * 4
            values[k] = v
            yield f"value {k} {name}", struct.pack("<4f", *values)


def test_the_twin_bridge_applies_no_hostile_packet_and_none_while_an_mqtt_client_owns_the_arm(broker):
    limits = [(JOINTS[n].dsr_min, JOINTS[n].dsr_max) for n in ("J1", "J2", "J3", "J4")]
    with running_twin(broker) as twin, socket.socket(socket.AF_INET, UDP) as tx:
        tx.bind(("127.0.0.1", 0))
        to = ("127.0.0.1", twin.udp_ref_port)
        tx.sendto(struct.pack("<4f", 0, 0, 0, 0), to)  # the bridge's first packet: dropped
        cases = list(udp_cases(limits, 0.0))
        for k, (_, data) in enumerate(cases):  # one at a time: none lost to a full socket buffer
            tx.sendto(data, to)
            wait_for(lambda: twin.rejected_udp == k + 1, 60, "the hostile packet rejected")
        assert len(cases) >= 100 and not twin.udp_applied and not twin.references_dsr().any()
        tx.sendto(struct.pack("<4f", 20.5, -3, 0, 0), to)  # still serving
        wait_for(lambda: twin.udp_applied, 30, "the good packet applied")
        assert list(twin.udp_applied)[0][1] == [20, -3, 0, 0]
        with client(broker, "owner") as owner:
            owner.metainfo()
            owner.connect(wait_home_s=20)
            for k in range(20):  # good packets, but an MQTT client owns the arm now
                tx.sendto(struct.pack("<4f", 30 + k, 0, 0, 0), to)
                wait_for(lambda: twin.rejected_udp == len(cases) + k + 1, 60, "the owner's arm left alone")
            assert len(twin.udp_applied) == 1 and not twin.references_dsr().any()
        assert twin.from_controller(("127.0.0.1", 50000)) and not twin.from_controller(("10.9.8.7", 50000))


# ----- the clients
def answers(cid):
    joints = [{"name": f"J{k}", "minimum": -90.0, "maximum": 90.0} for k in range(1, 7)]
    return {"metainfo": {"signal": 2, "name": ROBOT, "joints": joints},
            "connected": {"signal": 6, "client": {"id": cid}, "error": False},
            "moved": {"client": {"id": cid}, "error": False, "content": {"coordinates": [1.0, 2, 3, 4, 5, 6]}}}


CLIENT_BAD = {k: v for k, v in BAD.items() if k not in ("huge", "-huge")}
"""A huge finite number is still a number: a client takes it (the twin refuses it, out of limits)."""


def client_cases(cid):
    """(kind, topic, payload) of answers the client must not take: each template spoiled in every
    place, its error flag not a boolean, and payloads that are no message, on the template's topic."""
    topics = {"metainfo": P.METAINFO_TOPIC, "connected": P.commands_topic(ROBOT), "moved": P.moved_topic(ROBOT)}
    for kind, template in answers(cid).items():
        for name, raw in PAYLOADS.items():
            yield kind, topics[kind], raw
        # a missing flag is no error; names are free; J5, J6 of a read-back may be anything
        # (Servitization leaves them unset)
        skip = ([("error",)] + [("joints", k, "name") for k in range(6)]
                + [("content", "coordinates", k) for k in (4, 5)])
        for name, msg in mutations(template, skip=skip, bad=CLIENT_BAD, keep_lengths=True):
            yield kind, topics[kind], payload(msg)
        if "error" in template:
            for value in CLIENT_BAD.values():
                if not isinstance(value, bool) and value is not DELETE:
                    yield kind, topics[kind], payload(put(template, ("error",), value))


def test_the_arm_client_takes_no_hostile_answer_and_keeps_its_queues_bounded(broker):
    # no twin: the spy plays the controller, its spoiled answers arriving while the client waits
    spy = Spy(broker)
    c = ArmClient(broker.address, ROBOT, "victim", timeout_s=60, dialect="servitization").open()
    good = answers("victim")
    sentinel = {"connected": {**good["connected"], "sentinel": True},
                "metainfo": {**good["metainfo"], "sentinel": True},
                "moved": put(good["moved"], ("content", "coordinates"), [7.0] * 6)}
    cases = list(client_cases("victim"))
    got = {}

    def asking(what, signal, topics):
        """Call `what` while every hostile answer on `topics` arrives, then the sentinel; its answer."""
        waiter = threading.Thread(target=lambda: got.update(answer=what()))
        seen = len(spy.requests)
        waiter.start()
        wait_for(lambda: (int(signal), "victim") in spy.requests[seen:], 30, f"the client's {signal.name}")
        for kind, topic, data in cases:
            if kind in topics:
                spy.publish(topic, data)
        for kind in topics:
            spy.publish({"metainfo": P.METAINFO_TOPIC, "moved": P.moved_topic(ROBOT)}.get(
                kind, P.commands_topic(ROBOT)), payload(sentinel[kind]))
        waiter.join(60)
        return got.pop("answer")

    try:
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        assert asking(c.connect, Signal.ARM_CONNECT, ("connected", "moved")).get("sentinel")  # the first it took
        assert c.next_moved(30)["coordinates"] == [7.0] * 6 and c.moved.empty()  # no spoiled moved taken
        assert asking(c.metainfo, Signal.ARM_GET_METAINFO, ("metainfo",)).get("sentinel")
        for _ in range(QUEUE_LIMIT + 500):  # good replies nobody reads: kept up to the limit, the newest
            spy.publish(P.moved_topic(ROBOT), payload(good["moved"]))
        spy.publish(P.moved_topic(ROBOT), payload(sentinel["moved"]))
        wait_for(lambda: c.moved.qsize() and c.moved.queue[-1]["coordinates"] == [7.0] * 6, 60, "the replies taken")
        assert c.moved.qsize() == QUEUE_LIMIT
        grown = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
    finally:
        c.close()
        spy.close()
    kinds = Counter(k for k, *_ in cases)
    print(f"\nArmClient: hostile answers {dict(kinds)}, none taken")
    assert sum(kinds.values()) >= 100 and min(kinds.values()) >= 30
    assert grown < 16 * MB, f"the client kept {grown / MB:.0f} MB"


def test_the_udp_link_takes_counters_only_from_the_robot_and_refuses_bad_references():
    with socket.socket(socket.AF_INET, UDP) as robot, socket.socket(socket.AF_INET, UDP) as other:
        robot.bind(("127.0.0.1", 0))
        other.bind(("127.0.0.1", 0))
        fb = free_port(UDP)
        link = UdpLink("127.0.0.1", robot.getsockname()[1], fb, limits=[(-450, 500)] * 4,
                       feedback_source_port=robot.getsockname()[1])
        try:
            good = struct.pack("<4f", ENCODER_CENTRE + 10, ENCODER_CENTRE, ENCODER_CENTRE, ENCODER_CENTRE)
            cases = list(udp_cases([(0, COUNTER_MAX)] * 4, ENCODER_CENTRE, sizes=(65, 100, 256, 1000, 1472)))
            for _, data in cases:
                robot.sendto(data, ("127.0.0.1", fb))
            for _ in range(20):  # good counters, from another port of the robot's host
                other.sendto(struct.pack("<4f", 1, 2, 3, 4), ("127.0.0.1", fb))
            robot.sendto(good, ("127.0.0.1", fb))
            assert link.latest(5.0) == [ENCODER_CENTRE + 10, ENCODER_CENTRE, ENCODER_CENTRE, ENCODER_CENTRE]
            assert link.ignored == len(cases) + 20 and len(cases) >= 100
            assert link.from_robot(("127.0.0.1", robot.getsockname()[1]))
            assert not link.from_robot(("10.9.8.7", robot.getsockname()[1]))  # another host
            bad_refs = [[v, 0, 0, 0] for v in (math.nan, math.inf, -math.inf, 1e30, "12", None, [], True, 1.5, 501)]
            for refs in bad_refs:
                with pytest.raises(ValueError, match="joint 1 reference .* (not a whole DSR value|outside its limits)"):
                    link.send(refs)
            robot.settimeout(0.2)
            with pytest.raises(socket.timeout):
                robot.recv(64)  # nothing went out
        finally:
            link.close()
    anyport = UdpLink("127.0.0.1", free_port(UDP), free_port(UDP))
    try:
        assert anyport.from_robot(("127.0.0.1", 40000)) and not anyport.from_robot(("127.0.0.2", 40000))
    finally:
        anyport.close()


def test_the_mqtt_transport_ignores_moved_replies_that_are_not_a_position(broker):
    from spikearm import loop

    task = loop.JointTask(JOINTS["J1"], (0, 1), range_deg=(-20.0, 20.0))
    with running_twin(broker) as twin:
        tr = transports.MqttTransport(task, *broker.address, ROBOT)
        spy = Spy(broker)
        try:
            for n in (1, 3, 5, 8, 9, 100):  # the client takes those with J1–J4; the transport none
                spy.publish(P.moved_topic(ROBOT), payload({"client": {"id": tr.client.id}, "error": False,
                                                          "content": {"coordinates": [50.0] * n}}))
            wait_for(lambda: tr.client.moved.qsize() == 4, 30, "the spoofed replies")
            assert tr.angle_deg(1.0) == 0.0 and tr.client.moved.empty()
        finally:
            spy.close()
            tr.close()
        assert not twin.executed
