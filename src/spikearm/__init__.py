"""spikearm: closed-loop neuromorphic trajectory control of event-driven robot arms.

The pipeline, one layer a folder:

- spec → instance → simulate: `network.topologies` builds frozen specs (shifted WTA, comparator,
  interpolator, several joints); `dynapse2.table` turns a spec into the chip table (what a chip
  holds) and `dynapse2.build` a chip table, a mismatch seed and the calibrated chip model into
  arrays; `chip.instance.from_spec` does both, once, after checking the spec fits a board;
  `engine.Simulator` only advances the arrays in time.
- place → export: `hardware.placement.place` puts a spec on a DYNAP-SE2 board's cores within the
  chip's limits; `hardware.configuration` exports it as samna's configuration (and reads its chip
  table back: `chip.instance.from_configuration`); `hardware.samna_board` applies it to a real board.
- task → loop: `loop.JointTask` is one joint's range, cells and points (`trajectory_file` reads
  them from TOML); `loop.run` (loop/run.py: its checks and set-up) couples the chip model with
  the ED-Scorbot joint model (`robot`) step by step in the compiled loops of `loop.controllers`,
  a learned `network.memory.Memory` on the chip giving the references if asked; `scorbot.remote`
  runs the same coupling against a real arm or the twin over UDP or MQTT.

`experiments` holds the paper's sweeps, the calibration against real-chip recordings and the
instance tuning; `plots` draws every result (`plots.plot(result)`); `cli` is the `spikearm` command.

The pipeline as code (a doctest: `tests/test_package_doc.py` runs it). Spec → instance → simulate: a
burst on reference 2 of the shifted WTA (offset 1) makes inner neuron 3 win, on the nominal chip:

>>> from spikearm.chip.instance import from_configuration, from_spec
>>> from spikearm.engine import Simulator
>>> from spikearm.engine.inputs import burst
>>> from spikearm.network import topologies
>>> net = topologies.shifted_wta(4, offset=1)
>>> chip = from_spec(net, seed=0, mismatch_cv=0.0)
>>> record = Simulator(chip).run(0.5, burst(int(chip.channels("reference")[2]), 0.0, 10, 0.0))
>>> int(record.counts(chip.n_neurons)[chip.ids("inR")].argmax())
3

Place → export: the configuration written for a board, read back, is the same chip, spike for spike:

>>> from spikearm.hardware import configuration
>>> from spikearm.hardware.placement import Board, place
>>> config = configuration.export(place(net, Board(1)))
>>> chip_back = from_configuration(config, seed=0, mismatch_cv=0.0)
>>> again = Simulator(chip_back).run(0.5, burst(int(chip_back.channels("reference")[2]), 0.0, 10, 0.0))
>>> again.steps.tolist() == record.steps.tolist()
True

Task → run → plot: J1 through cells 0, 3, 1, 2 of −60..60° in closed loop, and its figure:

>>> from spikearm import loop, plots
>>> from spikearm.robot.joints import joint
>>> result = loop.run([loop.JointTask(joint("J1"), (0, 3, 1, 2), range_deg=(-60, 60))], "snn", mismatch_cv=0.0)
>>> result.metrics[0].completed, result.metrics[0].reached
(True, [0, 3, 1, 2])
>>> type(plots.plot(result)).__name__
'Figure'
"""

from importlib.metadata import version as _version

__version__ = _version("spikearm")
"""The installed package's version (its metadata, from pyproject.toml)."""
