"""Clients of the ED-Scorbot's host interfaces, for the real robot or the twin alike."""

import json
import queue
import socket
import struct
import threading
import time
import uuid

import paho.mqtt.client as mqtt

from . import protocol as P
from .protocol import Signal

UDP_FORMAT = "<4f"


class NoAnswer(TimeoutError):
    """Nothing answered in time: the message says who was asked, where, and what to check."""


class ArmClient:
    """The controller protocol over MQTT: connect, metainfo, move, apply, cancel, watch `moved`.

    The client registers an MQTT will that disconnects it from the arm if it vanishes, so the
    controller stops a trajectory whose owner is gone."""

    def __init__(self, broker=("127.0.0.1", 1883), robot="EDScorbot", client_id=None, timeout_s=5.0):
        self.robot, self.broker, self.timeout_s = robot, tuple(broker), float(timeout_s)
        self.id = client_id or f"spikearm-{uuid.uuid4().hex[:8]}"
        self._answers = queue.Queue()
        self.moved = queue.Queue()
        """Every `moved` message addressed to this client (points reached, refusals), in order."""
        self._position, self._position_t = None, -1e9
        self._position_at = threading.Condition()
        self._connected = threading.Event()
        self._mqtt = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=self.id)
        self._mqtt.will_set(P.commands_topic(robot), P.encode(Signal.ARM_DISCONNECT, self.id), qos=1)
        self._mqtt.on_connect = self._on_connect
        self._mqtt.on_message = self._on_message
        self._mqtt.reconnect_delay_set(0.1, 1.0)

    def open(self):
        self._mqtt.connect_async(*self.broker)
        self._mqtt.loop_start()
        if not self._connected.wait(self.timeout_s):
            self._mqtt.loop_stop()
            raise NoAnswer(f"no MQTT broker at {self.broker[0]}:{self.broker[1]} within {self.timeout_s:g} s; "
                           f"start one (e.g. mosquitto -p {self.broker[1]}) or pass --broker HOST:PORT")
        return self

    def close(self, abrupt=False):
        """Leave; `abrupt=True` drops the connection without a clean MQTT disconnect (the will fires)."""
        if abrupt:
            self._mqtt.loop_stop()
            self._mqtt.socket().close()
        else:
            self._mqtt.disconnect()
            self._mqtt.loop_stop()

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def _on_connect(self, client, userdata, flags, reason, properties):
        client.subscribe([(P.METAINFO_TOPIC, 1), (P.commands_topic(self.robot), 1), (P.moved_topic(self.robot), 1)])
        self._connected.set()

    def _on_message(self, client, userdata, message):
        try:
            if message.topic == P.moved_topic(self.robot):
                msg = json.loads(message.payload)
                if P.client_id(msg) != self.id:
                    return
                if msg.get("state") == P.POSITION:
                    with self._position_at:
                        self._position, self._position_t = msg["content"], time.monotonic()
                        self._position_at.notify_all()
                else:
                    self.moved.put(msg)
                return
            msg = P.decode(message.payload)
        except (ValueError, P.ProtocolError):
            return
        if msg["signal"] == Signal.ARM_METAINFO or (msg["signal"] not in P.REQUESTS and P.client_id(msg) == self.id):
            self._answers.put(msg)

    def _send(self, signal, **fields):
        self._mqtt.publish(P.commands_topic(self.robot) if signal != Signal.ARM_GET_METAINFO else P.METAINFO_TOPIC,
                           P.encode(signal, self.id, False, **fields), qos=1)

    def _await(self, signals, timeout_s=None):
        deadline = time.monotonic() + (timeout_s or self.timeout_s)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise NoAnswer(f"no {'/'.join(s.name for s in signals)} from {self.robot!r} on "
                               f"{self.broker[0]}:{self.broker[1]} within {timeout_s or self.timeout_s:g} s; "
                               f"is its controller (or `spikearm twin --name {self.robot}`) running?")
            try:
                msg = self._answers.get(timeout=left)
            except queue.Empty:
                continue
            if msg["signal"] in signals:
                return msg

    def metainfo(self) -> dict:
        self._send(Signal.ARM_GET_METAINFO)
        return self._await({Signal.ARM_METAINFO})

    def status(self) -> dict:
        self._send(Signal.ARM_CHECK_STATUS)
        return self._await({Signal.ARM_STATUS})

    def connect(self, wait_home_s=None) -> dict:
        """Take the arm; waits for home search when `wait_home_s` is given. Raises if rejected."""
        self._send(Signal.ARM_CONNECT)
        answer = self._await({Signal.ARM_CONNECTED})
        if answer["error"]:
            raise PermissionError(f"{self.robot} refused the connection: {answer.get('reason', 'rejected')}")
        if wait_home_s:
            home = self._await({Signal.ARM_HOME_SEARCHED}, wait_home_s)
            if home["error"]:
                raise RuntimeError(f"{self.robot} home search failed: {home.get('reason')}")
        return answer

    def move(self, point):
        self._send(Signal.ARM_MOVE_TO_POINT, point={"coordinates": list(point)})

    def apply(self, points):
        self._send(Signal.ARM_APPLY_TRAJECTORY, trajectory={"points": [list(p) for p in points]})

    def cancel(self) -> dict:
        self._send(Signal.ARM_CANCEL_TRAJECTORY)
        return self._await({Signal.ARM_CANCELED_TRAJECTORY})

    def disconnect(self) -> dict:
        self._send(Signal.ARM_DISCONNECT)
        return self._await({Signal.ARM_DISCONNECTED})

    def latest_position(self, max_age_s=None) -> list:
        """The newest position report (DSR per joint + 0) if younger than `max_age_s`, else the next
        one within that time; NoAnswer when none comes."""
        age = max_age_s or self.timeout_s
        with self._position_at:
            fresh = lambda: self._position is not None and time.monotonic() - self._position_t < age  # noqa: E731
            if not self._position_at.wait_for(fresh, age):
                raise NoAnswer(f"no position from {self.robot!r} within {age:g} s; "
                               f"does this client own the arm (connect first)?")
            return list(self._position)

    def next_moved(self, timeout_s=None) -> dict:
        try:
            return self.moved.get(timeout=timeout_s or self.timeout_s)
        except queue.Empty:
            raise NoAnswer(f"no moved message from {self.robot!r} within {timeout_s or self.timeout_s:g} s") from None


class UdpLink:
    """The lab's reference link: 4 × float32 DSR to the robot, 4 × float32 counters back."""

    def __init__(self, host="127.0.0.1", ref_port=25000, feedback_port=26000, limits=None, bind_host="0.0.0.0"):
        self.robot = (host, ref_port)
        self.limits = limits
        self._rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._rx.bind((bind_host, feedback_port))
        self._tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, dsr):
        """Send 4 references (DSR); a value outside the joint's limits raises, and nothing is sent."""
        dsr = [float(v) for v in dsr]
        if len(dsr) != 4:
            raise ValueError(f"the UDP link carries 4 joint references, got {len(dsr)}")
        if self.limits:
            for k, ((lo, hi), v) in enumerate(zip(self.limits, dsr)):
                if not lo <= v <= hi:
                    raise ValueError(f"joint {k + 1} reference {v:g} DSR is outside its limits [{lo}, {hi}]; not sent")
        self._tx.sendto(struct.pack(UDP_FORMAT, *dsr), self.robot)

    def receive(self, timeout_s=0.5):
        """The latest counters (4 floats), draining older packets; NoAnswer after `timeout_s` of silence."""
        self._rx.settimeout(timeout_s)
        try:
            data, _ = self._rx.recvfrom(64)
        except socket.timeout:
            raise NoAnswer(f"no feedback from {self.robot[0]} on UDP port {self._rx.getsockname()[1]} "
                           f"within {timeout_s:g} s; is the robot streaming to this host?") from None
        self._rx.setblocking(False)
        try:
            while True:
                data, _ = self._rx.recvfrom(64)
        except (BlockingIOError, socket.timeout):
            pass
        return list(struct.unpack(UDP_FORMAT, data)) if len(data) == struct.calcsize(UDP_FORMAT) else None

    def close(self):
        self._rx.close()
        self._tx.close()
