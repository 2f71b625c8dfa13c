"""Digital twin of the ED-Scorbot controller: both host interfaces, backed by the simulated arm.

MQTT (controller protocol, `protocol.py`) and UDP (4 × float32 DSR references in on
`udp_ref_port`, 4 × float32 encoder counters out every 10 ms to `feedback_host` — or whoever
last sent references — on `udp_feedback_port`), paced to
wall-clock time. It enforces what the real controller does — one owner at a time, DSR limits,
home search before motion, `error: true` on anything refused — and never stops serving on a bad
message. Replies carry a `reason` text when refused (a twin extension).
"""

import collections
import socket
import struct
import threading
import time

import numpy as np
import paho.mqtt.client as mqtt

from ..robot import joints as J
from ..robot import model as M
from . import protocol as P
from .protocol import Signal

UDP_JOINTS = ("J1", "J2", "J3", "J4")
"""The joints the UDP link carries (4 × float32 each way)."""
UDP_FORMAT = "<4f"
TICK_S = 0.01
"""Wall-clock pacing: the arm advances in 10 ms ticks of 0.1 ms steps."""
ARRIVED_DSR = 3.0
"""A point counts as reached when every joint is within this many DSR units of it and slow."""
MOVE_TIMEOUT_S = 20.0


class Twin:
    """A simulated ED-Scorbot serving the MQTT protocol on `broker` and the UDP link."""

    def __init__(self, broker=("127.0.0.1", 1883), name="EDScorbotSim", udp_ref_port=25000,
                 udp_feedback_port=26000, udp_host="127.0.0.1", home_s=2.0, joints=tuple(J.JOINTS),
                 feedback_host="127.0.0.1"):
        self.name, self.broker = name, broker
        self.joints = [J.joint(n) for n in joints]
        self.limits = [(j.dsr_min, j.dsr_max) for j in self.joints]
        self.home_s = float(home_s)
        self.udp_ref_port, self.udp_feedback_port, self.udp_host = udp_ref_port, udp_feedback_port, udp_host
        self._p = M.parameters(self.joints)
        self._s = M.initial_state(len(self.joints))
        self._refs = np.zeros(len(self.joints))
        self._lock = threading.Lock()
        self._jobs = collections.deque()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.owner = None
        self.homed = False
        self.executed = []  # (client, point) of every point the arm settled on, in order
        self.rejected_udp = 0
        self.feedback_host = feedback_host
        self._udp_peer, self._udp_last = None, -np.inf
        self._stream_index = 0
        self._ticks = 0
        self._cancel = threading.Event()
        self._mqtt = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"{name}-controller")
        self._mqtt.on_connect = self._on_connect
        self._mqtt.on_message = self._on_message
        self._mqtt.reconnect_delay_set(0.1, 1.0)
        self._threads = []

    # ----- life cycle
    def start(self):
        self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._udp.bind((self.udp_host, self.udp_ref_port))
        self._udp.settimeout(0.1)
        self._out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._mqtt.connect_async(*self.broker)
        self._mqtt.loop_start()
        for target in (self._physics, self._executor, self._udp_receiver):
            th = threading.Thread(target=target, daemon=True, name=f"twin-{target.__name__}")
            th.start()
            self._threads.append(th)
        return self

    def stop(self):
        self._stop.set()
        self._wake.set()
        for th in self._threads:
            th.join(2.0)
        self._mqtt.loop_stop()
        self._mqtt.disconnect()
        self._udp.close()
        self._out.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def serve_forever(self):
        try:
            while not self._stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    # ----- state
    def positions_dsr(self) -> np.ndarray:
        """Where each joint is, in DSR units: the reference its encoder count is the steady state of."""
        return (self.counts() - J.ENCODER_CENTRE) / np.array([j.counts_per_dsr for j in self.joints])

    def counts(self) -> np.ndarray:
        with self._lock:
            return np.array([M.encoder_count(self._p, self._s, k) for k in range(len(self.joints))])

    # ----- MQTT
    def _on_connect(self, client, userdata, flags, reason, properties):
        client.subscribe([(P.METAINFO_TOPIC, 1), (P.commands_topic(self.name), 1)])

    def _publish(self, topic, payload):
        self._mqtt.publish(topic, payload, qos=1)

    def _reply(self, signal, cid, error=False, reason=None, **fields):
        extra = {"reason": reason} if reason else {}
        self._publish(P.commands_topic(self.name), P.encode(signal, cid, error, **fields, **extra))

    def _refuse_motion(self, cid, reason):
        self._publish(P.moved_topic(self.name), P.encode_moved(cid, None, True, reason))

    def _on_message(self, client, userdata, message):
        try:
            msg = P.decode(message.payload)
        except P.ProtocolError as err:
            self._reply(Signal.ARM_STATUS, None, True, f"refused message on {message.topic}: {err}")
            return
        try:
            self._handle(message.topic, msg)
        except P.ProtocolError as err:
            self._answer_error(msg, str(err))
        except Exception as err:  # never stop serving
            self._answer_error(msg, f"internal error: {type(err).__name__}: {err}")

    def _answer_error(self, msg, reason):
        sig, cid = msg["signal"], P.client_id(msg)
        if sig in (Signal.ARM_MOVE_TO_POINT, Signal.ARM_APPLY_TRAJECTORY):
            self._refuse_motion(cid, reason)
        else:
            answer = {Signal.ARM_CONNECT: Signal.ARM_CONNECTED, Signal.ARM_DISCONNECT: Signal.ARM_DISCONNECTED,
                      Signal.ARM_CANCEL_TRAJECTORY: Signal.ARM_CANCELED_TRAJECTORY}.get(sig, Signal.ARM_STATUS)
            self._reply(answer, cid, True, reason)

    def _handle(self, topic, msg):
        sig, cid = msg["signal"], P.client_id(msg)
        if sig not in P.REQUESTS:
            return  # our own answers (and other controllers') come back on the same topics
        if sig == Signal.ARM_GET_METAINFO:
            self._publish(P.METAINFO_TOPIC, P.encode(Signal.ARM_METAINFO, None, False, name=self.name,
                                                     joints=[{"minimum": lo, "maximum": hi} for lo, hi in self.limits]))
            return
        if topic != P.commands_topic(self.name):
            raise P.ProtocolError(f"signal {sig.name} belongs on {P.commands_topic(self.name)}")
        if cid is None:
            raise P.ProtocolError("a command needs client: {id}")
        with self._lock:
            owner, homed = self.owner, self.homed
        if sig == Signal.ARM_CHECK_STATUS:
            self._reply(Signal.ARM_STATUS, cid, False, status={"owner": owner, "homed": homed,
                                                              "busy": bool(self._jobs)})
        elif sig == Signal.ARM_CONNECT:
            if owner not in (None, cid):
                raise P.ProtocolError(f"rejected: the arm is owned by {owner!r}")
            with self._lock:
                self.owner = cid
            self._reply(Signal.ARM_CONNECTED, cid)
            if not homed:
                self._queue(("home", cid))
        elif owner != cid:
            raise P.ProtocolError(f"client {cid!r} does not own the arm (owner: {owner!r}); send ARM_CONNECT first")
        elif sig == Signal.ARM_DISCONNECT:
            self._cancel_jobs()
            with self._lock:
                self.owner = None
            self._reply(Signal.ARM_DISCONNECTED, cid)
        elif sig == Signal.ARM_CANCEL_TRAJECTORY:
            self._cancel_jobs()
            self._reply(Signal.ARM_CANCELED_TRAJECTORY, cid)
        else:
            if not homed:
                raise P.ProtocolError("the arm is searching home; wait for ARM_HOME_SEARCHED")
            if sig == Signal.ARM_MOVE_TO_POINT:
                points = [P.check_point(msg.get("point"), self.limits)]
            else:
                traj = msg.get("trajectory")
                raw = traj.get("points") if isinstance(traj, dict) else None
                if not isinstance(raw, list) or not raw:
                    raise P.ProtocolError("trajectory must be {points: [point, ...]} with at least one point")
                points = [P.check_point(p, self.limits) for p in raw]  # all or nothing
            if sig == Signal.ARM_MOVE_TO_POINT:
                self._cancel_jobs()  # go there now: a move replaces whatever was under way
            for p in points:
                self._queue(("point", cid, p))

    # ----- motion
    def _queue(self, job):
        self._jobs.append(job)
        self._wake.set()

    def _cancel_jobs(self):
        self._jobs.clear()
        self._cancel.set()
        self._wake.set()

    def _executor(self):
        last = None
        while not self._stop.is_set():
            if not self._jobs:
                self._wake.wait(0.1)
                self._wake.clear()
                continue
            job = self._jobs.popleft()
            self._cancel.clear()
            target = np.zeros(len(self.joints)) if job[0] == "home" else np.array(job[2][:-1])
            with self._lock:
                self._refs[:] = target
            reached = self._wait_until(target, MOVE_TIMEOUT_S, self.home_s if job[0] == "home" else 0.0)
            if job[0] == "home":
                with self._lock:
                    self.homed = reached
                self._reply(Signal.ARM_HOME_SEARCHED, job[1], not reached,
                            None if reached else "home not reached in time")
                last = target
                continue
            if not reached:  # cancelled (or stuck): stop on the last point reached
                with self._lock:
                    self._refs[:] = last if last is not None else self.positions_dsr()
                continue
            point = job[2]
            with self._lock:
                self.executed.append((job[1], point))
            self._publish(P.moved_topic(self.name), P.encode_moved(job[1], point))
            last = target
            if self._cancel.wait(point[-1]):
                continue

    def _wait_until(self, target, timeout_s, at_least_s):
        start = time.monotonic()
        while not self._stop.is_set():
            if self._cancel.is_set():
                return False
            now = time.monotonic()
            if now - start > timeout_s:
                return False
            with self._lock:
                omega = np.abs(np.rad2deg(self._s.omega_rad_s))
            near = np.all(np.abs(self.positions_dsr() - target) <= ARRIVED_DSR) and np.all(omega < J.STOP_SPEED_DEG_S)
            if near and now - start >= at_least_s:
                return True
            time.sleep(0.005)
        return False

    def _physics(self):
        n = int(round(TICK_S / M.PHYSICS_DT_S))
        k = len(self.joints)
        th, vo, ds = np.zeros((n, k)), np.zeros((n, k)), np.zeros((n, k))
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                refs = np.tile(self._refs, (n, 1))
                M.advance(self._p, self._s, refs, n, M.PHYSICS_DT_S, th, vo, ds)
            self._stream()
            self._ticks += 1
            if self._ticks % 5 == 0:
                self._report_position()
            next_t += TICK_S
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()  # behind: do not try to catch up in a burst

    def _report_position(self):
        """Every 50 ms while the arm is owned and homed: where it is, on `moved`."""
        with self._lock:
            owner, homed = self.owner, self.homed
        if owner is not None and homed:
            here = [float(v) for v in np.round(self.positions_dsr(), 2)] + [0.0]
            self._mqtt.publish(P.moved_topic(self.name), P.encode_moved(owner, here, state=P.POSITION), qos=0)

    # ----- UDP
    def _udp_receiver(self):
        names = [j.name for j in self.joints]
        idx = [names.index(n) for n in UDP_JOINTS]
        while not self._stop.is_set():
            try:
                data, peer = self._udp.recvfrom(64)
            except (socket.timeout, OSError):
                continue
            if len(data) != struct.calcsize(UDP_FORMAT):
                self.rejected_udp += 1
                continue
            refs = struct.unpack(UDP_FORMAT, data)
            ok = all(np.isfinite(v) and self.limits[i][0] <= v <= self.limits[i][1] for i, v in zip(idx, refs))
            if not ok or self._jobs:
                self.rejected_udp += 1  # out of limits, or an MQTT trajectory owns the arm now
                continue
            with self._lock:
                self._refs[idx] = refs
                self._udp_peer, self._udp_last = peer[0], time.monotonic()

    def _stream(self):
        """Counters to the host every tick (UDP); while references arrive, also on MQTT every 5th."""
        counts = self.counts()
        names = [j.name for j in self.joints]
        udp = [counts[names.index(n)] for n in UDP_JOINTS]
        try:
            self._out.sendto(struct.pack(UDP_FORMAT, *udp), (self._udp_peer or self.feedback_host, self.udp_feedback_port))
        except OSError:
            pass
        if self._udp_peer is None:
            return
        if time.monotonic() - self._udp_last > 1.0:  # the reference stream ended
            self._publish(P.TRAJECTORY_TOPIC, str([-1] * 8).encode())
            self._udp_peer = None
            return
        self._stream_index += 1
        if self._stream_index % 5 == 0:
            six = [float(c) for c in counts[:6]]
            self._publish(P.TRAJECTORY_TOPIC, str(six + [int(time.time() * 1e6), self._stream_index]).encode())
