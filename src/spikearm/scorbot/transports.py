"""The robot links the remote loop drives: each gives the joint's measured angle and takes its
DSR reference.

A transport has `name`, `angle_deg(timeout_s)` (the latest measured angle in degrees; raises
`NoAnswer` when nothing arrives within `timeout_s`), `command(dsr)` (the reference, DSR units;
the transport decides what goes on the wire) and `close()`."""

from urllib.parse import urlparse

import numpy as np

from ..robot import joints as J
from .client import ArmClient, NoAnswer, UdpLink
from .twin import UDP_JOINTS


def parse_robot(url: str) -> tuple:
    """`udp://HOST[:PORT]` → ("udp", host, port); `mqtt://HOST[:PORT]/NAME` → ("mqtt", host, port, name)."""
    u = urlparse(url)
    if u.scheme == "udp" and u.hostname:
        return "udp", u.hostname, u.port or 25000
    if u.scheme == "mqtt" and u.hostname and u.path.strip("/"):
        return "mqtt", u.hostname, u.port or 1883, u.path.strip("/")
    raise ValueError(f"robot address {url!r}: use udp://HOST[:PORT] (reference port, default 25000) "
                     f"or mqtt://HOST[:PORT]/NAME (broker, robot name)")


class UdpTransport:
    """The UDP link: counters in, references (DSR, J1..J4) out on every tick."""

    def __init__(self, task, host, ref_port=25000, feedback_port=26000):
        if task.joint.name not in UDP_JOINTS:
            raise ValueError(f"{task.joint.name} is not on the UDP link, which carries {', '.join(UDP_JOINTS)}")
        self.j, self.joint = UDP_JOINTS.index(task.joint.name), task.joint
        self.joints = [J.JOINTS[n] for n in UDP_JOINTS]
        self.limits = [(jt.dsr_min, jt.dsr_max) for jt in self.joints]
        self.name = f"udp://{host}:{ref_port}"
        self.link = UdpLink(host, ref_port, feedback_port, self.limits)
        counts = self.link.receive(2.0)
        self.hold = [(c - J.ENCODER_CENTRE) / jt.counts_per_dsr for c, jt in zip(counts, self.joints)]

    def angle_deg(self, timeout_s):
        return (self.link.receive(timeout_s)[self.j] - J.ENCODER_CENTRE) / self.joint.counts_per_deg

    def command(self, dsr):
        target = list(self.hold)
        target[self.j] = float(np.clip(dsr, *self.limits[self.j]))
        self.link.send(target)

    def close(self):
        self.link.close()


class MqttTransport:
    """The controller protocol: takes the arm (home search first), positions from `moved`,
    references as ARM_MOVE_TO_POINT whenever the commanded cell changes."""

    def __init__(self, task, host, port, robot, home_timeout_s=180.0):
        self.joint, self.name = task.joint, f"mqtt://{host}:{port}/{robot}"
        self.client = ArmClient((host, port), robot).open()
        info = self.client.metainfo()
        self.limits = [(jt["minimum"], jt["maximum"]) for jt in info["joints"]]
        self.j = list(J.JOINTS).index(task.joint.name)
        if self.j >= len(self.limits):
            raise ValueError(f"{robot} has {len(self.limits)} joints; {task.joint.name} is not one of them")
        self.client.connect(wait_home_s=home_timeout_s)
        self.hold = [0.0] * len(self.limits)
        self.sent = None

    def angle_deg(self, timeout_s):
        refused = [m for m in iter_queue(self.client.moved) if m["error"]]
        if refused:
            raise RuntimeError(f"{self.name} refused a move: {refused[-1].get('reason')}")
        position = self.client.latest_position(timeout_s)
        return position[self.j] * self.joint.counts_per_dsr / self.joint.counts_per_deg

    def command(self, dsr):
        dsr = float(np.clip(round(dsr), *self.limits[self.j]))
        if dsr != self.sent:
            point = list(self.hold)
            point[self.j] = dsr
            self.client.move(point + [0.0])
            self.sent = dsr

    def close(self):
        try:
            self.client.disconnect()
        except NoAnswer:
            pass
        self.client.close()


def iter_queue(q):
    """Everything waiting in queue `q`, without blocking."""
    while not q.empty():
        yield q.get_nowait()
