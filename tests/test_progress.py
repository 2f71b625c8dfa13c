"""Progress bars are drawn on a terminal only: output sent to a file or a pipe gets no bar."""

import os
import subprocess
import sys
from pathlib import Path

import spikearm


def test_a_sweep_whose_output_goes_to_a_pipe_prints_its_result_and_no_progress_bar():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(spikearm.__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "spikearm.cli", "sweep", "wta", "--positions", "4", "--mismatch", "0"],
                          capture_output=True, text=True, env=env, check=True)
    assert "input 2: inner winners [3]" in done.stdout  # the sweep ran: reference 2 → inner neuron 3
    assert "\r" not in done.stderr and "sweep wta" not in done.stderr, done.stderr
