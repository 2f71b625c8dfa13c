"""Real things on loopback for the wire tests: free ports and a Mosquitto broker."""

import shutil
import socket
import subprocess
import time

import pytest


def free_port(kind=socket.SOCK_STREAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_free(port):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class Broker:
    """A real Mosquitto on 127.0.0.1 (apt-get install mosquitto), restartable on the same port."""

    def __init__(self, tmp_path, port=None):
        exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
        if not shutil.which(exe):
            pytest.fail("mosquitto is not installed: apt-get install mosquitto")
        self.exe, self.port = exe, port or free_port()
        self.conf = tmp_path / "mosquitto.conf"
        self.conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
        self.proc = None

    def start(self):
        self.proc = subprocess.Popen([self.exe, "-c", str(self.conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), 0.2).close()
                return self
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self):
        self.proc.terminate()
        self.proc.wait(5)

    @property
    def address(self):
        return ("127.0.0.1", self.port)


def wait_for(condition, timeout_s=20.0, what="the condition"):
    """Poll `condition` until true; the timeout only bounds a failure."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {timeout_s:g} s")
        time.sleep(0.01)
