"""Clients of the ED-Scorbot's host interfaces, for the real robot or the twin alike."""

import os
import queue
import socket
import ssl
import struct
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import paho.mqtt.client as mqtt

from ..progress import log
from ..robot import joints as J
from . import protocol as P
from .protocol import Signal

UDP_FORMAT = "<4f"
QUEUE_LIMIT = 1000
"""How many answers and `moved` replies a client keeps unread; beyond, the oldest go."""
COUNTER_MAX = 2 * J.ENCODER_CENTRE - 1
"""The 16-bit encoder counters' top value; counters outside [0, COUNTER_MAX] are not positions."""


class NoAnswer(TimeoutError):
    """Nothing answered in time: the message says who was asked, where, and what to check."""


class Untrusted(ValueError):
    """A TLS broker whose certificate this client does not trust: the message names the check that failed."""


class Refused(RuntimeError):
    """The controller answered a request with its error flag (twins with error replies)."""


class Unreachable(NoAnswer):
    """A link could not be opened (no broker there, no robot streaming): nothing was sent; the
    message says what was tried at which address and how to fix it."""


class PortTaken(RuntimeError):
    """A local port this host must listen on is in use; the message names it and how to change it."""


def bind(sock: socket.socket, address: tuple, option: str):
    """Bind `sock` to `address` (host, port), or PortTaken naming the port and `option`, which changes it."""
    try:
        sock.bind(address)
    except OSError as err:
        sock.close()
        raise PortTaken(f"UDP port {address[1]} on {address[0]} is not free ({err.strerror}): stop what uses it "
                        f"(another twin, bridge or run?) or pick another port with {option}") from None


def put_newest(q: queue.Queue, item):
    """Put `item` on bounded queue `q`, dropping the oldest entries to make room."""
    while True:
        try:
            return q.put_nowait(item)
        except queue.Full:
            try:
                q.get_nowait()
            except queue.Empty:
                pass


PASSWORD_ENV, PASSWORD_FILE_ENV = "SPIKEARM_MQTT_PASSWORD", "SPIKEARM_MQTT_PASSWORD_FILE"
"""Where a broker user's password comes from: the variable itself, or a file it names (never the
command line, never printed or written to results)."""


@dataclass(frozen=True)
class Access:
    """How a broker lets this client in: as `user` (its password read from PASSWORD_ENV or the file
    PASSWORD_FILE_ENV names, when connecting: it is not kept here), over TLS (`tls`, mqtts://)
    against the CA certificates of `ca_file` (None: the system's)."""

    user: str | None = None
    tls: bool = False
    ca_file: str | None = None

    def __post_init__(self):
        if self.ca_file is not None and not self.tls:
            raise ValueError(f"--mqtt-ca {self.ca_file} checks a TLS broker: use mqtts://HOST:PORT/NAME (or drop it)")
        if self.ca_file is not None and not Path(self.ca_file).is_file():
            raise ValueError(f"CA file {self.ca_file!r} does not exist: give the PEM file of the CA that signed the "
                             "broker's certificate")

    def password(self) -> str:
        """The user's password, from the environment; a one-line error naming both ways if neither is set."""
        if os.environ.get(PASSWORD_ENV) is not None:
            return os.environ[PASSWORD_ENV]
        path = os.environ.get(PASSWORD_FILE_ENV)
        if path is None:
            raise ValueError(f"MQTT user {self.user!r} needs a password: set {PASSWORD_ENV} to it, or "
                             f"{PASSWORD_FILE_ENV} to a file holding it (never on the command line)")
        try:
            return Path(path).read_text().strip("\n")
        except OSError as err:
            raise ValueError(f"{PASSWORD_FILE_ENV}={path}: cannot read the password file ({err.strerror})") from None

    def context(self) -> ssl.SSLContext:
        """The TLS context a broker's certificate is checked with: `ca_file`'s CAs, or the system's."""
        return ssl.create_default_context(cafile=self.ca_file)

    def apply(self, client) -> None:
        """Set `client` (paho) up to be let in: its user and password, its TLS context."""
        if self.user is not None:
            client.username_pw_set(self.user, self.password())
        if self.tls:
            client.tls_set_context(self.context())

    def check_tls(self, host, port, timeout_s) -> None:
        """Shake hands with the broker once (TLS only): Untrusted naming the certificate's fault if
        this client does not trust it, Unreachable if no TLS broker answers."""
        if not self.tls:
            return
        context = self.context()
        try:
            with socket.create_connection((host, port), timeout_s) as raw, \
                    context.wrap_socket(raw, server_hostname=host):
                pass
        except ssl.SSLCertVerificationError as err:
            ca = f"the CA file {self.ca_file}" if self.ca_file else "the system's CAs"
            raise Untrusted(f"the MQTT broker at {host}:{port} is not trusted ({err.verify_message}) by {ca}: "
                              "give the CA that signed its certificate with --mqtt-ca FILE") from None
        except (ssl.SSLError, OSError) as err:
            raise Unreachable(f"no TLS broker at {host}:{port} ({err.__class__.__name__}: {err}): start one there, "
                              "or use mqtt:// for a broker without TLS") from None

    def scheme(self) -> str:
        return "mqtts" if self.tls else "mqtt"

    def who(self) -> str:
        """The user as an address holds it (`USER@`), or nothing."""
        return "" if self.user is None else f"{self.user}@"

    def whom(self) -> str:
        """Who asks to be let in, in words."""
        return "anonymous clients" if self.user is None else f"user {self.user}"


class ArmClient:
    """The controller protocol over MQTT: metainfo, connect, move, apply, cancel, watch `moved`.

    Points go out in the controller's units (`dialect`, detected from metainfo unless given);
    silent refusals surface as `NoAnswer` naming what was asked and the likely cause, error answers
    as `Refused`. A client that takes the arm (`connect`) registers an MQTT will that disconnects it
    if it vanishes; one that only watches registers none (Servitization homes the arm on anyone's
    ARM_DISCONNECT).
    What cannot be one of the controller's answers (not JSON, wrong types, non-finite coordinates,
    metainfo without numeric limits) is ignored; unread answers are bounded (QUEUE_LIMIT)."""

    def __init__(self, broker=("127.0.0.1", P.MQTT_PORT), robot="EDScorbot", client_id=None, timeout_s=5.0,
                 dialect=None, access=Access()):
        self.robot, self.broker, self.timeout_s, self.access = robot, tuple(broker), float(timeout_s), access
        self._refusal = None  # the broker's reason for not letting this client in
        self.dialect = P.dialect(dialect) if isinstance(dialect, str) else dialect
        self.id = client_id or f"spikearm-{uuid.uuid4().hex[:8]}"
        self._answers = queue.Queue(QUEUE_LIMIT)
        self.moved = queue.Queue(QUEUE_LIMIT)
        """`moved` replies addressed to this client, in order: {"coordinates" (`protocol.reading`), "error", "t"}."""
        self._position = None
        self._position_at = threading.Condition()
        self._connected, self._gone = threading.Event(), threading.Event()
        self._failed, self._tried = threading.Event(), threading.Event()  # a connect failed; one connected or failed
        self._mqtt = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=self.id)
        self._mqtt.on_disconnect = lambda *a: self._gone.set()
        self._mqtt.on_connect_fail = lambda *a: (self._failed.set(), self._tried.set())
        self._will = False
        self._mqtt.on_connect = self._on_connect
        self._mqtt.on_message = self._on_message
        self._mqtt.reconnect_delay_set(0.1, 1.0)
        self._mqtt.suppress_exceptions = True  # a failing callback must not end the network loop
        access.apply(self._mqtt)

    def open(self):
        """Connect to the broker; Unreachable at once if nothing accepts there (refused, no such
        host), or after `timeout_s` if nothing answers."""
        if self._connected.is_set():
            return self
        self._failed.clear()
        self._tried.clear()
        self.access.check_tls(*self.broker, self.timeout_s)
        self._mqtt.connect_async(*self.broker)
        self._mqtt.loop_start()
        if not (self._tried.wait(self.timeout_s) and self._connected.is_set()):
            self._mqtt.loop_stop()
            host, port = self.broker
            if self._refusal is not None:
                raise Unreachable(f"the MQTT broker at {host}:{port} does not let {self.access.whom()} in "
                                  f"({self._refusal}): check the user in the address and its password "
                                  f"({PASSWORD_ENV} or {PASSWORD_FILE_ENV})")
            how = "refused or unreachable" if self._failed.is_set() else f"no answer within {self.timeout_s:g} s"
            raise Unreachable(f"no MQTT broker at {host}:{port} ({how}): start one there (e.g. mosquitto -p {port}) "
                              f"with the robot's controller or `spikearm twin` on it, or check the HOST:PORT")
        return self

    def close(self, abrupt=False):
        """Leave; `abrupt=True` drops the connection without a clean MQTT disconnect (the will fires)."""
        if abrupt:
            self._mqtt.loop_stop()
            self._mqtt.socket().close()
        else:
            self._mqtt.disconnect()
            self._gone.wait(self.timeout_s)  # the DISCONNECT went out: the broker drops the will
            self._mqtt.loop_stop()

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def _on_connect(self, client, userdata, flags, reason, properties):
        if reason.is_failure:  # not let in (user, password): paho would retry for ever
            self._refusal = str(reason)
            client.disconnect()
            self._tried.set()
            return
        client.subscribe([(P.METAINFO_TOPIC, 1), (P.commands_topic(self.robot), 1), (P.moved_topic(self.robot), 1)])
        self._connected.set()
        self._tried.set()

    def _on_message(self, client, userdata, message):
        try:
            if message.topic == P.moved_topic(self.robot):
                self._on_moved(P.parse(message.payload))
                return
            msg = P.decode(message.payload)
            sig, cid = msg["signal"], P.client_id(msg)
            if sig == Signal.ARM_METAINFO:
                if msg.get("name") == self.robot:
                    P.metainfo_limits(msg)
                    put_newest(self._answers, msg)
            elif sig == Signal.ARM_STATUS or (sig not in P.REQUESTS and cid == self.id):  # status: to anyone asking
                P.is_error(msg)
                put_newest(self._answers, msg)
        except P.ProtocolError:
            return

    def _on_moved(self, msg):
        if not isinstance(msg, dict) or P.client_id(msg) != self.id:
            return
        error = P.is_error(msg)
        try:
            values = P.reading(msg.get("content"))
        except P.ProtocolError:
            if not error:
                return  # a success without a position is not a reply
            values = None
        report = {"coordinates": values, "error": error, "t": time.monotonic()}
        if msg.get("state") == P.POSITION_STATE:
            with self._position_at:
                self._position = report
                self._position_at.notify_all()
        else:
            put_newest(self.moved, report)

    def _send(self, signal, **fields):
        for _ in iter_queue(self._answers):  # what came before a request cannot answer it
            pass
        topic = P.METAINFO_TOPIC if signal == Signal.ARM_GET_METAINFO else P.commands_topic(self.robot)
        self._mqtt.publish(topic, P.encode(signal, self.id, **fields), qos=1)

    def _await(self, signal, hint, timeout_s=None):
        timeout_s = timeout_s or self.timeout_s
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                msg = self._answers.get(timeout=left)
            except queue.Empty:
                break
            if msg["signal"] == signal:
                if P.is_error(msg):
                    reason = P.short(msg.get("reason", "no reason given"))
                    raise Refused(f"the arm {self.robot!r} refused {hint}: {reason}")
                return msg
        raise NoAnswer(f"the arm {self.robot!r} on {self.broker[0]}:{self.broker[1]} did not answer "
                       f"{hint} within {timeout_s:g} s: {HINTS[hint]}")

    def metainfo(self) -> dict:
        """The robot's metainfo; fixes the dialect from it unless one was given."""
        self._send(Signal.ARM_GET_METAINFO)
        info = self._await(Signal.ARM_METAINFO, "ARM_GET_METAINFO")
        if self.dialect is None:
            self.dialect, edited = P.recognise_dialect(info)
            if edited:
                log.warning(f"{self.robot}: {edited}")
        return info

    def status(self) -> dict:
        """The arm's ARM_STATUS, whoever it names (the Java server names the owner, others no one)."""
        self._send(Signal.ARM_CHECK_STATUS)
        return self._await(Signal.ARM_STATUS, "ARM_CHECK_STATUS")

    def connect(self, wait_home_s=None) -> dict:
        """Take the arm; waits up to `wait_home_s` for the home search when given."""
        self._register_will()
        self._send(Signal.ARM_CONNECT)
        answer = self._await(Signal.ARM_CONNECTED, "ARM_CONNECT")
        if wait_home_s:
            self._await(Signal.ARM_HOME_SEARCHED, "ARM_HOME_SEARCHED", wait_home_s)
        return answer

    def _register_will(self):
        """Open the MQTT session again with a will that sends ARM_DISCONNECT if this client vanishes."""
        if self._will:
            return
        was_open = self._connected.is_set()
        if was_open:
            self.close()
            self._connected.clear()
            self._gone.clear()
        self._mqtt.will_set(P.commands_topic(self.robot), P.encode(Signal.ARM_DISCONNECT, self.id), qos=1)
        self._will = True
        if was_open:
            self.open()

    def move(self, values, wait_s=0.0):
        """One point: joint values in the controller's units (see `dialect`), then the wait."""
        self._send(Signal.ARM_MOVE_TO_POINT, point=P.point(values, wait_s, self._dialect()))

    def apply(self, points, wait_s=0.5):
        """A trajectory: each point's joint values, `wait_s` after each."""
        dia = self._dialect()
        self._send(Signal.ARM_APPLY_TRAJECTORY, trajectory={"points": [P.point(p, wait_s, dia) for p in points]})

    def cancel(self) -> dict:
        self._send(Signal.ARM_CANCEL_TRAJECTORY)
        return self._await(Signal.ARM_CANCELED_TRAJECTORY, "ARM_CANCEL_TRAJECTORY")

    def disconnect(self) -> dict:
        self._send(Signal.ARM_DISCONNECT)
        return self._await(Signal.ARM_DISCONNECTED, "ARM_DISCONNECT")

    def _dialect(self):
        if self.dialect is None:
            raise ValueError("the controller's dialect is unknown: call metainfo() first or pass "
                             f"dialect= one of {', '.join(P.DIALECTS)}")
        return self.dialect

    def next_moved(self, timeout_s=None) -> dict:
        """The next `moved` reply: {"coordinates": [...], "error": bool, "t": monotonic s}."""
        timeout_s = timeout_s or self.timeout_s
        try:
            return self.moved.get(timeout=timeout_s)
        except queue.Empty:
            raise NoAnswer(f"the arm {self.robot!r} did not answer ARM_MOVE_TO_POINT within {timeout_s:g} s: "
                           f"{HINTS['ARM_MOVE_TO_POINT']}") from None

    def latest_position(self, max_age_s) -> list:
        """The twin's position stream (an extra): the newest report younger than `max_age_s`."""
        with self._position_at:
            fresh = lambda: self._position is not None and time.monotonic() - self._position["t"] < max_age_s  # noqa: E731
            if not self._position_at.wait_for(fresh, max_age_s):
                raise NoAnswer(f"no position stream from {self.robot!r} within {max_age_s:g} s; real controllers "
                               f"send none (the twin does with --position-stream)")
            return list(self._position["coordinates"])


HINTS = {
    "ARM_GET_METAINFO": "is its controller (or `spikearm twin`) running on this broker, under this robot name?",
    "ARM_CHECK_STATUS": "is its controller running on this broker, under this robot name?",
    "ARM_CONNECT": "is another client connected? (controllers ignore a connect while the arm has an owner)",
    "ARM_HOME_SEARCHED": "the home search takes 15 s or more on the real arm; wait longer or check the arm",
    "ARM_MOVE_TO_POINT": "does this client own the arm, and was a move, trajectory or home search still running? "
                         "(controllers ignore a move then)",
    "ARM_CANCEL_TRAJECTORY": "does this client own the arm?",
    "ARM_DISCONNECT": "does this client own the arm?",
}
"""What a silent controller most likely means, per request."""


class UdpLink:
    """The lab's UDP bridge (`udp_sendRef.py` on the robot): 4 × float32 references (DSR, whole
    numbers: the bridge `int()`s them) to its port 25000, 4 × float32 encoder counters back to this
    host's port 26000 at whatever rate the robot publishes them.

    Counters are taken only from the robot's address (`host`; and from `feedback_source_port` when
    given: the lab bridge sends from a port of its own choosing) and only as 16 bytes of four counters
    in [0, COUNTER_MAX]; anything else is counted in `ignored`. The listener binds to `bind_host`,
    by default the local address facing the robot."""

    def __init__(self, host="127.0.0.1", ref_port=P.UDP_REF_PORT, feedback_port=P.UDP_FEEDBACK_PORT, limits=None,
                 bind_host=None, feedback_source_port=None):
        self.robot = (host, ref_port)
        self.limits = limits
        self._robot_ip, self._source_port = P.host_ip(host, "robot host"), feedback_source_port
        listen = (bind_host or facing(self._robot_ip), feedback_port)
        self._rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        bind(self._rx, listen, "--feedback-port")
        self._tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._rx.setblocking(False)
        self._counts, self._t = None, -float("inf")
        self.ignored = 0
        """Feedback packets not taken: from elsewhere, of the wrong size, or not counters."""

    def send(self, refs):
        """Send 4 references (whole DSR units); a value outside its limits or not whole raises, and
        nothing is sent."""
        if len(refs) != 4:
            raise ValueError(f"the UDP link carries 4 joint references, got {len(refs)}")
        for k, v in enumerate(refs):
            if not P.is_number(v) or v != int(v):
                raise ValueError(f"joint {k + 1} reference {v!r} is not a whole DSR value (the bridge truncates it); "
                                 f"round it first; not sent")
            if self.limits and not self.limits[k][0] <= v <= self.limits[k][1]:
                lo, hi = self.limits[k]
                raise ValueError(f"joint {k + 1} reference {v:g} DSR is outside its limits [{lo}, {hi}]; not sent")
        self._tx.sendto(struct.pack(UDP_FORMAT, *refs), self.robot)

    def latest(self, max_age_s=0.5) -> list:
        """The newest counters (4 floats), older queued packets dropped; when the newest is older than
        `max_age_s`, waits that long for another; NoAnswer when none comes."""
        self._drain()
        deadline = time.monotonic() + max_age_s
        while time.monotonic() - self._t > max_age_s:
            left = deadline - time.monotonic()
            if left <= 0:
                raise NoAnswer(f"no feedback from {self.robot[0]} on UDP port {self._rx.getsockname()[1]} "
                               f"within {max_age_s:g} s; is the robot streaming to this host?")
            self._rx.settimeout(left)
            try:
                self._take(*self._rx.recvfrom(64))
            except socket.timeout:
                pass
            finally:
                self._rx.setblocking(False)
            self._drain()
        return list(self._counts)

    def _drain(self):
        try:
            while True:
                self._take(*self._rx.recvfrom(64))
        except (BlockingIOError, socket.timeout):
            pass

    def from_robot(self, address) -> bool:
        """Whether a packet from `address` (ip, port) is the robot's."""
        ip, port = address
        return ip == self._robot_ip and self._source_port in (None, port)

    def _take(self, data, address):
        counts = struct.unpack(UDP_FORMAT, data) if len(data) == struct.calcsize(UDP_FORMAT) else ()
        if self.from_robot(address) and counts and all(0 <= c <= COUNTER_MAX for c in counts):
            self._counts, self._t = counts, time.monotonic()
        else:
            self.ignored += 1

    def close(self):
        self._rx.close()
        self._tx.close()


def iter_queue(q):
    """Everything waiting in queue `q`, without blocking."""
    while True:
        try:
            yield q.get_nowait()
        except queue.Empty:
            return


def facing(ip: str) -> str:
    """The local address a packet to `ip` leaves from (nothing is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect((ip, 9))
        except OSError as err:
            raise ValueError(f"no route to the robot at {ip} ({err}); "
                             "check its address and this host's network") from None
        return s.getsockname()[0]
