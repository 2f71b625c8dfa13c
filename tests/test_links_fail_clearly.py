"""The first things a lab meets, each one line on stderr and exit code 2, nothing written: a robot
link with nothing at its address, a port already taken, a twin whose broker is not (yet) there, an
output folder that does not exist. Real sockets on 127.0.0.1 (ports chosen free by the OS) and a
real Mosquitto (tests/wire.py)."""

import os
import queue
import socket
import struct
import subprocess
import sys
import threading
from dataclasses import replace
from pathlib import Path

import pytest

import spikearm

from wire import Broker, free_port

UDP = socket.SOCK_DGRAM
RUN = ["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--range", "-60,60"]
HANG_S = 300.0
"""Only bounds a test that would otherwise hang: a line that never comes fails the test."""


@pytest.fixture
def cli_error(capsys, tmp_path, monkeypatch):
    """Run the CLI in `tmp_path` asking for --json, --plot and --gif there; return its one stderr
    line after checking the exit code is 2, stdout is empty and no file was written."""
    from spikearm.cli import main

    monkeypatch.chdir(tmp_path)

    def run(argv, outputs=True):
        extra = ["--json", "out.json", "--plot", "out.png", "--gif", "out.gif"] if outputs else []
        with pytest.raises(SystemExit) as code:
            main([*argv, *extra])
        out, err = capsys.readouterr()
        assert code.value.code == 2, err
        assert err.count("\n") == 1 and err.startswith("spikearm: error: "), err
        assert out == "", out  # no results row
        assert list(tmp_path.iterdir()) == []
        return err

    return run


def test_run_with_no_broker_at_the_mqtt_address_says_so(cli_error):
    port = free_port()
    err = cli_error([*RUN, "--robot", f"mqtt://127.0.0.1:{port}/EDScorbotSim"])
    assert f"no MQTT broker at 127.0.0.1:{port}" in err and f"mosquitto -p {port}" in err
    assert "spikearm twin" in err and "--broker" not in err  # run has no --broker: the broker is in the URL


def test_run_with_nothing_streaming_at_the_udp_address_says_so(cli_error):
    with socket.socket(socket.AF_INET, UDP) as robot:  # the robot's reference port: open, but nothing streams
        robot.bind(("127.0.0.1", 0))
        robot.setblocking(False)
        ref_port, feedback_port = robot.getsockname()[1], free_port(UDP)
        err = cli_error([*RUN, "--robot", f"udp://127.0.0.1:{ref_port}", "--feedback-port", str(feedback_port)])
        with pytest.raises(BlockingIOError):
            robot.recv(64)  # nothing was sent to it
    assert f"no counters from a robot at 127.0.0.1 on this host's UDP port {feedback_port}" in err
    assert f"({ref_port})" in err and "--feedback-port" in err and "spikearm twin" in err


def test_run_whose_feedback_port_is_taken_names_it_and_the_option(cli_error):
    with socket.socket(socket.AF_INET, UDP) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        err = cli_error([*RUN, "--robot", f"udp://127.0.0.1:{free_port(UDP)}", "--feedback-port", str(port)])
    assert f"UDP port {port} on 127.0.0.1 is not free" in err and "--feedback-port" in err


def test_twin_whose_udp_port_is_taken_names_it_and_the_option(cli_error):
    with socket.socket(socket.AF_INET, UDP) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        err = cli_error(["twin", "--broker", f"127.0.0.1:{free_port()}", "--udp-ref-port", str(port),
                         "--udp-feedback-port", str(free_port(UDP))], outputs=False)
    assert f"UDP port {port} on 127.0.0.1 is not free" in err and "--udp-ref-port" in err


@pytest.mark.parametrize("option", ["--plot", "--json", "--gif"])
def test_an_output_in_a_missing_folder_is_refused_before_anything_runs(cli_error, tmp_path, option):
    missing = tmp_path / "no" / "such" / "dir"
    err = cli_error([*RUN, option, str(missing / f"x.{option[2:].replace('plot', 'png')}")], outputs=False)
    assert f"folder '{missing}' does not exist" in err
    assert not (tmp_path / "no").exists()


def _lines(stream):
    """The lines `stream` gives, on a queue (read by a thread: a pipe read blocks)."""
    q = queue.Queue()
    threading.Thread(target=lambda: [q.put(line) for line in stream], daemon=True).start()
    return q


def test_a_twin_with_no_broker_warns_serves_udp_and_reports_the_broker_coming_and_going(tmp_path):
    broker = Broker(tmp_path)  # its port, not yet listening
    with socket.socket(socket.AF_INET, UDP) as host:  # where the twin streams the counters
        host.bind(("127.0.0.1", 0))
        host.settimeout(HANG_S)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(spikearm.__file__).parents[1]),
                                                            os.environ.get("PYTHONPATH", "")])}
        twin = subprocess.Popen([sys.executable, "-m", "spikearm.cli", "twin", "--broker", f"127.0.0.1:{broker.port}",
                                 "--udp-ref-port", str(free_port(UDP)), "--udp-feedback-port",
                                 str(host.getsockname()[1])], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=env)
        try:
            err = _lines(twin.stderr)
            first = err.get(timeout=HANG_S)
            assert first.startswith("spikearm: twin EDScorbotSim: warning: no MQTT broker answers at "
                                    f"127.0.0.1:{broker.port}: serving the UDP link only, retrying"), first
            assert len(struct.unpack("<4f", host.recv(64))) == 4  # the UDP side serves all the same
            broker.start()
            assert f"MQTT broker at 127.0.0.1:{broker.port} is connected" in err.get(timeout=HANG_S)
            broker.stop()
            assert f"MQTT broker at 127.0.0.1:{broker.port} went away" in err.get(timeout=HANG_S)
            assert twin.poll() is None  # still serving
            assert err.empty()  # one line per event, not one per retry
        finally:
            twin.terminate()
            twin.wait(HANG_S)


def test_version(capsys):
    from importlib.metadata import version

    from spikearm.cli import main

    main(["--version"])
    assert spikearm.__version__ == version("spikearm")
    assert capsys.readouterr().out == f"spikearm {spikearm.__version__}\n"


@pytest.mark.parametrize("link", ["udp", "mqtt"])
def test_a_robot_run_says_each_phase_as_it_comes_and_where_the_joint_is(tmp_path, capsys, link):
    """Against the twin: the controller found and the arm homed (MQTT), the loop's steps compiled
    after the link is open (a link that is not there fails before), the joint brought to its first
    point from where it stood, then the run — each a line on stderr, in that order."""
    from spikearm.cli import main

    from test_scorbot import running_twin

    broker = Broker(tmp_path).start()
    try:
        with running_twin(broker) as twin:
            robot = (f"udp://127.0.0.1:{twin.udp_ref_port}" if link == "udp"
                     else f"mqtt://127.0.0.1:{broker.address[1]}/EDScorbotSim")
            main([*RUN, "--mismatch", "0", "--robot", robot, "--feedback-port", str(twin.udp_feedback_port)])
    finally:
        broker.stop()
    out, err = capsys.readouterr()
    phases = [line for line in err.splitlines() if line.startswith("spikearm: ")]
    expected = (["homed"] if link == "mqtt" else []) + ["compiling the loop's steps", "J1 to its first point, -45°",
                                                         "running J1 through [0, 3, 1, 2]"]
    assert len(phases) == len(expected) + (link == "mqtt"), phases
    for line, want in zip(phases[link == "mqtt":], expected):
        assert want in line, (line, want)
    if link == "mqtt":
        assert "controller of 6 joints; taking the arm" in phases[0]
    assert f"against the robot at {robot}" in out


def _edited(table, listed):
    """A lab's edit of a controller's limit table: each driven joint's range narrowed by a tenth
    (its order kept), the first `listed` joints listed."""
    out = [(lo * 0.9, hi * 0.9) if k < 4 else (lo, hi) for k, (lo, hi) in enumerate(table)]
    return [tuple(type(v)(round(x)) if isinstance(v, int) else x for x, v in zip(pair, table[k]))
            for k, pair in enumerate(out)][:listed]


@pytest.mark.parametrize("listed", [6, 4])
@pytest.mark.parametrize("dialect", ["c-cpp", "servitization", "java"])
def test_a_controller_whose_limit_table_a_lab_edited_is_recognised_and_driven(tmp_path, capsys, dialect, listed):
    """Narrowed limits, or only J1–J4 listed: told from what the edit leaves (units, the order of
    minima and maxima), with one warning naming --dialect; the run completes."""
    from spikearm.cli import main
    from spikearm.scorbot import protocol as P
    from spikearm.scorbot.twin import Twin

    broker = Broker(tmp_path).start()
    try:
        with Twin(broker.address, name="EDScorbotSim", udp_ref_port=free_port(UDP), udp_feedback_port=free_port(UDP),
                  home_s=0.2, dialect=replace(P.dialect(dialect), limits=_edited(P.dialect(dialect).limits, listed))) \
                as twin:
            twin.wait_ready()
            main(["run", "--joint", "J1", "--trajectory", "0,1", "--range", "-40,40", "--mismatch", "0", "--robot",
                  f"mqtt://127.0.0.1:{broker.port}/EDScorbotSim", "--json", str(tmp_path / "r.json")])
    finally:
        broker.stop()
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if "no known controller's table" in line]
    assert len(warnings) == 1 and f"read as {dialect} (" in warnings[0] and "--dialect" in warnings[0], err
    joint = __import__("json").loads((tmp_path / "r.json").read_text())["joints"][0]
    assert joint["completed"] and joint["reached"] == [0, 1], joint["reason"]
