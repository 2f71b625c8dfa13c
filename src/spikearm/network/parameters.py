"""Per-core DYNAP-SE2 bias sets: the authors' (used on the real chip with 16 CAM entries per
synapse) and the ones spikearm deploys (ENTRIES per synapse, DPI gains raised to match)."""

from ..dynapse2 import biases
from .spec import ParameterSet

AUTHORS_REPEAT = 16
"""CAM entries per synapse in the authors' scripts (every weight bit set)."""
ENTRIES = 4
"""CAM entries per full-strength synapse in spikearm's networks: a 16-ring's inner neuron then
needs 1 + 15 synapses × 4 = 64 entries, the chip's CAM."""

GAINS = ("DEAM_EGAIN_P", "DENM_EGAIN_P", "DEGA_IGAIN_P", "DESC_IGAIN_P")
"""The DPI gain of each dendrite: the one per-core knob left to scale a synapse, since the authors'
base weights SYAM_W0..3_P (5, 250) already sit at the top of the bias range."""


BASE_WEIGHTS = tuple(f"SYAM_W{k}_P" for k in range(4))


def for_entries(authors: ParameterSet, keep=()) -> ParameterSet:
    """`authors` with a synapse of ENTRIES full CAM entries as strong as the authors' 16: each DPI
    gain but those in `keep` × AUTHORS_REPEAT / ENTRIES. A coarse step is ×8.09, so ×4 is a fine
    value halved and 1.1 % over: the base weights go down by 1 % first and the gains make up the
    rest (every synapse within 0.3 %; a `keep` dendrite's 1.2 % weaker)."""
    factor = AUTHORS_REPEAT / ENTRIES
    weights = {name: biases.nearest(name, authors.current_A(name) * 0.99, below=True) for name in BASE_WEIGHTS}
    ratio = ParameterSet(weights).current_A(BASE_WEIGHTS[0]) / authors.current_A(BASE_WEIGHTS[0])
    gains = {name: biases.nearest(name, authors.current_A(name) * factor / ratio)
             for name in GAINS if name not in keep and authors.current_A(name) > 0}
    return authors.with_values(**weights, **gains)


AUTHORS_WTA_CORE = ParameterSet({
    "SOIF_GAIN_N": (3, 80), "SOIF_LEAK_N": (0, 50), "SOIF_REFR_N": (2, 250),
    "SOIF_DC_P": (0, 1), "SOIF_SPKTHR_P": (3, 254),
    "DEAM_ETAU_P": (2, 40), "DEAM_EGAIN_P": (4, 80),
    "DENM_ETAU_P": (1, 40), "DENM_EGAIN_P": (1, 160),
    "DESC_ITAU_P": (1, 40), "DESC_IGAIN_P": (4, 80),
    "SYAM_W0_P": (5, 250), "SYAM_W1_P": (5, 250), "SYAM_W2_P": (5, 250), "SYAM_W3_P": (5, 250),
    "SYPD_EXT_N": (3, 200),
})
"""Core 0 in the paper: the shifted WTA."""

AUTHORS_FINE_COMPARATOR_CORE = AUTHORS_WTA_CORE.with_values(
    DENM_ETAU_P=(2, 40), DENM_EGAIN_P=(4, 120), DEGA_ITAU_P=(2, 40), DEGA_IGAIN_P=(4, 40),
    DESC_ITAU_P=(3, 40), DESC_IGAIN_P=(0, 60),
)
"""Core 1 in the paper: the fine comparator."""

AUTHORS_COMPARATOR_CORE = AUTHORS_WTA_CORE.with_values(
    DENM_ETAU_P=(2, 40), DENM_EGAIN_P=(4, 120), DEGA_ITAU_P=(2, 5), DEGA_IGAIN_P=(2, 47),
    DESC_ITAU_P=(2, 40), DESC_IGAIN_P=(0, 20), SYPD_DLY0_P=(2, 200), SYPD_DLY1_P=(5, 200),
)
"""Core 2 in the paper: the coarse and output comparators."""

AUTHORS_COMPARATOR_RECORDING_CORE = AUTHORS_COMPARATOR_CORE.with_values(DENM_EGAIN_P=(4, 80), DEGA_IGAIN_P=(2, 40))
"""Core 2 as the authors set it for their comparator experiment (the paper's comparator sweep, whose
figure is the shared comparator recording; data/README)."""

COMPARATOR_SHUNT = ("DESC_IGAIN_P",)
"""Kept at the authors' value on the comparator cores: their one SHUNT synapse, the AND unit's
onset kick, is a quarter-strength one (the authors' 16 × 0b0001), which at the authors' gain is
ENTRIES full entries — and so can spread over 16, as the authors'."""

WTA_CORE = for_entries(AUTHORS_WTA_CORE)
FINE_COMPARATOR_CORE = for_entries(AUTHORS_FINE_COMPARATOR_CORE, COMPARATOR_SHUNT)
COMPARATOR_CORE = for_entries(AUTHORS_COMPARATOR_CORE, COMPARATOR_SHUNT)
COMPARATOR_RECORDING_CORE = for_entries(AUTHORS_COMPARATOR_RECORDING_CORE, COMPARATOR_SHUNT)
"""The sets spikearm deploys with ENTRIES per synapse: the authors', DPI gains scaled."""

RELAY_LEAK = (4, 50)
"""`SOIF_LEAK_N` of the input relay core: a leak of ~4000 times the WTA core's, so a relay fires on
a burst (10 coincident events: 7–9 spikes at CV 0.2) and never on 1–3 stray events (0 spikes;
4 events: 0–2). Measured on the closed loop's outer ring, 12 instances at CV 0.2."""
RELAY_CORE = WTA_CORE.with_values(SOIF_LEAK_N=RELAY_LEAK)
"""The closed loop's input relays (the outer ring): the WTA core's set with RELAY_LEAK."""

REDUNDANT_SHUNT_GAIN = {2: (0, 22), 4: (0, 25)}
"""The comparator core's `DESC_IGAIN_P` for AND units of k copies (network.redundancy): for k = 4
the middle of the band where the four-joint closed-loop suite completes on most untuned instances
at CV 0.3, its copies at REDUNDANT_REFRACTORY (100–200 each; docs/robust.md); k = 2's at CV 0.2."""
REDUNDANT_REFRACTORY = (1, 240)
"""The comparator core's `SOIF_REFR_N` for AND units of k > 1 copies: a refractory period of
≈ 5.6 ms (the authors' (2, 250): 0.66 ms), so a copy fires at most once in its answer to a burst
and a vote needs spikes of several copies, not one copy's several (docs/robust.md)."""
PRESETS = {"robust": 4, "paper": 1}
"""Copies per AND unit (network.redundancy) of each named setting of the closed loop's network:
`robust`, the default of spikearm's commands (its comparator SHUNT gain REDUNDANT_SHUNT_GAIN[4]),
and `paper`, the authors' network and biases (their comparator SHUNT gain (0, 20))."""
DEFAULT_PRESET = "robust"
MEMORY_PRESETS = {"robust": 1, "paper": 1}
"""Copies per AND unit of each preset when a memory on the chip gives the references: one. Its
relays drive the comparators with spike trains, not the host's bursts, and the votes miss the
redundant units' sparse answers (J1 up, down, 0-3-1-2 from memory, CV 0.2, 20 instances: 4
copies complete all three on at most 2, one neuron per unit on 9 at SHUNT (0, 22); nominal chip:
4 copies stall at (0, 26)); the memory path's own robust design is still to come (docs/robust.md)."""
