"""The closed loop's network on a DYNAP-SE2 board: what it uses of the chips and how large a
network fits (`spikearm capacity`), its configuration written (`spikearm export`), and a board
checked and recorded (`spikearm board check | record`)."""

from dataclasses import dataclass
from pathlib import Path

from ..chip.interface import Target, program
from ..chip.settings import RunSettings
from ..hardware import capacity, configuration
from ..hardware.placement import Board, place
from ..loop.task import memory_task, network
from ..network import topologies
from ..network.memory import with_memories
from ..platforms import nir_graph, pynn
from ..words import count
from . import recordings
from .cases import Cases
from .sweeps import sweep_comparator, sweep_interpolator, sweep_wta


def _usage_table(usage) -> list:
    lines = [f"{'chip':>4} {'core':>4} {'neurons':>7} {'CAM max':>7} {'CAM total':>9} "
             f"{'SRAM max':>8}"]
    lines += [f"{u['chip']:4d} {u['core']:4d} {u['neurons']:7d} {u['cam_max']:7d} {u['cam_total']:9d} "
              f"{u['sram_max']:8d}"
              for u in usage]
    return lines


@dataclass(frozen=True, eq=False)
class CapacityReport:
    """The loop's network of C × F positions per joint placed on `board`: neurons, per core its
    usage (Placement.usage()), and per board size (chips) the largest C, F and joints that fit
    (the others held; None: none; capacity.SEARCH_MAX: that or more)."""

    coarse: int
    fine: int
    joints: int
    board: Board
    neurons: int
    usage: tuple
    largest: dict  # chips → {"coarse" | "fine" | "joints": largest}
    redundancy: int = 1

    def to_dict(self) -> dict:
        return {"coarse": self.coarse, "fine": self.fine, "joints": self.joints, "redundancy": self.redundancy,
                "chips": self.board.chips,
                "monitor": self.board.monitor, "neurons": self.neurons, "cores": list(self.usage),
                "largest": {str(n): sizes for n, sizes in self.largest.items()}}

    def summary(self) -> str:
        lines = [f"C={self.coarse} F={self.fine} joints={self.joints} redundancy={self.redundancy} on "
                 f"{count(self.board.chips, 'chip')}: "
                 f"{count(self.neurons, 'neuron')}, {count(len(self.usage), 'core')}", *_usage_table(self.usage)]
        for n_chips, sizes in self.largest.items():
            parts = [f"{vary} {'none' if v is None else ('≥ ' + str(v) if v >= capacity.SEARCH_MAX else v)}"
                     for vary, v in sizes.items()]
            lines.append(f"largest that fit {n_chips} chip(s), the others held: " + ", ".join(parts))
        return "\n".join(lines)


def capacity_report(coarse=4, fine=4, joints=1, board=Board(), board_sizes=(1, 4), redundancy=1) -> CapacityReport:
    """`joints` loop joints of C × F (offset 1, or 0 for C = 2; AND units of `redundancy` copies)
    placed on `board`, and the largest sizes that fit boards of `board_sizes` chips."""
    placement = place(capacity.network(coarse, fine, joints, min(1, coarse - 2), redundancy=redundancy), board)
    largest = {n: {vary: capacity.largest(vary, coarse, fine, joints, n, board.monitor, redundancy)
                   for vary in ("coarse", "fine", "joints")} for n in board_sizes}
    return CapacityReport(coarse, fine, joints, board, placement.table.n_neurons, tuple(placement.usage()), largest,
                          redundancy)


FORMATS = ("spikearm", "samna", "nir", "pynn")
"""What `export --format` writes: the DYNAP-SE2 configuration (spikearm's file or samna's JSON), a NIR
graph (HDF5, platforms.nir_graph), a PyNN model (JSON and its runner, platforms.pynn)."""


@dataclass(frozen=True, eq=False)
class ExportResult:
    """A configuration written to `path` (`fmt`): the placed network's neurons, CAM entries (in
    all, and most per neuron) and per core its usage."""

    path: str
    fmt: str
    neurons: int
    cam_entries: int
    cam_max: int
    usage: tuple

    def to_dict(self) -> dict:
        return {"path": self.path, "format": self.fmt, "neurons": self.neurons, "cam_entries": self.cam_entries,
                "cam_max_per_neuron": self.cam_max, "cores": list(self.usage)}

    def summary(self) -> str:
        runner = f" and its runner {Path(self.path).with_suffix('.py')}" if self.fmt == "pynn" else ""
        return (f"wrote {self.path} ({self.fmt}){runner}: {count(self.neurons, 'neuron')} on "
                f"{count(len(self.usage), 'core')}, {self.cam_entries} CAM entries, at most {self.cam_max} per neuron")


def export(out, fmt="spikearm", board=Board(), coarse=4, fine=4, joints=1, offset=1, fine_threshold=None, tasks=None,
           memories=(), redundancy=1, mapping="derived") -> ExportResult:
    """Place the loop's network on `board` and write it to `out` in `fmt` (FORMATS): the network
    `loop.run` simulates for `memories` (one per joint, with their memories) or `tasks` (JointTasks),
    else `joints` joints of C × F (AND units of `redundancy` copies); a PyNN model by `mapping`
    (platforms.pynn.PRESETS)."""
    if memories and fmt in ("nir", "pynn"):
        raise ValueError(f"--format {fmt} with --memory: the DYNAP-SE2 memory steps through the NMDA gate, which a "
                         f"LIF drops; write the memory's own PyNN model with `spikearm memory export --memory M "
                         f"--out M_pynn.json` and the joint's network without --memory")
    if memories:
        net = with_memories([memory_task(m, offset, fine_threshold, redundancy=redundancy).network() for m in memories],
                            [m.network() for m in memories])
    else:
        net = network(tasks) if tasks else capacity.network(coarse, fine, joints, offset, fine_threshold, redundancy)
    placement = place(net, board)
    if fmt == "nir":
        nir_graph.write(out, net)
    elif fmt == "pynn":
        pynn.write(out, pynn.model(net, mapping))
    else:
        configuration.write(out, configuration.export(placement), fmt)
    return ExportResult(str(out), fmt, placement.table.n_neurons, int(placement.table.repeat.sum()),
                        int(placement.cam_used.max()), tuple(placement.usage()))


CHECK_CASES = (("reference", {"reference": 0}), ("robot_coarse", {"robot_coarse": 0}),
               ("robot_fine", {"robot_coarse": 0, "robot_fine": 1, "reference": 0}))
"""`board check`'s cases on the paper's network: per input population the bursts that make it
answer — the fine cell only with the robot in the reference's coarse cell (then `signal` fires)."""


@dataclass(frozen=True, eq=False)
class BoardCheck:
    """Per input population (CHECK_CASES), the spikes per neuron population answering its case."""

    chip: str
    answers: dict  # input population → {neuron population: spikes}

    @property
    def silent(self) -> list:
        return [name for name, got in self.answers.items() if not any(got.values())]

    def to_dict(self) -> dict:
        return {"chip": self.chip, "answers": self.answers, "silent": self.silent}

    def summary(self) -> str:
        lines = [f"{name}: " + " + ".join(f"{p}[{i}]" for p, i in dict(CHECK_CASES)[name].items()) + " → "
                 + (", ".join(f"{p} {n}" for p, n in got.items() if n) or "nothing")
                 for name, got in self.answers.items()]
        verdict = (f"{self.chip}: every input's burst answered" if not self.silent else
                   f"{self.chip}: no answer to {', '.join(self.silent)}: check the board's biases and its "
                   f"configuration (spikearm board apply), then its monitor")
        return "\n".join([*lines, verdict])


def check_board(target: Target, settings: RunSettings = RunSettings()) -> BoardCheck:
    """The paper's network (4 × 4, offset 1) on `target`, each of CHECK_CASES played: what each
    population answers with."""
    chip = program(topologies.interpolator(), settings, target)
    try:
        cases, answers = Cases(chip, settings.protocol, settings.dt_s), {}
        for name, active in CHECK_CASES:
            record, _, _ = cases.run(active)
            counts = record.counts(chip.layout.n_neurons)
            answers[name] = {p: int(counts[sl].sum()) for p, sl in chip.layout.neuron_slices.items()}
    finally:
        chip.close()
    return BoardCheck(chip.name, answers)


@dataclass(frozen=True, eq=False)
class BoardRecording:
    """A sweep played on a board and written in the authors' format: `recording` describes it."""

    recording: recordings.Recording
    network: str  # recordings.NETWORKS
    chip: str
    cases: int
    events: int  # input and monitored spikes

    @property
    def path(self) -> str:
        return self.recording.file

    def to_dict(self) -> dict:
        return {"path": self.path, "network": self.network, "chip": self.chip, "cases": self.cases,
                "events": self.events}

    def summary(self) -> str:
        return (f"wrote {self.path}: {self.cases} cases, {self.events} events from {self.chip} (read it back with "
                f"spikearm calibrate --recording {self.path} --network {self.network})")


def record_board(path, target: Target, settings: RunSettings = RunSettings(), network="interpolator", positions=4,
                 offset=1, coarse=4, fine=4, fine_threshold=None) -> BoardRecording:
    """The paper's sweep of `network` (recordings.NETWORKS, the authors' biases: a WTA or comparator
    of `positions`, or the full network C × F) on `target`, written to `path` as the authors'
    recordings are (`experiments.recordings`)."""
    rec = recordings.of_network(path, network, positions, (offset,), 1, coarse, fine, fine_threshold)
    if network == "wta":
        sweep = sweep_wta(positions, offset, "wrap", settings, target=target, network=rec.network)
    elif network == "comparator":
        sweep = sweep_comparator(positions, settings, target=target, network=rec.network)
    else:
        sweep = sweep_interpolator(coarse, fine, offset, fine_threshold, settings, target=target, network=rec.network)
    lay, case_s = sweep.layout, settings.protocol.case_s
    name_of = {i: (p, i - sl.start) for p, sl in lay.neuron_slices.items() for i in range(sl.start, sl.stop)}
    input_of = {c: (p, c - sl.start) for p, sl in lay.input_slices.items() for c in range(sl.start, sl.stop)}
    cases = []
    for start in sweep.case_starts_s:
        w = sweep.record.window(start, start + case_s)
        sent = (sweep.inputs.times_s >= start) & (sweep.inputs.times_s < start + case_s)
        spikes = [(int(round(t * 1e6)), *input_of[int(c)]) for t, c in zip(sweep.inputs.times_s[sent],
                                                                           sweep.inputs.channels[sent])]
        spikes += [(int(round(t * 1e6)), *name_of[int(i)]) for t, i in zip(w.times_s, w.ids)]
        cases.append(sorted(spikes, key=lambda s: s[0]))
    recordings.write(rec, cases)
    return BoardRecording(rec, network, sweep.chip, len(cases), sum(len(c) for c in cases))
