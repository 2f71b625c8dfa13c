"""`python -m spikearm.cli`: the `spikearm` command."""

from . import main

main()
