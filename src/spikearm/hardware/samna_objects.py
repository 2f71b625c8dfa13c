"""samna's DYNAP-SE2 object model, strictly: only samna's class, attribute and method names (from
samna's object model as mirrored in Rockpool's `samna_alias` and as the INI library uses it);
anything else raises AttributeError. Values are type-checked like samna's bindings, a neuron's
`synapses` / `destinations` (fixed-size arrays) read as copies and are set whole. A reset puts the
chips of its mask back to fresh ones (every slot, latch, parameter and monitor cleared).

The one set of rules both the virtual board (`chip.virtual`) and the tests' stand-in of samna
follow; a board using it implements `configuration_applied(cfg)` and `chips_reset(type, mask)`.
"""

import enum
from types import SimpleNamespace

from .samna_model import CHIP_LATCHES

CORE_PARAMETERS = ("SOIF_GAIN_N", "SOIF_LEAK_N", "SOIF_REFR_N", "SOIF_DC_P", "SOIF_SPKTHR_P", "SOAD_PWTAU_N",
                   "SOAD_GAIN_P", "SOAD_TAU_P", "SOAD_W_N", "DEAM_ETAU_P", "DEAM_EGAIN_P", "DENM_ETAU_P",
                   "DENM_EGAIN_P", "DENM_NMREV_N", "DEGA_ITAU_P", "DEGA_IGAIN_P", "DESC_ITAU_P", "DESC_IGAIN_P",
                   "SYAM_W0_P", "SYAM_W1_P", "SYAM_W2_P", "SYAM_W3_P", "SYPD_EXT_N", "SYPD_DLY0_P", "SYPD_DLY1_P",
                   "SYPD_DLY2_P", "SOIF_CC_N", "SOHO_VREF_P")  # the last two: samna has more than spikearm sets
SHARED_PARAMETERS = ("PG_BUF_N", "NCCF_CAL_REFBIAS_V")


class Dendrite(enum.Enum):
    none = 0
    ampa = 1024
    gaba = 512
    nmda = 256
    shunt = 128


class ResetType(enum.Enum):
    PowerCycle = 0
    ConfigReset = 1


def _int(value, lo, hi):
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise TypeError(f"incompatible value {value!r}: an integer in {lo}..{hi}")
    return value


def _bool(value):
    if not isinstance(value, bool):
        raise TypeError(f"incompatible value {value!r}: a bool")
    return value


def _bools(value, n):
    if not isinstance(value, list) or len(value) != n:
        raise TypeError(f"incompatible value {value!r}: a list of {n} bools")
    return [_bool(v) for v in value]


class _Strict:
    """Fields with setters that check types; no other attribute can be set."""

    __slots__ = ()
    CHECK = {}

    def __setattr__(self, name, value):
        if name not in self.CHECK:
            raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")
        object.__setattr__(self, name, self.CHECK[name](value))

    def __deepcopy__(self, memo=None):
        new = object.__new__(type(self))
        for name in type(self).__slots__:
            object.__setattr__(new, name, _copied(getattr(self, name)))
        return new


def _copied(value):
    """A deep copy of a field's value (fast: the object model holds only these kinds)."""
    if isinstance(value, list):
        return [_copied(v) for v in value]
    if isinstance(value, (_Strict, dict)):
        return value.__deepcopy__(None)
    return value  # bool, int, str, an enum member, None


class Dynapse2Parameter(_Strict):
    __slots__ = ("coarse_value", "fine_value", "type")
    CHECK = {"coarse_value": lambda v: _int(v, 0, 5), "fine_value": lambda v: _int(v, 0, 255)}

    def __init__(self, name="X_N"):
        object.__setattr__(self, "type", name[-1])
        object.__setattr__(self, "coarse_value", 0)
        object.__setattr__(self, "fine_value", 0)


class Dynapse2Synapse(_Strict):
    __slots__ = ("dendrite", "stp", "weight", "precise_delay", "mismatched_delay", "tag")

    def _dendrite(v):
        if not isinstance(v, Dendrite):
            raise TypeError(f"incompatible value {v!r}: a samna.dynapse2.Dendrite")
        return v

    CHECK = {"dendrite": _dendrite, "stp": _bool, "weight": lambda v: _bools(v, 4), "precise_delay": _bool,
             "mismatched_delay": _bool, "tag": lambda v: _int(v, 0, 2047)}

    def __init__(self):
        for name, value in (("dendrite", Dendrite.none), ("stp", False), ("weight", [False] * 4),
                            ("precise_delay", False), ("mismatched_delay", False), ("tag", 0)):
            object.__setattr__(self, name, value)


class Dynapse2Destination(_Strict):
    __slots__ = ("core", "x_hop", "y_hop", "tag")
    CHECK = {"core": lambda v: _bools(v, 4), "x_hop": lambda v: _int(v, -7, 7), "y_hop": lambda v: _int(v, -7, 7),
             "tag": lambda v: _int(v, 0, 2047)}

    def __init__(self):
        for name, value in (("core", [False] * 4), ("x_hop", 0), ("y_hop", 0), ("tag", 0)):
            object.__setattr__(self, name, value)


def _array_of(cls, n):
    def check(value):
        if not isinstance(value, list) or len(value) != n or not all(isinstance(v, cls) for v in value):
            raise TypeError(f"incompatible value: a list of exactly {n} {cls.__name__}")
        return [_copied(v) for v in value]
    return check


class Dynapse2Neuron(_Strict):
    __slots__ = ("_synapses", "_destinations", *CHIP_LATCHES)
    CHECK = {name: _bool for name in CHIP_LATCHES}

    def __init__(self):
        object.__setattr__(self, "_synapses", [Dynapse2Synapse() for _ in range(64)])
        object.__setattr__(self, "_destinations", [Dynapse2Destination() for _ in range(4)])
        for name in CHIP_LATCHES:
            object.__setattr__(self, name, False)

    @property
    def synapses(self):  # a copy, like a bound std::array: set the whole list
        return _copied(self._synapses)

    @synapses.setter
    def synapses(self, value):
        object.__setattr__(self, "_synapses", _array_of(Dynapse2Synapse, 64)(value))

    @property
    def destinations(self):
        return _copied(self._destinations)

    @destinations.setter
    def destinations(self, value):
        object.__setattr__(self, "_destinations", _array_of(Dynapse2Destination, 4)(value))

    def __setattr__(self, name, value):
        if name in ("synapses", "destinations"):
            object.__setattr__(self, name, value)  # the property setters
        else:
            super().__setattr__(name, value)


class _ParameterMap(dict):
    """samna's parameter map: its names only (a new key is a KeyError)."""

    def __init__(self, names):
        super().__init__({n: Dynapse2Parameter(n) for n in names})

    def __missing__(self, key):
        raise KeyError(f"no parameter {key!r}")

    def __setitem__(self, key, value):
        raise TypeError("parameters are set through their coarse_value / fine_value")

    def __deepcopy__(self, memo=None):
        new = dict.__new__(_ParameterMap)
        dict.update(new, {k: v.__deepcopy__() for k, v in self.items()})
        return new


class Dynapse2Core(_Strict):
    __slots__ = ("neurons", "parameters", "neuron_monitoring_on", "monitored_neuron", "sadc_enables",
                 "enable_syaw_stdbuf_an", "enable_pulse_extender_monitor1", "enable_pulse_extender_monitor2")
    CHECK = {"neuron_monitoring_on": _bool, "monitored_neuron": lambda v: _int(v, 0, 255)}

    def __init__(self):
        object.__setattr__(self, "neurons", [Dynapse2Neuron() for _ in range(256)])
        object.__setattr__(self, "parameters", _ParameterMap(CORE_PARAMETERS))
        for name, value in (("neuron_monitoring_on", False), ("monitored_neuron", 0), ("sadc_enables", None),
                            ("enable_syaw_stdbuf_an", False), ("enable_pulse_extender_monitor1", False),
                            ("enable_pulse_extender_monitor2", False)):
            object.__setattr__(self, name, value)


class Dynapse2Chip(_Strict):
    __slots__ = ("cores", "global_parameters", "shared_parameters01", "shared_parameters23",
                 "sadc_group_parameters01", "sadc_group_parameters23", "sadc_enables", "dvs_if", "bioamps",
                 "enable_pg0_reference_monitor", "enable_pg1_reference_monitor", "param_gen0_powerdown",
                 "param_gen1_powerdown")

    def __init__(self):
        object.__setattr__(self, "cores", [Dynapse2Core() for _ in range(4)])
        for name in ("global_parameters", "sadc_group_parameters01", "sadc_group_parameters23"):
            object.__setattr__(self, name, _ParameterMap(()))
        for name in ("shared_parameters01", "shared_parameters23"):
            object.__setattr__(self, name, _ParameterMap(SHARED_PARAMETERS))
        for name in ("sadc_enables", "dvs_if", "bioamps"):
            object.__setattr__(self, name, None)
        for name in ("enable_pg0_reference_monitor", "enable_pg1_reference_monitor", "param_gen0_powerdown",
                     "param_gen1_powerdown"):
            object.__setattr__(self, name, False)


class Dynapse2Configuration(_Strict):
    __slots__ = ("chips",)

    def __init__(self, n_chips=1):
        object.__setattr__(self, "chips", [Dynapse2Chip() for _ in range(n_chips)])


class NormalGridEvent(_Strict):
    __slots__ = ("_event", "timestamp")
    CHECK = {"timestamp": lambda v: _int(v, 0, 2**32 - 1)}

    def __init__(self):
        object.__setattr__(self, "_event", Dynapse2Destination())
        object.__setattr__(self, "timestamp", 0)

    @classmethod
    def made(cls, destination, timestamp: int) -> "NormalGridEvent":
        """An event as a board makes it (unchecked; `destination` may be shared: `event` reads copy it)."""
        ev = object.__new__(cls)
        object.__setattr__(ev, "_event", destination)
        object.__setattr__(ev, "timestamp", timestamp)
        return ev

    @property
    def event(self):  # a copy: set it whole
        return _copied(self._event)

    @event.setter
    def event(self, value):
        if not isinstance(value, Dynapse2Destination):
            raise TypeError("incompatible value: a Dynapse2Destination")
        object.__setattr__(self, "_event", _copied(value))

    def __setattr__(self, name, value):
        if name == "event":
            object.__setattr__(self, name, value)
        else:
            super().__setattr__(name, value)


def snapshot(cfg) -> dict:
    """A configuration object as plain data: what the board was given."""
    dest = lambda d: {"core": list(d.core), "x_hop": d.x_hop, "y_hop": d.y_hop, "tag": d.tag}  # noqa: E731
    syn = lambda s: {"dendrite": s.dendrite.name, "weight": list(s.weight), "tag": s.tag, "stp": s.stp,  # noqa: E731
                     "precise_delay": s.precise_delay, "mismatched_delay": s.mismatched_delay}
    params = lambda m: {k: (p.coarse_value, p.fine_value) for k, p in m.items()}  # noqa: E731
    return {"chips": [{"shared_parameters01": params(chip.shared_parameters01),
                       "shared_parameters23": params(chip.shared_parameters23),
                       "cores": [{"parameters": params(core.parameters),
                                  "neuron_monitoring_on": core.neuron_monitoring_on,
                                  "monitored_neuron": core.monitored_neuron,
                                  "neurons": [{"latches": {n: getattr(nrn, n) for n in CHIP_LATCHES},
                                               "synapses": [syn(s) for s in nrn.synapses],
                                               "destinations": [dest(d) for d in nrn.destinations]}
                                              for nrn in core.neurons]} for core in chip.cores]}
                      for chip in cfg.chips]}


class Dynapse2Model:
    __slots__ = ("_board", "_configuration")

    def __init__(self, board):
        self._board = board
        self._configuration = Dynapse2Configuration(board.n_chips)

    def get_configuration(self):
        return _copied(self._configuration)

    def apply_configuration(self, cfg):
        if not isinstance(cfg, Dynapse2Configuration):
            raise TypeError("incompatible value: a Dynapse2Configuration")
        self._configuration = _copied(cfg)
        self._board.configuration_applied(self._configuration)
        return True

    def reset(self, reset_type, chip_mask):
        if not isinstance(reset_type, ResetType):
            raise TypeError("incompatible value: a samna.dynapse2.ResetType")
        _int(chip_mask, 0, (1 << self._board.n_chips) - 1)
        self._board.chips_reset(reset_type, chip_mask)
        for c in range(self._board.n_chips):
            if chip_mask >> c & 1:
                self._configuration.chips[c] = Dynapse2Chip()

    def clear_error_queue(self):
        pass


def module(device, **extra) -> SimpleNamespace:
    """A `samna` namespace: `dynapse2` (this object model) and `device` (the caller's device API)."""
    dynapse2 = SimpleNamespace(Dendrite=Dendrite, ResetType=ResetType, Dynapse2Parameter=Dynapse2Parameter,
                               Dynapse2Synapse=Dynapse2Synapse, Dynapse2Destination=Dynapse2Destination,
                               Dynapse2Neuron=Dynapse2Neuron, Dynapse2Core=Dynapse2Core, Dynapse2Chip=Dynapse2Chip,
                               Dynapse2Configuration=Dynapse2Configuration, NormalGridEvent=NormalGridEvent)
    return SimpleNamespace(dynapse2=dynapse2, device=device, **extra)
