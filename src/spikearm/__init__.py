"""spikearm: closed-loop neuromorphic trajectory control of event-driven robot arms.

The pipeline, one layer a folder:

- spec → build → simulate: `network.topologies` builds frozen specs (shifted WTA, comparator,
  interpolator, several joints); `dynapse2.build.from_spec` turns a spec, a mismatch seed and the
  calibrated chip model into arrays, once; `engine.Simulator` only advances them in time.
- place → export: `hardware.placement.place` puts a spec on a DYNAP-SE2 board's cores within the
  chip's limits; `hardware.configuration` exports it as samna's configuration (and reads it back,
  `dynapse2.build.from_configuration`); `hardware.samna_board` applies it to a real board.
- task → loop: `loop.JointTask` is one joint's range, cells and points; `loop.run` couples the
  chip model with the ED-Scorbot joint model (`robot`) step by step; `scorbot.remote` runs the
  same coupling against a real arm or the twin over UDP or MQTT.

`experiments` holds the paper's sweeps, the calibration against real-chip recordings and the
instance tuning; `plots` draws every result (`plots.plot(result)`); `cli` is the `spikearm` command.
"""
