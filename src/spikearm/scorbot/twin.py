"""Digital twin of the ED-Scorbot controllers: both host interfaces, backed by the simulated arm,
paced to wall-clock time, behaving as the real controllers do.

MQTT (`protocol.py`, in one of its dialects; ED_Scorbot_Servitization's by default): points in
degrees, `moved` with `{"coordinates"}` once per point, one owner at a time, silent refusals (a
second client's connect, a non-owner's command get no answer; `refused` lists them), and what
each controller does with a request as its source says (`BEHAVIOURS`: when a move is answered,
what makes it ignore one, which joints the home search brings to zero in which order and how
long it takes, whether a disconnect homes). Requests are handled one at a time, in order, as a
controller's MQTT callback does; a home search, move or trajectory runs in a thread of its own
(`pthread_create`) unless the dialect runs it to its end first.

UDP (the lab bridge, `udp_sendRef.py`): 4 × float32 references in on `udp_ref_port` from
`feedback_host` while no MQTT client owns the arm, the first packet dropped, each
`int()`-truncated and applied `udp_apply_s` after the previous one; 4 × float32 encoder counters
out every `udp_feedback_period_s` to `feedback_host` on `udp_feedback_port`.

Extras, only when asked for (`extras`): "position-stream" (where the arm is, on `moved` every
50 ms with `"state": "position"`), "error-replies" (`error: true` and a `reason` on a refusal).
"""

import json
import math
import queue
import socket
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import paho.mqtt.client as mqtt

from ..loop import coupling as C
from ..loop.coupling import Coupling
from ..loop.faults import NO_FAULTS
from ..robot import joints as J
from ..robot import model as M
from . import protocol as P
from .client import PASSWORD_ENV, PASSWORD_FILE_ENV, Access, Unreachable, bind
from .protocol import Signal

UDP_FORMAT = "<4f"
TICK_S = 0.01
"""Wall-clock pacing: the arm advances in 10 ms ticks of 0.1 ms steps."""
ARRIVED_DSR = 3.0
"""A joint has settled when it is within this many DSR units of its reference and slow."""
HOME_JOINT_MAX_S = 2.0
"""The longest the home search waits for one joint to settle at its zero (s)."""
HOME_ORDER = ("J3", "J2", "J1", "J4")
EXTRAS = ("position-stream", "error-replies")
NAME = "EDScorbotSim"
"""The twin's robot name (the simulated controllers' own)."""
HOME_S = 2.0
"""The twin's home search time where the controller searches for real (s); the real arm takes 15 s or more."""
DIALECT = "servitization"
"""The twin speaks as the newest real-arm controller unless told otherwise."""
HISTORY = 1000
"""How many entries `executed`, `refused` and `udp_applied` keep (the newest)."""


@dataclass(frozen=True)
class Behaviour:
    """What one family of controllers does with requests, read from its source (times: the arm's s)."""

    move_s: float
    """A move's `moved` goes out this long after the move (the `usleep` before the read-back)."""
    point_s: float
    """Each trajectory point takes this long; NaN: the point's own wait."""
    home_s: float
    """The home search's time (`--home-s` overrides it)."""
    ignores_while: frozenset
    """What makes it ignore a move or trajectory while it runs ("move", "trajectory")."""
    homes_on_disconnect: bool
    """Any client's ARM_DISCONNECT starts a home search (its thread starts outside the owner check)."""
    runs_inline: frozenset
    """What runs to its end before the next request is read (Java sleeps in its MQTT callback)."""
    status_client: str
    """Who ARM_STATUS names: "owner" (none when free), "empty" (`{"id": ""}`) or "absent" (no client)."""
    home_order: tuple = HOME_ORDER
    """The joints the home search brings to their zero, in order."""


BEHAVIOURS = {
    "servitization": Behaviour(2.0, math.nan, HOME_S, frozenset({"move", "trajectory"}), True, frozenset(), "empty"),
    "c-cpp": Behaviour(2.0, 2.0, 4.0, frozenset(), False, frozenset(), "absent"),
    "mocked": Behaviour(0.125, math.nan, HOME_S, frozenset(), False, frozenset(), "absent", ("J2", "J3", "J1")),
    "java": Behaviour(1.0, 1.0, 4.0, frozenset(), False, frozenset({"home", "move"}), "owner"),
}
"""ED_Scorbot_Servitization: `usleep(2000000)` then readJoints; a move or trajectory ignored while
`executing_trajectory` (set by both), not while homing; homes after every ARM_DISCONNECT (and 15 s for
the PIDs on the real arm). edscorbot-c-cpp's simulator: a thread per move, `usleep(2000000)` then the
echo; 2 s per trajectory point; home `usleep(4000000)`. mocked_server: a thread per move,
`usleep(DEFAULT_SLEEP)` (125 ms), home J2, J3, J1 (J4 stays). edscorbot-java-mqtt:
`Thread.sleep(1000)` per point and `Thread.sleep(4000)` for home, in its MQTT callback; ARM_STATUS
names the owner."""


def _checked(dialect, extras, home_s, udp_apply_s, udp_feedback_period_s) -> tuple:
    """A twin's dialect (a name, or a Dialect with an edited table) and home search time (s; None:
    the dialect's), or a clear error for a setting out of range."""
    unknown = set(extras) - set(EXTRAS)
    if unknown:
        raise ValueError(f"unknown twin extras {sorted(unknown)}; known: {', '.join(EXTRAS)}")
    dialect = P.dialect(dialect) if isinstance(dialect, str) else dialect
    home_s = BEHAVIOURS[dialect.name].home_s if home_s is None else home_s
    if not (home_s >= 0 and udp_apply_s >= 0 and udp_feedback_period_s > 0):
        raise ValueError(f"home_s {home_s!r}, udp_apply_s {udp_apply_s!r} must be ≥ 0 s and "
                         f"udp_feedback_period_s {udp_feedback_period_s!r} > 0 s")
    if not len(P.DRIVEN_JOINTS) <= len(dialect.limits) <= len(J.JOINTS):
        raise ValueError(f"a twin's limit table lists {len(dialect.limits)} joints: give 4..6")
    return dialect, home_s


class Twin:
    """A simulated ED-Scorbot serving the MQTT controller protocol on `broker` and the UDP link;
    `home_s` (s) scales the home search (None: the dialect's time). With no broker there it serves
    the UDP link alone and paho retries the broker (`say` is told). `dialect`: a family's name, or
    its Dialect with a lab's edited limit table (`dataclasses.replace(P.dialect(name), limits=…)`,
    J1–J4 at least: a point then holds a value per joint listed)."""

    def __init__(self, broker=("127.0.0.1", P.MQTT_PORT), name=NAME, udp_ref_port=P.UDP_REF_PORT,
                 udp_feedback_port=P.UDP_FEEDBACK_PORT, udp_host="127.0.0.1", home_s=None, feedback_host="127.0.0.1",
                 dialect=DIALECT, extras=(),
                 udp_apply_s=P.UDP_APPLY_S, udp_feedback_period_s=TICK_S, faults=NO_FAULTS):
        self.dialect, home_s = _checked(dialect, extras, home_s, udp_apply_s, udp_feedback_period_s)
        self.behaviour = BEHAVIOURS[self.dialect.name]
        self.name, self.broker, self.extras = name, broker, frozenset(extras)
        self.joints = list(J.JOINTS.values())
        self.limits = [(j.dsr_min, j.dsr_max) for j in self.joints]
        self.home_s, self.udp_apply_s = float(home_s), float(udp_apply_s)
        self.udp_ref_port, self.udp_feedback_port, self.udp_host = udp_ref_port, udp_feedback_port, udp_host
        self.feedback_host = feedback_host
        self._controller_ip = P.host_ip(feedback_host, "feedback host")
        self._feedback_ticks = max(1, round(udp_feedback_period_s / TICK_S))
        self._p = M.parameters(self.joints)
        self._s = M.initial_state(self.joints)
        self._refs = np.zeros(len(self.joints))
        self._current_point = []  # the move's point an echo reports (edscorbot-c-cpp's global current_point)
        self._lock = threading.Lock()
        self._jobs = []  # (kind, cancel event) of the home searches, moves and trajectories under way
        self._inbox = queue.Queue()  # the requests, handled one at a time as they came
        self._stop = threading.Event()
        self.owner = None
        self.homed = False
        self._executed, self._refused, self._udp_applied = (deque(maxlen=HISTORY) for _ in range(3))
        self.rejected_udp = 0
        self.ticks = 0
        """Physics ticks run so far (TICK_S of simulated time each)."""
        self._udp_first = True
        self._mqtt = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"{name}-controller")
        self._mqtt.on_connect = self._on_connect
        self._mqtt.on_message = self._on_message
        self._mqtt.on_subscribe = lambda *a: self.ready.set()
        self._mqtt.on_disconnect = self._on_disconnect
        self._mqtt.on_connect_fail = self._on_connect_fail
        self.say = None
        """Where the twin reports its broker failing, connecting and going away (a function taking one
        line; None: silent). Set it before `start`."""
        self._broker_down = False  # a lost or failed connection reported, and none since
        self._mqtt.reconnect_delay_set(0.1, 1.0)
        self._mqtt.suppress_exceptions = True  # a failing callback must not end the network loop
        self.access = Access()
        """How the twin logs in to its broker (client.Access: a user, TLS); set it before `start`."""
        self.ready = threading.Event()
        """Set once the twin listens on its topics."""
        self._threads = []
        self.faults = faults.on_the_arm()
        """What goes wrong on this arm (loop.faults, as the simulated loop has it), seeded: noise on
        or a frozen encoder count and a gap in what it reports, late counters, lost reference packets."""
        self._fault_steps = Coupling().steps(TICK_S, self.faults)
        self._sensed = C.new_flow([0] * len(self.joints), 1, 1, self._fault_steps)
        self._reported = None  # the counts as last reported (faults included), per joint
        self.lost_refs = 0
        """Reference packets lost to the fault drop_ref."""

    # ----- life cycle
    def start(self):
        """Serve; a TLS broker whose certificate is not trusted raises client.Untrusted (one with
        none there yet is retried, as a plain one)."""
        self.access.apply(self._mqtt)
        try:
            self.access.check_tls(*self.broker, 2.0)
        except Unreachable:
            pass  # no broker there yet: the UDP link alone, retried (_on_connect_fail)
        self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        bind(self._udp, (self.udp_host, self.udp_ref_port), "--udp-ref-port")
        self._udp.settimeout(0.1)
        self._out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._mqtt.connect_async(*self.broker)
        self._mqtt.loop_start()
        for target in (self._physics, self._controller, self._udp_receiver):
            th = threading.Thread(target=target, daemon=True, name=f"twin-{target.__name__}")
            th.start()
            self._threads.append(th)
        return self

    def stop(self):
        self._stop.set()
        for th in self._threads:
            th.join(2.0)
        self._mqtt.loop_stop()
        self._mqtt.disconnect()
        self._udp.close()
        self._out.close()

    def wait_ready(self, timeout_s=10.0):
        """Block until the twin listens on the broker; TimeoutError naming the broker otherwise."""
        if not self.ready.wait(timeout_s):
            raise TimeoutError(f"twin {self.name}: no MQTT broker answered at {self.broker[0]}:{self.broker[1]} "
                               f"within {timeout_s:g} s; start one (e.g. mosquitto -p {self.broker[1]})")
        return self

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

    def references_dsr(self) -> np.ndarray:
        """The reference each joint's SPID is driven to now, DSR units."""
        with self._lock:
            return self._refs.copy()

    def counts(self) -> np.ndarray:
        with self._lock:
            return np.array([M.encoder_count(self._p, self._s, k) for k in range(len(self.joints))])

    @property
    def busy(self) -> bool:
        """A home search, move or trajectory is under way (requests for motion are ignored)."""
        with self._lock:
            return bool(self._jobs)

    def angles_deg(self) -> list:
        """The joints' angles as the controllers read them back (`count_to_angle`)."""
        return [P.reported_deg(float(c), j) for c, j in zip(self.reported_counts(), self.joints)]

    def reported_counts(self) -> np.ndarray:
        """The encoder counts as the arm reports them: with its encoder's faults, once it has run."""
        with self._lock:
            reported = self._reported
        return self.counts() if reported is None else reported.copy()

    def _sense(self, tick) -> bool:
        """The encoder counts at physics tick `tick` through the fault model (loop.coupling.sense,
        its draws on this thread's generator); whether they reach the host (not in a feedback gap)."""
        counts = self.counts()
        reach = True
        for k, c in enumerate(counts):
            reach = C.sense(k, tick, float(c), 0.0, self._fault_steps, self._sensed) and reach
        with self._lock:
            self._reported = self._sensed.sensed.copy()
        return reach

    # ----- MQTT
    def _on_connect(self, client, userdata, flags, reason, properties):
        if reason.is_failure:  # not let in: retrying would not change it
            self._say(f"error: the MQTT broker at {self._broker()} does not let {self.access.whom()} in "
                      f"({reason}): serving the UDP link only; check the user and its password "
                      f"({PASSWORD_ENV} or {PASSWORD_FILE_ENV})")
            client.disconnect()
            return
        client.subscribe([(P.METAINFO_TOPIC, 1), (P.commands_topic(self.name), 1)])
        if self._broker_down:
            self._broker_down = False
            self._say(f"the MQTT broker at {self._broker()} is connected: serving the controller protocol again")

    def _on_connect_fail(self, client, userdata):
        if not self._broker_down:
            self._broker_down = True
            self._say(f"warning: no MQTT broker answers at {self._broker()}: serving the UDP link only, retrying "
                      f"(start one there, e.g. mosquitto -p {self.broker[1]}, or give --broker HOST:PORT)")

    def _on_disconnect(self, client, userdata, flags, reason, properties):
        self.ready.clear()
        if not self._stop.is_set() and not self._broker_down:
            self._broker_down = True
            self._say(f"warning: the MQTT broker at {self._broker()} went away ({reason}): serving the UDP link only, "
                      f"retrying")

    def _broker(self):
        return f"{self.broker[0]}:{self.broker[1]}"

    def _say(self, line):
        if self.say:
            self.say(f"twin {self.name}: {line}")

    def _publish(self, topic, payload):
        self._mqtt.publish(topic, payload, qos=1)

    def _reply(self, signal, cid, error=False, **fields):
        self._publish(P.commands_topic(self.name), P.encode(signal, cid, **{self.dialect.error_field: error}, **fields))

    @property
    def executed(self) -> list:
        """(client, coordinates) of the `moved` replies sent, in order: a copy, safe to read while
        the twin serves (list() of a deque is one step under the GIL)."""
        return list(self._executed)

    @property
    def refused(self) -> list:
        """(signal name, client, reason) of the requests ignored, in order: a copy."""
        return list(self._refused)

    @property
    def udp_applied(self) -> list:
        """(monotonic s, references) of the UDP packets applied, in order: a copy."""
        return list(self._udp_applied)

    def _moved(self, cid, values, error=False, **fields):
        msg = {"client": {"id": cid or ""}, self.dialect.error_field: error,
               "content": {"coordinates": values} if values is not None else None, **fields}
        self._publish(P.moved_topic(self.name), json.dumps(msg).encode())

    def _refuse(self, sig, cid, reason):
        self._refused.append((sig.name, cid, reason))
        if "error-replies" not in self.extras:
            return
        if sig in (Signal.ARM_MOVE_TO_POINT, Signal.ARM_APPLY_TRAJECTORY):
            self._moved(cid, None, True, reason=reason)
        else:
            answer = {Signal.ARM_CONNECT: Signal.ARM_CONNECTED, Signal.ARM_DISCONNECT: Signal.ARM_DISCONNECTED,
                      Signal.ARM_CANCEL_TRAJECTORY: Signal.ARM_CANCELED_TRAJECTORY}.get(sig, Signal.ARM_STATUS)
            self._reply(answer, cid, True, reason=reason)

    def _on_message(self, client, userdata, message):
        self._inbox.put(message)

    def _controller(self):
        """Handle the requests one at a time, in the order they came (a controller's MQTT callback)."""
        while not self._stop.is_set():
            try:
                message = self._inbox.get(timeout=0.1)
            except queue.Empty:
                continue
            try:
                msg = P.decode(message.payload)
            except P.ProtocolError:
                continue  # controllers ignore what they cannot parse
            try:
                self._handle(message.topic, msg)
            except P.ProtocolError as err:
                self._refuse(msg["signal"], P.client_id(msg), str(err))
            except Exception as err:  # never stop serving
                self._refuse(msg["signal"], P.client_id(msg), f"internal error: {type(err).__name__}: {err}")

    def metainfo(self) -> dict:
        """What this twin answers ARM_GET_METAINFO with, exactly as its dialect's controllers send it."""
        joints = [{"minimum": lo, "maximum": hi} for lo, hi in self.dialect.limits]
        return {"signal": int(Signal.ARM_METAINFO), "name": self.name, "joints": joints}

    def _handle(self, topic, msg):
        sig, cid = msg["signal"], P.client_id(msg)
        if topic == P.METAINFO_TOPIC:
            if sig == Signal.ARM_GET_METAINFO:
                self._publish(P.METAINFO_TOPIC, json.dumps(self.metainfo()).encode())
            return
        if sig not in P.REQUESTS:
            return  # our own answers come back on the same topic
        with self._lock:
            owner = self.owner
        if sig == Signal.ARM_CHECK_STATUS:
            self._reply(Signal.ARM_STATUS, {"owner": owner, "empty": "", "absent": None}[self.behaviour.status_client])
        elif not cid:
            raise P.ProtocolError(f"{sig.name} needs client: {{id}}, a string of 1 to {P.MAX_CLIENT_ID} characters")
        elif sig == Signal.ARM_CONNECT:
            if owner is not None:
                raise P.ProtocolError(f"the arm is owned by {owner!r}")
            with self._lock:
                self.owner = cid
            self._reply(Signal.ARM_CONNECTED, cid)
            self._launch("home")
        elif sig == Signal.ARM_DISCONNECT:
            if owner == cid:
                with self._lock:
                    self.owner = None
                self._reply(Signal.ARM_DISCONNECTED, cid)
            if self.behaviour.homes_on_disconnect:
                self._launch("home")
            if owner != cid:
                raise P.ProtocolError(f"client {cid!r} does not own the arm (owner: {owner!r})")
        elif owner != cid:
            raise P.ProtocolError(f"client {cid!r} does not own the arm (owner: {owner!r})")
        elif sig == Signal.ARM_CANCEL_TRAJECTORY:
            with self._lock:
                for kind, cancel in self._jobs:
                    if kind == "trajectory":
                        cancel.set()
            self._reply(Signal.ARM_CANCELED_TRAJECTORY, cid)
        elif sig == Signal.ARM_MOVE_TO_POINT:
            self._launch("move", cid, self._point(msg.get("point")))
        else:
            traj = msg.get("trajectory")
            raw = traj.get("points") if isinstance(traj, dict) else None
            if not isinstance(raw, list) or not raw:
                raise P.ProtocolError("trajectory must be {points: [point, ...]} with at least one point")
            self._launch("trajectory", cid, [self._point(p) for p in raw])

    def _point(self, point):
        """(references J1–J4, wait s, coordinates) of a point on the wire; ProtocolError if unusable:
        a reference outside its DSR limits, a joint the controller passes through outside its
        metainfo limits, a wait outside [0, MAX_WAIT_S]."""
        values = P.coordinates(point)
        listed = len(self.dialect.limits)
        if len(values) != listed + 1:  # a value per joint metainfo lists, and the wait
            raise P.ProtocolError(f"a point has {listed} joint values and a wait, got {P.short(values)}")
        for v, jt, lim in zip(values, self.joints, self.dialect.limits):
            if P.converts(jt, self.dialect):
                ref = P.to_ref(v, jt, self.dialect)
                if not jt.dsr_min <= ref <= jt.dsr_max:
                    raise P.ProtocolError(f"{jt.name} reference {ref} DSR is outside its limits "
                                          f"[{jt.dsr_min}, {jt.dsr_max}]")
            elif not min(lim) <= v <= max(lim):
                raise P.ProtocolError(f"{jt.name} value {v:g} is outside its limits {lim}")
        refs = [P.to_ref(v, jt, self.dialect) for v, jt in zip(values, self.joints[:len(P.DRIVEN_JOINTS)])]
        return refs, P.point_wait_s(values[-1], self.dialect), values

    # ----- motion
    def _launch(self, kind, *args):
        """Start a home search, move or trajectory as the dialect's controller does: in a thread of
        its own, or to its end before the next request (`runs_inline`). A move or trajectory is
        ignored (ProtocolError) while what the dialect `ignores_while` runs. Nothing stops another
        job: jobs at once each set the references as they go, the last one set holding."""
        job = (kind, threading.Event())
        with self._lock:
            if kind != "home" and self.behaviour.ignores_while & {k for k, _ in self._jobs}:
                raise P.ProtocolError("the arm is moving; the request is ignored")
            if kind == "home":
                self.homed = False
            self._jobs.append(job)
        if kind in self.behaviour.runs_inline:
            self._run(job, args)
        else:
            threading.Thread(target=self._run, args=(job, args), daemon=True, name=f"twin-{kind}").start()

    def _run(self, job, args):
        try:
            getattr(self, f"_run_{job[0]}")(job, *args)
        finally:
            self._done(job)

    def _done(self, job):
        """`job` is over: the arm takes the next request even before its last answer has gone out
        (a client may send it the moment that answer arrives)."""
        with self._lock:
            if job in self._jobs:
                self._jobs.remove(job)

    def _run_home(self, job):
        with self._lock:
            owner = self.owner  # whom ARM_HOME_SEARCHED names: the owner when the search starts
        names = [j.name for j in self.joints]
        order = self.behaviour.home_order
        for name in order:
            k = names.index(name)
            with self._lock:
                self._refs[k] = 0.0
            share_s = self.home_s / len(order)
            if not self._settle([k], share_s, max(HOME_JOINT_MAX_S, share_s), job[1]):
                return
        self._done(job)
        with self._lock:
            self.homed = all(kind != "home" for kind, _ in self._jobs)
        self._reply(Signal.ARM_HOME_SEARCHED, owner or "")

    def _run_move(self, job, cid, point):
        """One move: its references, then `moved` after the move time, echoing the point the last
        move set, which the echo then clears (as c-cpp's threads share `current_point`: two moves
        at once answer the second point, then an empty one)."""
        refs, _, values = point
        with self._lock:
            self._refs[:len(refs)] = refs
            self._current_point = values
        if self._hold(self.behaviour.move_s, job[1]):
            self._done(job)
            with self._lock:
                values, self._current_point = self._current_point, []
            self._report(cid, values)

    def _run_trajectory(self, job, cid, points):
        for k, (refs, wait_s, values) in enumerate(points):
            with self._lock:
                self._refs[:len(refs)] = refs
            point_s = self.behaviour.point_s
            if not self._hold(wait_s if math.isnan(point_s) else point_s, job[1]):
                return
            if k == len(points) - 1:
                self._done(job)
            self._report(cid, values)

    def _report(self, cid, values):
        """`moved` for a point reached: the point echoed, or J1–J4 read from the counters (J5, J6 unset)."""
        if self.dialect.readback == "encoder":
            n = len(P.DRIVEN_JOINTS)
            values = self.angles_deg()[:n] + [None] * (len(self.dialect.limits) - n)  # a value per joint listed
        self._executed.append((cid, values))
        self._moved(cid, values)

    def _hold(self, seconds, cancel) -> bool:
        """Wait `seconds` of the arm's own time; False when cancelled or stopped."""
        return self._settle([], seconds, seconds, cancel)

    def _settle(self, joints, at_least_s, at_most_s, cancel) -> bool:
        """Wait `at_least_s`, then until `joints` are on their references and still, or `at_most_s`
        in all, in the arm's own time (ticks run, so a starved machine slows the arm, not the move);
        False when cancelled or stopped."""
        joints = list(joints)
        with self._lock:
            start = self.ticks
        while not self._stop.is_set() and not cancel.is_set():
            with self._lock:
                elapsed_s = (self.ticks - start) * TICK_S
                omega = np.abs(np.rad2deg(self._s.omega_rad_s[joints]))
                refs = self._refs[joints].copy()
            if elapsed_s >= at_most_s:
                return True
            near = np.all(np.abs(self.positions_dsr()[joints] - refs) <= ARRIVED_DSR)
            if near and np.all(omega < J.STOP_SPEED_DEG_S) and elapsed_s >= at_least_s:
                return True
            time.sleep(0.005)
        return False

    def _physics(self):
        C.seed_faults(self.faults.seed)
        n = int(round(TICK_S / M.PHYSICS_DT_S))
        k = len(self.joints)
        th, vo, ds = np.zeros((n, k)), np.zeros((n, k)), np.zeros((n, k))
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                refs = np.tile(self._refs, (n, 1))
                M.advance(self._p, self._s, refs, n, M.PHYSICS_DT_S, th, vo, ds)
                self.ticks += 1
                ticks = self.ticks
            reach = self._sense(ticks) if self.faults.any else True
            if ticks % self._feedback_ticks == 0 and reach:
                self._stream()
            if ticks % 5 == 0 and "position-stream" in self.extras:
                self._report_position()
            next_t += TICK_S
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()  # behind: do not try to catch up in a burst

    def _report_position(self):
        with self._lock:
            owner, homed = self.owner, self.homed
        if owner is not None and homed:
            self._moved(owner, [round(a, 3) for a in self.angles_deg()], state=P.POSITION_STATE)

    # ----- UDP
    def _udp_receiver(self):
        C.seed_faults(self.faults.seed + 1)
        names = [j.name for j in self.joints]
        idx = [names.index(n) for n in P.DRIVEN_JOINTS]
        while not self._stop.is_set():
            try:
                data, address = self._udp.recvfrom(64)
            except (socket.timeout, OSError):
                continue
            if not self.from_controller(address):
                self.rejected_udp += 1
                continue
            if self._udp_first:  # the bridge's first packet only starts its clock
                self._udp_first = False
                continue
            if len(data) != struct.calcsize(UDP_FORMAT):
                self.rejected_udp += 1
                continue
            values = struct.unpack(UDP_FORMAT, data)
            refs = [int(v) if math.isfinite(v) else None for v in values]
            ok = all(r is not None and self.limits[i][0] <= r <= self.limits[i][1] for i, r in zip(idx, refs))
            with self._lock:
                taken = self.owner is not None or bool(self._jobs)
            if not ok or taken:
                self.rejected_udp += 1  # out of limits, or an MQTT client owns the arm or moves it now
                continue
            if C.lost(self.faults.drop_ref):
                self.lost_refs += 1  # a reference packet lost on the way (fault drop_ref)
                continue
            if self._stop.wait(self.udp_apply_s):
                return
            with self._lock:
                self._refs[idx] = refs
            self._udp_applied.append((time.monotonic(), refs))

    def from_controller(self, address) -> bool:
        """Whether a reference packet from `address` (ip, port) may drive the arm: the host the
        counters go to does, from any port (its own choice); no other host."""
        return address[0] == self._controller_ip

    def _stream(self):
        """The J1–J4 counters to the host, as the bridge forwards them (UDP)."""
        counts = self.reported_counts()
        names = [j.name for j in self.joints]
        udp = [counts[names.index(n)] for n in P.DRIVEN_JOINTS]
        if self.faults.jitter_ms > 0 and self._stop.wait(C.late_s(self.faults.jitter_ms)):
            return
        try:
            self._out.sendto(struct.pack(UDP_FORMAT, *udp), (self.feedback_host, self.udp_feedback_port))
        except OSError:
            pass
