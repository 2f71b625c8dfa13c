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
"""
