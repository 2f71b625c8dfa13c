"""The worked example a lab starts from (examples/first_loop.py), run as written, so it never goes stale."""

import importlib.util
import json
from pathlib import Path

from wire import free_port

EXAMPLE = Path(__file__).parent.parent / "examples" / "first_loop.py"


def test_the_first_loop_example_goes_from_a_failing_chip_to_the_arm(tmp_path):
    """Seed 8, CV 0.2: the paper's network requests cell 2 early; the robust one and the calibrated
    paper's network complete, in simulation and against the twin over UDP, and the configuration
    written holds the calibrated kicks."""
    spec = importlib.util.spec_from_file_location("first_loop", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    udp = __import__("socket").SOCK_DGRAM
    steps = example.first_loop(tmp_path, free_port(udp), free_port(udp), ("127.0.0.1", free_port()))
    paper, robust, calibration = steps["paper"].metrics[0], steps["robust"].metrics[0], steps["calibration"]
    assert not paper.completed and paper.premature_advances == 1
    assert robust.completed and calibration.ok
    for name in ("simulated", "twin"):
        m = steps[name].metrics[0]
        assert m.completed and m.reached == [0, 3, 1, 2], (name, m.reason)
    assert steps["twin"].settings.transport.startswith("udp://127.0.0.1:")
    assert steps["exported"].neurons == 38 and (tmp_path / "config.json").stat().st_size > 0
    assert json.loads((tmp_path / "cal.json").read_text())["kick_bits"] == list(calibration.kick_bits)
    assert {p.name for p in tmp_path.glob("*.png")} == {"paper_untuned.png", "calibrated.png", "twin.png"}
