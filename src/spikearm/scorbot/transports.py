"""The robot links the remote loop drives: each gives the joint's measured angle and takes its
DSR reference.

A transport has `name`, `angle_deg(timeout_s)` (the latest measured angle in degrees; raises
`NoAnswer` when nothing arrives within `timeout_s`), `command(dsr)` (the reference, DSR units;
the transport decides what goes on the wire and when) and `close()`."""

import math
import time
from dataclasses import dataclass, replace
from urllib.parse import urlparse

import numpy as np

from ..progress import log
from ..robot import joints as J
from ..robot import model as M
from . import protocol as P
from .client import (
    PASSWORD_ENV,
    PASSWORD_FILE_ENV,
    Access,
    ArmClient,
    NoAnswer,
    Refused,
    UdpLink,
    Unreachable,
    iter_queue,
)
from .pacing import TICK_S

UDP_MIN_INTERVAL_S = 0.07
"""The default shortest time between reference packets (s): just above the bridge's apply time."""
STILL_DEG = 0.02
"""Two read-backs this close (degrees) say the arm has stopped."""
UDP_RESEND_S = 1.0
"""An unchanged reference goes out again this often (s)."""
UDP_OPEN_S = 2.0
"""The longest a UDP link waits for the robot's first counters before it is taken as not there (s)."""


def parse_robot(url: str) -> tuple:
    """`udp://HOST[:PORT]` → ("udp", host, port); `mqtt[s]://[USER@]HOST[:PORT]/NAME` → ("mqtt", host,
    port, name, its Access: the user, TLS for mqtts)."""
    u = urlparse(url)
    if u.password is not None:
        raise ValueError(f"robot address {url.replace(u.password, '***')!r} holds a password: give the user alone "
                         f"(mqtt://USER@HOST/NAME) and the password in {PASSWORD_ENV} or a file {PASSWORD_FILE_ENV} "
                         "names, never on the command line")
    try:
        port = u.port
    except ValueError:
        port = -1
    if u.scheme == "udp" and u.hostname and port != -1 and not u.username:
        return "udp", u.hostname, port or P.UDP_REF_PORT
    if u.scheme in ("mqtt", "mqtts") and u.hostname and u.path.strip("/") and port != -1:
        tls = u.scheme == "mqtts"
        return "mqtt", u.hostname, port or (P.MQTTS_PORT if tls else P.MQTT_PORT), u.path.strip("/"), \
            Access(u.username, tls)
    raise ValueError(f"robot address {url!r}: use udp://HOST[:PORT] (reference port, default {P.UDP_REF_PORT}) "
                     f"or mqtt[s]://[USER@]HOST[:PORT]/NAME (broker, robot name; mqtts: TLS)")


def broker_address(text, ca_file=None) -> tuple:
    """A broker as `--broker` gives it, HOST:PORT or mqtt[s]://[USER@]HOST[:PORT]: (host, port, Access)."""
    if "://" not in text:
        host, _, port = text.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"broker {text!r} must be HOST:PORT (e.g. 127.0.0.1:1883) or mqtt[s]://[USER@]HOST[:PORT]")
        text = f"mqtt://{host}:{port}"
    _, host, port, _, access = parse_robot(text.rstrip("/") + "/broker")
    return host, port, replace(access, ca_file=ca_file)


def check_udp_interval(min_interval_s):
    """ValueError unless references at most every `min_interval_s` (s) are no faster than the bridge
    applies them (P.UDP_APPLY_S): faster ones would pile up in its socket."""
    if not math.isfinite(min_interval_s):
        raise ValueError(f"UDP reference interval {min_interval_s * 1e3:g} ms is not a time; give at least "
                         f"{P.UDP_APPLY_S * 1e3:g} ms")
    if not min_interval_s >= P.UDP_APPLY_S:
        raise ValueError(f"UDP reference interval {min_interval_s * 1e3:g} ms is faster than the bridge applies a "
                         f"packet ({P.UDP_APPLY_S * 1e3:g} ms, four sendRef runs): packets would pile up; "
                         f"give at least {P.UDP_APPLY_S * 1e3:g} ms")


@dataclass(frozen=True)
class RobotLink:
    """Where a remote run's robot is and how its link is spoken: `kind` "udp" (reference port
    `port` on `host`, counters back on `feedback_port`, a packet at most every `udp_interval_s`)
    or "mqtt" (broker `host`:`port`, robot `name`, controller family `dialect`, None: detected)."""

    kind: str
    host: str
    port: int
    name: str | None = None
    feedback_port: int = P.UDP_FEEDBACK_PORT
    udp_interval_s: float = UDP_MIN_INTERVAL_S
    dialect: str | None = None
    access: Access = Access()

    @staticmethod
    def parse(address, feedback_port=P.UDP_FEEDBACK_PORT, udp_interval_s=None, dialect=None,
              ca_file=None) -> "RobotLink | None":
        """The link to the robot at `address` (`parse_robot`), or None (no address: the simulated
        joints); a one-line error for an option the link does not take."""
        if address is None:
            if udp_interval_s is not None or dialect or ca_file:
                raise ValueError("--udp-interval-ms, --dialect and --mqtt-ca are for a robot link; add --robot or "
                                 "drop them")
            return None
        kind, host, port, *name = parse_robot(address)
        access = replace(name.pop(), ca_file=ca_file) if kind == "mqtt" else Access()
        if ca_file and kind != "mqtt":
            raise ValueError("--mqtt-ca checks a TLS broker's certificate; drop it for udp://")
        if udp_interval_s is not None and kind != "udp":
            raise ValueError("--udp-interval-ms paces the UDP link; drop it for mqtt://")
        if dialect and kind != "mqtt":
            raise ValueError("--dialect names an MQTT controller's family; drop it for udp://")
        interval_s = UDP_MIN_INTERVAL_S if udp_interval_s is None else udp_interval_s
        return RobotLink(kind, host, port, name[0] if name else None, feedback_port, interval_s, dialect, access)

    def opener(self, task):
        """A function that opens this link for `task`'s joint (the UDP interval checked now)."""
        if self.kind == "udp":
            check_udp_interval(self.udp_interval_s)
            return lambda: UdpTransport(task, self.host, self.port, self.feedback_port, self.udp_interval_s)
        return lambda: MqttTransport(task, self.host, self.port, self.name, self.dialect, access=self.access)


class SimulatedJoint:
    """A link to a simulated joint (joint model + SPID) instead of a robot: each position read
    advances it one loop tick (`tick_s`) under the last reference — in step with a loop that
    reads once a tick, on the wall clock or not. For tuning a board as one tunes a chip against
    the joint's twin."""

    def __init__(self, joint, start_deg=0.0, tick_s=TICK_S):
        self.joint, self.name = joint, f"simulated://{joint.name}"
        self.p, self.s = M.parameters([joint]), M.initial_state([joint], start_deg)
        self.dsr = round(start_deg * joint.dsr_per_deg)
        self._n = int(round(tick_s / M.PHYSICS_DT_S))
        self._out = [np.zeros((self._n, 1)) for _ in range(3)]

    def angle_deg(self, timeout_s):
        M.advance(self.p, self.s, np.full((self._n, 1), float(self.dsr)), self._n, M.PHYSICS_DT_S, *self._out)
        return (M.encoder_count(self.p, self.s, 0) - J.ENCODER_CENTRE) / self.joint.counts_per_deg

    def command(self, dsr):
        self.dsr = float(np.clip(dsr, self.joint.dsr_min, self.joint.dsr_max))

    def close(self):
        pass


class UdpTransport:
    """The UDP bridge: counters in at whatever rate they come; whole references out when they
    change, at most every `min_interval_s`, and again every UDP_RESEND_S while they do not (a packet
    lost or ignored — while the arm homes — is not lost for good); a first packet (the joints
    where they are) primes the bridge, which drops the first it gets."""

    def __init__(self, task, host, ref_port=P.UDP_REF_PORT, feedback_port=P.UDP_FEEDBACK_PORT,
                 min_interval_s=UDP_MIN_INTERVAL_S):
        if task.joint.name not in P.DRIVEN_JOINTS:
            raise ValueError(f"{task.joint.name} is not on the UDP link, which carries {', '.join(P.DRIVEN_JOINTS)}")
        check_udp_interval(min_interval_s)
        self.j, self.joint, self.min_interval_s = P.DRIVEN_JOINTS.index(task.joint.name), task.joint, min_interval_s
        joints = [J.JOINTS[n] for n in P.DRIVEN_JOINTS]
        self.limits = [(jt.dsr_min, jt.dsr_max) for jt in joints]
        self.name = f"udp://{host}:{ref_port}"
        self.link = UdpLink(host, ref_port, feedback_port, self.limits)
        try:
            counts = self.link.latest(UDP_OPEN_S)
        except NoAnswer:
            self.link.close()
            raise Unreachable(f"no counters from a robot at {host} on this host's UDP port {feedback_port} within "
                              f"{UDP_OPEN_S:g} s; nothing sent: start its bridge (or `spikearm twin`) streaming "
                              f"here, or check the robot's HOST:PORT ({ref_port}) and --feedback-port") from None
        self.sent = [int(np.clip(round((c - J.ENCODER_CENTRE) / jt.counts_per_dsr), *lim))
                     for c, jt, lim in zip(counts, joints, self.limits)]
        self.link.send(self.sent)
        self.sent_at = time.monotonic()

    def angle_deg(self, timeout_s):
        return (self.link.latest(timeout_s)[self.j] - J.ENCODER_CENTRE) / self.joint.counts_per_deg

    def command(self, dsr):
        """Reference `dsr` for the joint: sent when it changed and `min_interval_s` passed; the last
        one sent again every UDP_RESEND_S (or `min_interval_s`, if longer) while nothing changes."""
        ref = int(np.clip(round(dsr), *self.limits[self.j]))
        since = time.monotonic() - self.sent_at
        if (ref != self.sent[self.j] and since >= self.min_interval_s) or since >= max(UDP_RESEND_S,
                                                                                          self.min_interval_s):
            self.sent[self.j] = ref
            self.link.send(self.sent)
            self.sent_at = time.monotonic()

    def close(self):
        self.link.close()


class MqttTransport:
    """The controller protocol as real controllers serve it: the arm is taken (home search first),
    one ARM_MOVE_TO_POINT at a time, each at most `max_step_deg` (default: one coarse cell, so the
    arm reports a position in every cell it passes) and the next only after its `moved` reply.
    The angle is the last one `moved` reported (home: 0° until then); a read-back short of the
    reference that still changed asks again with the same point (mocked_server reads the counters
    125 ms after a move, before the arm gets there). `angle_deg` raises NoAnswer only when a move
    stays unanswered `move_timeout_s`."""

    def __init__(self, task, host, port, robot, dialect=None, home_timeout_s=180.0, move_timeout_s=30.0,
                 max_step_deg=None, access=Access()):
        self.joint, self.move_timeout_s = task.joint, move_timeout_s
        self.name = f"{access.scheme()}://{access.who()}{host}:{port}/{robot}"
        self.client = ArmClient((host, port), robot, dialect=dialect, access=access).open()
        try:
            info = self.client.metainfo()
            self.dialect = self.client.dialect
            joints = list(J.JOINTS.values())
            limits = P.limits_dsr(info, self.dialect, joints)
            self.j = list(J.JOINTS).index(task.joint.name)
            if self.j >= len(limits):
                raise ValueError(f"{robot} has {len(limits)} joints; {task.joint.name} is not one of them")
            if not P.converts(self.joint, self.dialect):
                raise ValueError(f"{task.joint.name}: the {self.dialect.name} controllers drive J1–J4 only; pick one")
            lo, hi = limits[self.j]
            self.limits = (max(lo, self.joint.dsr_min), min(hi, self.joint.dsr_max))
            log.info(f"{self.name}: a {self.dialect.name} controller of {len(limits)} joints; taking the arm, "
                     f"which searches its home first (a real arm's takes 15 s or more; at most {home_timeout_s:g} s)")
            self.client.connect(wait_home_s=home_timeout_s)
            log.info(f"{self.name}: homed")
        except BaseException:
            self.client.close()
            raise
        self.values = [0.0] * len(limits)  # the point last commanded (home), controller units
        self.ref = 0  # the driven joint's reference last commanded
        self.angle = 0.0
        self.still = True  # the last read-back equal to the one before (within STILL_DEG)
        self.near_deg = task.fine_width_deg / 2
        self.max_step_dsr = max(1, round((max_step_deg or task.coarse_width_deg) * self.joint.dsr_per_deg))
        self.sent_at = None

    def _collect(self):
        for report in iter_queue(self.client.moved):
            if report["error"]:
                raise RuntimeError(f"{self.name} reports its error state in a moved reply: check the arm")
            values = report["coordinates"]
            if len(values) not in (len(self.values), len(self.values) + 1):
                continue  # neither six angles nor the point echoed: not a reply to this client's move
            value = values[self.j]
            if len(values) == len(self.values) + 1:  # the point echoed (c-cpp, Java): where the reference settles
                value = self._settles_deg(P.to_ref(value, self.joint, self.dialect))
            else:  # angles read from the counters (Servitization, mocked)
                value = P.reported_to_deg(value, self.joint)
            self.still, self.angle, self.sent_at = abs(value - self.angle) < STILL_DEG, value, None
        if self.sent_at is not None and time.monotonic() - self.sent_at > self.move_timeout_s:
            raise NoAnswer(f"the arm {self.name} did not answer ARM_MOVE_TO_POINT within {self.move_timeout_s:g} s: "
                           f"is it still owned by this client, and moving?")

    def _settles_deg(self, ref):
        """Where the joint settles under reference `ref` (DSR), degrees."""
        return ref * self.joint.counts_per_dsr / self.joint.counts_per_deg

    def angle_deg(self, timeout_s):
        self._collect()
        return self.angle

    def command(self, dsr):
        self._collect()
        target = int(np.clip(round(dsr), *self.limits))
        step = int(np.clip(target - self.ref, -self.max_step_dsr, self.max_step_dsr))
        if self.sent_at is not None:
            return
        if step == 0 and (self.still or abs(self.angle - self._settles_deg(self.ref)) <= self.near_deg):
            return
        self.ref += step
        self.values[self.j] = P.to_wire(self.ref, self.joint, self.dialect)
        self.client.move(self.values)
        self.sent_at = time.monotonic()

    def close(self):
        try:
            self.client.disconnect()
        except (NoAnswer, Refused):
            pass
        self.client.close()
