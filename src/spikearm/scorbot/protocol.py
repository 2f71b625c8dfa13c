"""ED-Scorbot controller protocol (AsyncAPI 2.6 "ES Scorbot Async API"): topics, signals, payloads.

Joint values on the wire are DSR references (the controller's own units); a point is
`[j1 … jN, wait_s]`, the last value being the time to wait before the next move.
"""

import json
from enum import IntEnum

METAINFO_TOPIC = "metainfo"
TRAJECTORY_TOPIC = "EDScorbot/trajectory"
"""Where the robot publishes `[c1..c6, t_us, index]` while streaming over UDP (`[-1, …]` ends)."""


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


class ProtocolError(ValueError):
    """A message that breaks the protocol (the text says what and how to fix it)."""


def encode(signal: Signal, client_id=None, error=False, **fields) -> bytes:
    msg = {"signal": int(signal), "error": bool(error), **fields}
    if client_id is not None:
        msg["client"] = {"id": client_id}
    return json.dumps(msg).encode()


REACHED, POSITION = "reached", "position"
"""`moved` messages: a point the arm settled on, or (every 50 ms while owned) where it is now."""


def encode_moved(client_id, content, error=False, reason=None, state=REACHED) -> bytes:
    """A `moved` message: `{client, error, content: point, state}` (no signal; `state` is a twin extension)."""
    msg = {"client": {"id": client_id}, "error": bool(error), "content": content, "state": state}
    if reason:
        msg["reason"] = reason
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


def check_point(point, limits) -> list:
    """`point` = coordinates `[j1 … jN, wait]` within the joints' DSR `limits` [(lo, hi)] → floats."""
    if isinstance(point, dict):
        point = point.get("coordinates")
    if not isinstance(point, list) or len(point) != len(limits) + 1:
        raise ProtocolError(f"a point has {len(limits)} joint values and a wait time, got {point!r}")
    try:
        values = [float(v) for v in point]
    except (TypeError, ValueError):
        raise ProtocolError(f"point {point!r} holds a non-number") from None
    for k, ((lo, hi), v) in enumerate(zip(limits, values)):
        if not lo <= v <= hi:
            raise ProtocolError(f"joint {k + 1} value {v:g} is outside its DSR range [{lo}, {hi}]")
    if not 0 <= values[-1] <= 3600:
        raise ProtocolError(f"wait {values[-1]:g} s must be in 0..3600")
    return values
