"""A lab's first closed loop with spikearm, from its own joint to the arm (python examples/first_loop.py [OUT]).

1. the loop for the lab's joint: its range split into coarse and fine cells, points to visit;
2. simulated on a mismatched chip instance (20 % device mismatch), the paper's network untuned
   and the robust one;
3. the paper's network calibrated for that chip from its answers to bursts;
4. exported as the chip's configuration, as a board is programmed with it;
5. run in real time against the arm's digital twin over the UDP link, as against the real arm.

Each step names the `spikearm` command that does the same. Figures and files go to OUT
(default: first_loop/).
"""

import sys
from dataclasses import replace
from pathlib import Path

from spikearm import loop, plots
from spikearm.chip.settings import RunSettings
from spikearm.experiments.board import export
from spikearm.experiments.calibrate_chip import calibrate_chip
from spikearm.network.parameters import PRESETS
from spikearm.robot.joints import JOINTS
from spikearm.scorbot import protocol, remote
from spikearm.scorbot.twin import Twin

SEED, MISMATCH_CV = 8, 0.2
"""The chip instance: its frozen mismatch draw and the device mismatch (coefficient of variation)."""


def first_loop(out: Path, ref_port=protocol.UDP_REF_PORT, feedback_port=protocol.UDP_FEEDBACK_PORT,
               broker=("127.0.0.1", protocol.MQTT_PORT)) -> dict:
    """Every step above (the twin on UDP `ref_port` and `feedback_port`; it serves MQTT on `broker`
    too if one runs there); returns each step's result by name."""
    out.mkdir(parents=True, exist_ok=True)
    # 1. J1 over -60..60 deg: 4 coarse cells of 4 fine ones, commanded one cell ahead; a trajectory
    #    with two turns (spikearm run --joint J1 --range -60,60 --coarse 4 --fine 4 --offset 1 ...)
    task = loop.JointTask(JOINTS["J1"], (0, 3, 1, 2), coarse=4, fine=4, offset=1, range_deg=(-60.0, 60.0))
    # 2. on chip instance SEED: the paper's network (--preset paper), then the robust one (the default)
    paper = loop.run([task], "snn", SEED, MISMATCH_CV)
    robust = loop.run([replace(task, redundancy=PRESETS["robust"])], "snn", SEED, MISMATCH_CV)
    plots.save(plots.plot(paper), out / "paper_untuned.png")
    # 3. the paper's network calibrated for this chip (spikearm calibrate-chip --seed 8 --out cal.json)
    calibration = calibrate_chip(task, RunSettings(SEED, MISMATCH_CV))
    calibration.write(out / "cal.json")
    calibrated = calibration.calibrated(task)
    simulated = loop.run([calibrated], "snn", SEED, MISMATCH_CV)  # spikearm run ... --calibrated cal.json
    plots.save(plots.plot(simulated), out / "calibrated.png")
    # 4. its DYNAP-SE2 configuration (spikearm export --calibrated cal.json --out config.json)
    exported = export(out / "config.json", tasks=[calibrated])
    # 5. against the twin over UDP (spikearm twin, then spikearm run ... --robot udp://127.0.0.1)
    with Twin(broker, udp_ref_port=ref_port, udp_feedback_port=feedback_port, home_s=0.2):
        on_arm = remote.run_udp(calibrated, "127.0.0.1", ref_port, feedback_port, seed=SEED, mismatch_cv=MISMATCH_CV)
    plots.save(plots.plot(on_arm), out / "twin.png")
    return {"paper": paper, "robust": robust, "calibration": calibration, "simulated": simulated,
            "exported": exported, "twin": on_arm}


if __name__ == "__main__":
    steps = first_loop(Path(sys.argv[1] if len(sys.argv) > 1 else "first_loop"))
    for name, result in steps.items():
        print(f"--- {name}\n{result.summary()}")
