"""The paper's whole system: the loop's network on a board — the virtual one, behind samna's calls
and answering in wall-clock time — in closed loop with the twin over UDP and MQTT; the same host
decisions as the model's loop; and each way a run stops early ending it safely."""

import _thread
import json
import threading

import pytest

from spikearm import cli, loop
from spikearm.chip.interface import ModelChip, Target, program
from spikearm.chip.settings import RunSettings
from spikearm.loop.results import LoopSettings
from spikearm.loop.task import network
from spikearm.robot.joints import JOINTS
from spikearm.scorbot import onboard, remote
from spikearm.scorbot.transports import UdpTransport

from lockstep_robot import LockstepRobot
from test_scorbot import running_twin
from wire import Broker, wait_for

POINTS = [0, 3, 1, 2]
J1 = JOINTS["J1"]


@pytest.fixture
def broker(tmp_path):
    b = Broker(tmp_path).start()
    yield b
    b.stop()


def run_cli(tmp_path, robot, *extra):
    out = tmp_path / "run.json"
    cli.main(["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--range", "-60,60", "--chip", "virtual",
              "--robot", robot, "--json", str(out), *extra])
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def tuned_gain():
    """Seed 1 at CV 0.2 tuned on the model (`spikearm tune --seed 1`)."""
    from spikearm.experiments.tune import tune_comparator_shunt

    return tune_comparator_shunt([loop.JointTask(J1, tuple(POINTS), range_deg=(-60.0, 60.0))], seed=1,
                                 mismatch_cv=0.2)[0].chosen


INSTANCES = {"nominal": lambda gain: ["--mismatch", "0"],
             "tuned CV 0.2": lambda gain: ["--seed", "1", "--mismatch", "0.2", "--comparator-shunt-gain",
                                           f"{gain[0]},{gain[1]}"]}


@pytest.mark.parametrize("instance", list(INSTANCES))
@pytest.mark.parametrize("link", ["udp", "mqtt"])
def test_the_board_in_the_loop_completes_and_reports_its_latency(broker, tmp_path, tuned_gain, link, instance,
                                                                  capsys):
    with running_twin(broker) as twin:
        robot = (f"udp://127.0.0.1:{twin.udp_ref_port}" if link == "udp"
                 else f"mqtt://127.0.0.1:{broker.address[1]}/EDScorbotSim")
        got = run_cli(tmp_path, robot, "--feedback-port", str(twin.udp_feedback_port), *INSTANCES[instance](tuned_gain))
    out = capsys.readouterr().out
    assert f"against the robot at {robot} (chip: virtual)" in out and "simulated" not in out  # a robot run ran
    joint, latency = got["joints"][0], got["latency"]
    assert joint["completed"] and joint["reached"] == POINTS
    assert got["settings"]["chip"] == "virtual" and got["settings"]["transport"].startswith(f"{link}://")
    # a tick every 10 ms over the run; each part of the budget measured; overruns counted, not absorbed
    assert latency["ticks"] >= joint["completion_s"] / 0.01 and isinstance(latency["overruns"], int)
    assert all(latency[k]["max"] >= latency[k]["p99"] >= latency[k]["p50"] > 0 for k in
               ("position_in_ms", "events_out_ms", "chip_answer_ms", "reference_out_ms", "work_ms"))
    assert latency["answer_age_ms"]["p50"] >= 1.0  # the board's transport: answers are read a latency late


def test_the_host_loop_on_the_model_decides_as_the_compiled_loop():
    """The host loop (events in, decisions by coupling.host_steps) on the unpaced chip model and a
    lock-step robot reaches the same points as the compiled remote loop, advancing within a tick."""
    task = loop.JointTask(J1, tuple(POINTS), range_deg=(-60.0, 60.0))
    compiled = remote.run_remote(task, LockstepRobot(J1), seed=0, mismatch_cv=0.0, paced=False)
    chip = ModelChip.of(network((task,)), RunSettings(seed=0, mismatch_cv=0.0))
    hosted = onboard.run_on_chip(task, LockstepRobot(J1), chip, LoopSettings(seed=0, mismatch_cv=0.0), paced=False)
    assert hosted.metrics[0].reached == compiled.metrics[0].reached == POINTS
    for (a, _), (b, _) in zip(hosted.advances, compiled.advances):
        assert abs(a - b).max() <= 0.011, (a, b)


def board_run(twin, stop):
    """The loop on the virtual board against `twin` over UDP; `stop(chip)` runs once 3 references are applied."""
    task = loop.JointTask(J1, (0, 3), range_deg=(-60.0, 60.0))
    settings = LoopSettings(seed=0, mismatch_cv=0.0)
    chip = program(network((task,)), settings, Target.parse("virtual"))
    trigger = threading.Thread(target=lambda: (wait_for(lambda: len(twin.udp_applied) >= 3, 60), stop(chip)))
    trigger.start()
    link = UdpTransport(task, "127.0.0.1", twin.udp_ref_port, twin.udp_feedback_port, 0.1)
    try:
        result = onboard.run_on_chip(task, link, chip, settings)
    finally:
        chip.close()
    trigger.join()
    return result, chip


@pytest.mark.parametrize("how,status,reason", [
    ("board", "board silent", "the board stopped answering"),
    ("robot", "no feedback", "no feedback"),
    ("ctrl-c", "interrupted", "Ctrl-C"),
])
def test_every_early_stop_holds_the_reference_closes_up_and_says_why(broker, how, status, reason):
    with running_twin(broker) as twin:
        stops = {"board": lambda chip: setattr(chip.board, "stopped", True), "robot": lambda chip: twin.stop(),
                 "ctrl-c": lambda chip: _thread.interrupt_main()}
        result, chip = board_run(twin, stops[how])
        applied = twin.udp_applied
    m = result.metrics[0]
    assert result.status == (status,) and not m.completed and reason in m.reason
    assert chip.board._sim is not None or how == "board"  # programmed all along; closed, not reset
    last_command = result.command_cell[-1, 0]
    held = applied[-1][1][0]  # the twin's last applied J1 reference: the loop's last, not home
    assert held == pytest.approx(round(result.tasks[0].cell_centre_deg(int(last_command)) * J1.dsr_per_deg), abs=1)
    assert len(result.t_s) >= 1 and result.latency is not None


def test_tuning_on_the_virtual_board_finds_the_setting_tuning_on_the_model_finds():
    """The same instance (seed 1, CV 0.2) scanned at gains either side of its window and inside it:
    every tuning trajectory completes, or not, alike — the board path reading only monitored spikes."""
    from spikearm.experiments.tune import tune_comparator_shunt

    task = loop.JointTask(J1, (0, 1, 2, 3), range_deg=(-60.0, 60.0))
    values = (18, 23, 27, 34)
    model, board = (tune_comparator_shunt([task], seed=1, mismatch_cv=0.2, fine_values=values,
                                          target=Target.parse(kind))[0] for kind in ("model", "virtual"))
    assert {all(row) for row in model.completed} == {True, False}  # the scan has both outcomes: it can differ
    assert board.completed == model.completed and board.chosen == model.chosen
    assert (board.chip, model.chip) == ("virtual", "model")


def test_tuning_stops_when_the_board_falls_silent(monkeypatch):
    """A board unplugged mid-scan ends the scan with its reason, not with every later value failed."""
    from spikearm.experiments import tune

    def unplugged_soon(*args):
        chip = program(*args)
        threading.Timer(1.0, lambda: setattr(chip.board, "stopped", True)).start()
        return chip

    monkeypatch.setattr(tune, "program", unplugged_soon)
    task = loop.JointTask(J1, (0, 1, 2, 3), range_deg=(-60.0, 60.0))
    with pytest.raises(RuntimeError, match=r"tune on virtual stopped at DESC_IGAIN_P \(0, 25\): the board stopped"):
        tune.tune_comparator_shunt([task], seed=1, mismatch_cv=0.2, fine_values=(25, 26),
                                   target=Target.parse("virtual"))
