"""The ED-Scorbot MQTT controller protocol as the real controllers speak it: topics, signals,
payloads, and the dialects in which they differ.

A point is `{"coordinates": [q1 … q6, wait]}`: joint values in the controller's units (degrees,
which it turns into DSR references with `angle_to_ref`; DSR for the Java server), then a wait in
the dialect's unit. `moved` carries `{"client", "error", "content": {"coordinates": [...]}}`, once
per point reached. Controllers refuse silently: a refused request gets no answer at all.
"""

import json
import math
from dataclasses import dataclass
from enum import IntEnum

from ..robot import joints as J

MQTT_PORT = 1883
"""The brokers' port."""
UDP_REF_PORT = 25000
"""The robot's port for the four joint references (UDP)."""
UDP_FEEDBACK_PORT = 26000
"""The host's port the robot sends its encoder counters to (UDP)."""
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


@dataclass(frozen=True)
class Dialect:
    """How one family of controllers reads and writes points."""

    name: str
    units: str
    """"deg": joint values in degrees, turned into references by `angle_to_ref`; "dsr": references."""
    wait_unit_s: float
    """Seconds per unit of a point's last value."""
    readback: str
    """`moved` coordinates: "command" (the point echoed, wait included) or "encoder" (six angles
    from the counters, `count_to_angle`); a client tells them apart by their number."""
    error_field: str = "error"


DIALECTS = {d.name: d for d in (
    Dialect("c-cpp", "deg", 1e-3, "command"),
    Dialect("servitization", "deg", 1e-3, "encoder"),
    Dialect("mocked", "deg", 1e-6, "encoder"),
    Dialect("java", "dsr", 1e-3, "command", "errorState"),
)}
"""edscorbot-c-cpp (its simulator ignores the wait; the Angular client sends ms); ED_Scorbot_Servitization
(`usleep(wait*1000)`, angles read from the counters); Py-EDScorbotTool mocked_server (`usleep(wait)`);
edscorbot-java-mqtt (DSR limits, `errorState`)."""


def dialect(name: str) -> Dialect:
    if name not in DIALECTS:
        raise ValueError(f"unknown controller dialect {name!r}; known: {', '.join(DIALECTS)}")
    return DIALECTS[name]


def detect_dialect(info: dict) -> Dialect:
    """The dialect a metainfo reply shows: named joints → servitization; J1's limits equal to its DSR
    limits → java; otherwise c-cpp (mocked_server looks the same: name it explicitly)."""
    joints = info.get("joints") or []
    if joints and all(isinstance(j, dict) and "name" in j for j in joints):
        return DIALECTS["servitization"]
    j1 = J.JOINTS["J1"]
    if joints and isinstance(joints[0], dict) and \
            sorted((joints[0].get("minimum"), joints[0].get("maximum"))) == [j1.dsr_min, j1.dsr_max]:
        return DIALECTS["java"]
    return DIALECTS["c-cpp"]


def encode(signal: Signal, client_id=None, **fields) -> bytes:
    msg = {"signal": int(signal), **fields}
    if client_id is not None:
        msg["client"] = {"id": client_id}
    return json.dumps(msg).encode()


def decode(payload: bytes) -> dict:
    """A message as a dict with a known `signal`; ProtocolError otherwise."""
    try:
        msg = json.loads(payload)
    except (ValueError, UnicodeDecodeError) as err:
        raise ProtocolError(f"payload is not JSON ({err})") from None
    if not isinstance(msg, dict) or "signal" not in msg:
        raise ProtocolError("payload must be a JSON object with a 'signal'")
    try:
        msg["signal"] = Signal(msg["signal"])
    except (ValueError, TypeError):
        raise ProtocolError(f"unknown signal {msg.get('signal')!r}; known: 1..13") from None
    return msg


def client_id(msg: dict):
    c = msg.get("client")
    return c.get("id") if isinstance(c, dict) else None


def is_error(msg: dict) -> bool:
    """The error flag, whichever name the controller gives it (`error`, Java: `errorState`)."""
    return bool(msg.get("error", msg.get("errorState", False)))


def coordinates(point) -> list:
    """The numbers of a point, `{"coordinates": [...]}` (or a bare list); ProtocolError otherwise."""
    values = point.get("coordinates") if isinstance(point, dict) else point
    if not isinstance(values, list):
        raise ProtocolError(f"a point is {{\"coordinates\": [...]}}, got {point!r}")
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError):
        raise ProtocolError(f"point {point!r} holds a non-number") from None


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


def limits_dsr(info: dict, dia: Dialect, joints) -> list:
    """Metainfo joint limits as (low, high) references, DSR: degrees converted, swapped pairs ordered;
    a joint the controller does not convert keeps its own DSR limits."""
    raw = info.get("joints")
    if not isinstance(raw, list) or not raw:
        raise ProtocolError(f"metainfo {info!r} lists no joints")
    out = []
    for jt, lim in zip(joints, raw):
        try:
            pair = [float(lim["minimum"]), float(lim["maximum"])]
        except (TypeError, KeyError, ValueError):
            raise ProtocolError(f"metainfo joint {lim!r} needs numeric minimum and maximum") from None
        if converts(jt, dia):
            pair = [v if dia.units == "dsr" else v * jt.controller_dsr_per_deg for v in pair]
            out.append((min(pair), max(pair)))
        else:
            out.append((jt.dsr_min, jt.dsr_max))
    return out
