"""samna's DYNAP-SE2 object model: the names, enums and fixed slot counts a configuration must use.

Names and values as in samna's published object model (SynSense's mirror of it in Rockpool,
`rockpool/devices/dynapse/samna_alias/`) and in the INI DYNAP-SE2 helper library the paper's
authors drive their board with.
"""

from ..dynapse2 import limits

CHIP_LATCHES = ("latch_so_dc", "latch_so_adaptation", "latch_soif_kill", "latch_coho_ca_mem", "latch_ho_enable",
           "latch_ho_so_de", "latch_deam_ampa", "latch_denm_nmda", "latch_de_conductance", "latch_deam_alpha",
           "latch_denm_alpha", "latch_de_mux", "latch_soif_type", "latch_ho_active")
"""Every circuit switch of a chip's neuron (`Dynapse2Neuron.latch_*`), in samna's field order; the
model simulates dynapse2.table.MODELLED_LATCHES of them, the rest stay off."""

DENDRITE_CODES = {"none": 0, "ampa": 1024, "gaba": 512, "nmda": 256, "shunt": 128}
"""samna's `Dendrite` enum: name → integer value (its JSON form)."""

PARAMETER_TYPE_CODES = {"P": 0, "N": 1}
"""samna's `ParameterType` enum (a parameter's `_initial_type`): transistor type → integer."""

SHARED_PARAMETERS = {"PG_BUF_N": (0, 100)}
"""Chip-level parameters (coarse, fine) written to `shared_parameters01` and `shared_parameters23`,
as the authors set them."""

SHARED_PARAMETER_MAPS = ("shared_parameters01", "shared_parameters23")
"""The chip's parameter maps shared by cores 0–1 and 2–3."""

CORE_MONITOR_OFF = {"neuron_monitoring_on": False, "monitored_neuron": 0}
"""A core's own neuron monitor (`Dynapse2Core` fields), always off: spikearm monitors spikes
through SRAM destinations (MONITOR_HOP)."""

MONITOR_HOP = (-7, 0)
"""Monitoring destination (x_hop, y_hop): off the chip line towards the FPGA; the host reads
events with y_hop 0 as neuron spikes (the INI library)."""

INPUT_INTERFACE = 0
"""The first argument of `input_interface_write_events`: the FPGA's input interface."""

END_MARKER = {"core": [True] * limits.CORES_PER_CHIP, "x_hop": -1, "y_hop": -1, "tag": limits.N_TAGS - 1}
"""The destination of the event that ends a stimulus (the INI library sends it twice after the
last input event); it comes back through `read_events` when the FPGA has played everything."""

PROBE = {"core": [True] * limits.CORES_PER_CHIP, "x_hop": -1, "y_hop": -1, "tag": 1024}
"""The event the INI library bounces off the FPGA to read its current time."""

END_MARKER_COPIES = 2
"""How often the end marker is sent (twice, so that it is read out even if one is lost)."""

CLEARED_SYNAPSE = {"dendrite": "none", "weight": [False] * limits.WEIGHT_BITS, "tag": 0,
                   "precise_delay": False, "mismatched_delay": False, "stp": False}
"""An unused CAM slot."""

CLEARED_DESTINATION = {"core": [False] * limits.CORES_PER_CHIP, "x_hop": 0, "y_hop": 0, "tag": 0}
"""An unused SRAM slot."""


def all_slots(neuron: dict) -> tuple:
    """All 64 CAM and 4 SRAM slots of a configured neuron as they reach the chip: its entries, then cleared ones."""
    synapses = neuron["synapses"] + [CLEARED_SYNAPSE] * (limits.CAM_ENTRIES_PER_NEURON - len(neuron["synapses"]))
    destinations = neuron["destinations"] + [CLEARED_DESTINATION] * (
        limits.SRAM_DESTINATIONS_PER_NEURON - len(neuron["destinations"]))
    return synapses, destinations
