"""The authors' per-core DYNAP-SE2 bias sets, used on the real chip."""

from .spec import ParameterSet

WTA_CORE = ParameterSet({
    "SOIF_GAIN_N": (3, 80), "SOIF_LEAK_N": (0, 50), "SOIF_REFR_N": (2, 250),
    "SOIF_DC_P": (0, 1), "SOIF_SPKTHR_P": (3, 254),
    "DEAM_ETAU_P": (2, 40), "DEAM_EGAIN_P": (4, 80),
    "DENM_ETAU_P": (1, 40), "DENM_EGAIN_P": (1, 160),
    "DESC_ITAU_P": (1, 40), "DESC_IGAIN_P": (4, 80),
    "SYAM_W0_P": (5, 250), "SYAM_W1_P": (5, 250), "SYAM_W2_P": (5, 250), "SYAM_W3_P": (5, 250),
    "SYPD_EXT_N": (3, 200),
})
"""Core 0 in the paper: the shifted WTA."""

FINE_COMPARATOR_CORE = WTA_CORE.with_values(
    DENM_ETAU_P=(2, 40), DENM_EGAIN_P=(4, 120), DEGA_ITAU_P=(2, 40), DEGA_IGAIN_P=(4, 40),
    DESC_ITAU_P=(3, 40), DESC_IGAIN_P=(0, 60),
)
"""Core 1 in the paper: the fine comparator."""

COMPARATOR_CORE = WTA_CORE.with_values(
    DENM_ETAU_P=(2, 40), DENM_EGAIN_P=(4, 120), DEGA_ITAU_P=(2, 5), DEGA_IGAIN_P=(2, 47),
    DESC_ITAU_P=(2, 40), DESC_IGAIN_P=(0, 20), SYPD_DLY0_P=(2, 200), SYPD_DLY1_P=(5, 200),
)
"""Core 2 in the paper: the coarse and output comparators."""

COMPARATOR_RECORDING_CORE = COMPARATOR_CORE.with_values(DENM_EGAIN_P=(4, 80), DEGA_IGAIN_P=(2, 40))
"""Core 2 as the authors set it for their comparator experiment (the paper's comparator sweep, whose
figure is the shared comparator recording; data/README)."""
