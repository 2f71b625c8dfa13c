"""The ED-Scorbot MQTT controller protocol as the real controllers speak it: topics, signals,
payloads, and the dialects in which they differ.

A point is `{"coordinates": [q1 … q6, wait]}`: joint values in the controller's units (degrees,
which it turns into DSR references with `angle_to_ref`; DSR for the Java server), then a wait in
the dialect's unit. `moved` carries `{"client", "error", "content": {"coordinates": [...]}}`, once
per point reached. Controllers refuse silently: a refused request gets no answer at all.
"""

import json
import math
import reprlib
import socket
from dataclasses import dataclass
from enum import IntEnum

from ..robot import joints as J

MQTT_PORT = 1883
"""The brokers' port."""
MQTTS_PORT = 8883
"""MQTT over TLS's port."""
UDP_REF_PORT = 25000
"""The robot's port for the four joint references (UDP)."""
UDP_FEEDBACK_PORT = 26000
"""The host's port the robot sends its encoder counters to (UDP)."""
UDP_APPLY_S = 0.068
"""How long the bridge takes to apply one reference packet (four `sendRef` runs; `exec_time` in the
lab's SR_*.csv): references sent faster pile up."""
DRIVEN_JOINTS = ("J1", "J2", "J3", "J4")
"""The joints the controllers drive (`angle_to_ref` for J1–J4 only) and read back, and the UDP link carries."""
METAINFO_TOPIC = "metainfo"


class Signal(IntEnum):
    ARM_GET_METAINFO = 1
    ARM_METAINFO = 2
    ARM_CHECK_STATUS = 3
    ARM_STATUS = 4
    ARM_CONNECT = 5
    ARM_CONNECTED = 6
    ARM_MOVE_TO_POINT = 7
    ARM_APPLY_TRAJECTORY = 8
    ARM_CANCEL_TRAJECTORY = 9
    ARM_CANCELED_TRAJECTORY = 10
    ARM_DISCONNECT = 11
    ARM_DISCONNECTED = 12
    ARM_HOME_SEARCHED = 13


REQUESTS = {Signal.ARM_GET_METAINFO, Signal.ARM_CHECK_STATUS, Signal.ARM_CONNECT, Signal.ARM_MOVE_TO_POINT,
            Signal.ARM_APPLY_TRAJECTORY, Signal.ARM_CANCEL_TRAJECTORY, Signal.ARM_DISCONNECT}
"""Signals a client sends; the controller answers with the others."""


def commands_topic(robot: str) -> str:
    return f"{robot}/commands"


def moved_topic(robot: str) -> str:
    return f"{robot}/moved"


POSITION_STATE = "position"
"""`moved` messages of the twin's position stream (an extra) carry `"state": "position"`."""


class ProtocolError(ValueError):
    """A message that breaks the protocol (the text says what and how to fix it)."""


MAX_CLIENT_ID = 256
"""The longest client id taken (characters); a longer one is no id."""
MAX_WAIT_S = 3600.0
"""The longest wait a point may ask for; longer (or negative, or not finite) is refused."""

_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = 60


def short(value) -> str:
    """`repr(value)` cut to a readable length, for error texts about what came off the wire."""
    return _SHORT.repr(value)


def is_number(value) -> bool:
    """A finite JSON number (not a bool, not a string, not an integer beyond any float)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


@dataclass(frozen=True)
class Dialect:
    """How one family of controllers reads and writes points, and the metainfo it sends."""

    name: str
    units: str
    """"deg": joint values in degrees, turned into references by `angle_to_ref`; "dsr": references."""
    wait_unit_s: float
    """Seconds per unit of a point's last value."""
    readback: str
    """`moved` coordinates: "command" (the point echoed, wait included) or "encoder" (J1–J4 angles
    from the counters, `count_to_angle`; J5 and J6 left unset: whatever the memory held, null when it
    was NaN); a client tells them apart by their number."""
    limits: tuple
    """Metainfo's (minimum, maximum) per joint, J1–J6, exactly as the controller sends them."""
    error_field: str = "error"


def _converted(j: J.Joint) -> tuple:
    """A joint's DSR limits as `ref_to_angle` gives them (degrees; the negative factor swaps them)."""
    return (j.dsr_min / j.controller_dsr_per_deg, j.dsr_max / j.controller_dsr_per_deg)


_DRIVEN = [J.JOINTS[n] for n in DRIVEN_JOINTS]
_PASSED = ((-360, 360), (0, 100))
"""J5, J6 in edscorbot-c-cpp's METAINFOS (doubles) and the Java server's Constants (ints)."""
_C_CPP_LIMITS = tuple(_converted(j) for j in _DRIVEN) + tuple((float(lo), float(hi)) for lo, hi in _PASSED)
DIALECTS = {d.name: d for d in (
    Dialect("c-cpp", "deg", 1e-3, "command", _C_CPP_LIMITS),
    Dialect("servitization", "deg", 1e-3, "encoder",
            ((155.0, -155.0), (-60.0, 110.0), (-145.0, 80.0), (-90.0, 90.0), (-180.0, 180.0), (-180.0, 180.0))),
    Dialect("mocked", "deg", 1e-6, "encoder", _C_CPP_LIMITS),
    Dialect("java", "dsr", 1e-3, "command", tuple((j.dsr_min, j.dsr_max) for j in _DRIVEN) + _PASSED, "errorState"),
)}
"""edscorbot-c-cpp (its simulator ignores the wait; the Angular client sends ms; limits `ref_to_angle` of
the DSR limits); ED_Scorbot_Servitization (`usleep(wait*1000)`, angles read from the counters, limits of
`metainfo.cpp`, J1's swapped); Py-EDScorbotTool mocked_server (`usleep(wait)`; c-cpp's limits);
edscorbot-java-mqtt (DSR, `errorState`)."""


def dialect(name: str) -> Dialect:
    if name not in DIALECTS:
        raise ValueError(f"unknown controller dialect {name!r}; known: {', '.join(DIALECTS)}")
    return DIALECTS[name]


def detect_dialect(info: dict) -> Dialect:
    """The dialect a metainfo reply says (recognise_dialect)."""
    return recognise_dialect(info)[0]


def recognise_dialect(info: dict) -> tuple:
    """(the dialect, None) whose limit table a metainfo reply carries exactly (c-cpp's where
    mocked_server's is the same: name mocked explicitly); for a table a lab edited, (the dialect, why)
    told from what editing the values leaves: units and the order of each driven joint's minimum and
    maximum — Java's whole DSR numbers, each minimum first; Servitization's degrees with J1's alone
    swapped; c-cpp's with J1–J4 swapped (`ref_to_angle`'s negative factors) — else c-cpp's degrees,
    the safest reading (a DSR controller takes them as small references)."""
    limits = metainfo_limits(info)
    for dia in DIALECTS.values():
        if len(limits) == len(dia.limits) and all(
                math.isclose(a, b, rel_tol=1e-6) for got, want in zip(limits, dia.limits) for a, b in zip(got, want)):
            return dia, None
    driven = info["joints"][:len(DRIVEN_JOINTS)]
    swapped = tuple(lo > hi for lo, hi in limits[:len(DRIVEN_JOINTS)])
    whole = all(isinstance(j[k], int) and not isinstance(j[k], bool) for j in driven for k in ("minimum", "maximum"))
    if whole and not any(swapped):
        found = "java", "whole numbers (DSR), each minimum first"
    elif swapped[0] and not any(swapped[1:]):
        found = "servitization", "degrees, J1's minimum and maximum alone swapped"
    elif all(swapped):
        found = "c-cpp", "degrees, every driven joint's minimum and maximum swapped"
    else:
        found = "c-cpp", "no controller's order of minima and maxima: degrees, the safest reading"
    return DIALECTS[found[0]], (f"metainfo limits are no known controller's table (edited?): read as {found[0]} "
                                f"({found[1]}); name the controller's family with --dialect if it is another")


def encode(signal: Signal, client_id=None, **fields) -> bytes:
    msg = {"signal": int(signal), **fields}
    if client_id is not None:
        msg["client"] = {"id": client_id}
    return json.dumps(msg).encode()


def parse(payload: bytes):
    """The JSON value of a payload; ProtocolError when it is not JSON (or nested too deep to read)."""
    try:
        return json.loads(payload)
    except (ValueError, RecursionError) as err:  # UnicodeDecodeError is a ValueError
        raise ProtocolError(f"payload is not JSON ({short(str(err))})") from None


def decode(payload: bytes) -> dict:
    """A message as a dict with a known `signal`; ProtocolError otherwise."""
    msg = parse(payload)
    if not isinstance(msg, dict) or "signal" not in msg:
        raise ProtocolError("payload must be a JSON object with a 'signal'")
    sig = msg["signal"]
    if not isinstance(sig, int) or isinstance(sig, bool) or sig not in set(Signal):
        raise ProtocolError(f"unknown signal {short(sig)}; known: 1..13")
    msg["signal"] = Signal(sig)
    return msg


def client_id(msg: dict):
    """The sender's id: a string of 1 to MAX_CLIENT_ID characters, or None."""
    c = msg.get("client")
    cid = c.get("id") if isinstance(c, dict) else None
    return cid if isinstance(cid, str) and 0 < len(cid) <= MAX_CLIENT_ID else None


def is_error(msg: dict) -> bool:
    """The error flag, whichever name the controller gives it (`error`, Java: `errorState`; none:
    no error); ProtocolError when it is not a boolean."""
    flag = msg.get("error", msg.get("errorState", False))
    if not isinstance(flag, bool):
        raise ProtocolError(f"the error flag must be true or false, got {short(flag)}")
    return flag


def coordinates(point) -> list:
    """The numbers of a point, `{"coordinates": [...]}` (or a bare list, not empty); ProtocolError otherwise."""
    values = point.get("coordinates") if isinstance(point, dict) else point
    if not isinstance(values, list) or not values:
        raise ProtocolError(f"a point is {{\"coordinates\": [...]}}, got {short(point)}")
    if not all(is_number(v) for v in values):
        raise ProtocolError(f"point {short(values)} holds a value that is not a finite number")
    return [float(v) for v in values]


def reading(content) -> list:
    """The joint values of a `moved` reply's content, `{"coordinates": [...]}` (or a bare list): J1–J4
    must be finite numbers; any later value that is not (Servitization leaves J5 and J6 unset, which
    its JSON writes as null) is NaN. ProtocolError otherwise."""
    values = content.get("coordinates") if isinstance(content, dict) else content
    n = len(DRIVEN_JOINTS)
    if not isinstance(values, list) or len(values) < n or not all(is_number(v) for v in values[:n]):
        raise ProtocolError(f"a read-back is {{\"coordinates\": [...]}} with numbers for {', '.join(DRIVEN_JOINTS)}, "
                            f"got {short(content)}")
    return [float(v) if is_number(v) else math.nan for v in values]


def point_wait_s(value: float, dia: Dialect) -> float:
    """A point's wait in seconds; ProtocolError unless 0 ≤ wait ≤ MAX_WAIT_S."""
    seconds = value * dia.wait_unit_s
    if not 0 <= seconds <= MAX_WAIT_S:
        raise ProtocolError(f"a point's wait {value:g} ({dia.name}: {seconds:g} s) must lie in [0, {MAX_WAIT_S:g}] s")
    return seconds


def point(values, wait_s, dia: Dialect) -> dict:
    """A point for the wire: joint values in the controller's units, then the wait in the dialect's unit."""
    return {"coordinates": [float(v) for v in values] + [wait_s / dia.wait_unit_s]}


def converts(joint: J.Joint, dia: Dialect) -> bool:
    """Whether the controller turns this joint's value into a reference (degree dialects: J1–J4)."""
    return dia.units == "dsr" or math.isfinite(joint.controller_dsr_per_deg)


def to_wire(ref_dsr: int, joint: J.Joint, dia: Dialect) -> float:
    """The value that makes the controller apply reference `ref_dsr`: midway inside the step of its
    `int()` truncation, so that `int(factor · angle)` is exactly `ref_dsr`."""
    if dia.units == "dsr":
        return float(ref_dsr)
    return (ref_dsr + 0.5 * math.copysign(1, ref_dsr) * (ref_dsr != 0)) / joint.controller_dsr_per_deg


def to_ref(value: float, joint: J.Joint, dia: Dialect) -> int:
    """The reference (DSR) a controller applies for a commanded joint value (`int()` truncates)."""
    return int(value) if dia.units == "dsr" else int(joint.controller_dsr_per_deg * value)


def _reported_counts_per_deg(joint: J.Joint) -> float:
    per_deg = joint.controller_counts_per_deg
    return per_deg if math.isfinite(per_deg) else joint.counts_per_deg


def reported_deg(count: float, joint: J.Joint) -> float:
    """The angle a controller reports for an encoder count (`count_to_angle`)."""
    return (count - J.ENCODER_CENTRE) / _reported_counts_per_deg(joint)


def reported_to_deg(value: float, joint: J.Joint) -> float:
    """spikearm's angle (the table's counts per degree) for an angle a controller reported."""
    return value * _reported_counts_per_deg(joint) / joint.counts_per_deg


def metainfo_limits(info: dict) -> list:
    """Metainfo's joint limits as they stand, [minimum, maximum] per joint (the controller's units);
    ProtocolError unless every joint has finite numeric ones."""
    raw = info.get("joints") if isinstance(info, dict) else None
    if not isinstance(raw, list) or not raw:
        raise ProtocolError(f"metainfo {short(info)} lists no joints")
    for lim in raw:
        if not (isinstance(lim, dict) and is_number(lim.get("minimum")) and is_number(lim.get("maximum"))):
            raise ProtocolError(f"metainfo joint {short(lim)} needs numeric minimum and maximum")
    return [[float(lim["minimum"]), float(lim["maximum"])] for lim in raw]


def host_ip(host: str, what: str) -> str:
    """The IPv4 address of `host`; ValueError naming `what` it is when it does not resolve."""
    try:
        return socket.gethostbyname(host)
    except (OSError, UnicodeError) as err:
        raise ValueError(f"{what} {host!r} does not resolve ({err}); give an IP address or a known host name") from None


def limits_dsr(info: dict, dia: Dialect, joints) -> list:
    """Metainfo joint limits as (low, high) references, DSR: degrees converted, swapped pairs ordered;
    a joint the controller does not convert keeps its own DSR limits."""
    out = []
    for jt, pair in zip(joints, metainfo_limits(info)):
        if converts(jt, dia):
            pair = [v if dia.units == "dsr" else v * jt.controller_dsr_per_deg for v in pair]
            out.append((min(pair), max(pair)))
        else:
            out.append((jt.dsr_min, jt.dsr_max))
    return out
