"""The joint model against recordings of the real arm: the references a host sent (SR file,
scorbot.logs) replayed into the model at their times, the model's angles compared with the
encoder counters the arm reported (COUNT file).

The recording host logs a COUNT row (the counters it last received) when a reference arrives
(`elapsed_1`), then applies the reference and logs `elapsed_2` when all four SPIDs have it."""

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..robot import joints as J
from ..robot import model as M
from ..scorbot.logs import COUNTER_COLUMNS, REFERENCE_COLUMNS, counts_to_deg, read_log

REPLAY_JOINTS = ("J1", "J2", "J3", "J4")
"""The joints an SR file references (columns m1..m4)."""
FITTED = ("counts_per_dsr", "torque_constant_Nm_per_A", "viscous_Nm_s_per_rad", "coulomb_Nm", "load_inertia_kg_m2")
"""The joint table's entries `fit` adjusts (all > 0, fitted on a log scale) ..."""
GRAVITY_JOINTS = ("J2", "J3")
"""... and, for the joints that carry the arm, gravity_Nm."""
GRAVITY_SCALE_NM = 0.02
"""The step size of gravity_Nm in the fit (N·m at the motor)."""


@dataclass(frozen=True)
class Recording:
    """One recorded run: references (DSR, (rows, 4)) and their apply times (s); counters
    ((samples, 6)) and their times (s)."""

    dsr: np.ndarray
    applied_s: np.ndarray
    counts: np.ndarray
    counted_s: np.ndarray

    @staticmethod
    def read(references, counters) -> "Recording":
        sr = read_log(references, REFERENCE_COLUMNS, "references (SR)")
        ct = read_log(counters, COUNTER_COLUMNS, "counters (COUNT)")
        applied = sr[:, 5]
        if np.any(np.diff(applied) < 0) or np.any(np.diff(ct[:, 6]) < 0):
            raise ValueError(f"{references} / {counters}: times go backwards; the files are not one run's")
        return Recording(sr[:, :4], applied, ct[:, :6], ct[:, 6])

    def angle_deg(self, joint: J.Joint, j: int) -> np.ndarray:
        """Joint j's recorded angle (deg) at each counter sample, in the model's sign."""
        return counts_to_deg(self.counts[:, j], joint)

    def pose_deg(self, sample: int) -> np.ndarray:
        """The arm's recorded pose (J1–J4, deg) at counter sample `sample`."""
        return np.array([self.angle_deg(J.JOINTS[n], j)[sample] for j, n in enumerate(REPLAY_JOINTS)])


@dataclass(frozen=True)
class Replay:
    """The model's angle (deg) next to the recorded one at each counter sample, per joint."""

    joints: tuple
    t_s: np.ndarray
    recorded_deg: np.ndarray
    simulated_deg: np.ndarray

    def errors(self) -> dict:
        """Per joint: RMS and maximum |simulated − recorded| (deg)."""
        err = self.simulated_deg - self.recorded_deg
        return {name: {"rms_error_deg": float(np.sqrt(np.mean(err[:, k] ** 2))),
                       "max_error_deg": float(np.max(np.abs(err[:, k])))} for k, name in enumerate(self.joints)}

    def to_dict(self) -> dict:
        return {"joints": self.errors()}

    def summary(self) -> str:
        """A line per joint: its RMS and maximum error (deg)."""
        return "\n".join(f"{name}: RMS error {e['rms_error_deg']:.2f}°, max {e['max_error_deg']:.2f}°"
                         for name, e in self.errors().items())


def check_joints(names) -> tuple:
    """The replayable joints `names` (J1..J4), validated."""
    out = tuple(J.joint(n).name for n in names)
    bad = [n for n in out if n not in REPLAY_JOINTS]
    if bad or not out:
        raise ValueError(f"joints {','.join(out) or '(none)'}: a recording references {', '.join(REPLAY_JOINTS)} only; "
                         f"choose among them")
    return out


def replay(recording: Recording, joints=REPLAY_JOINTS, table=None) -> Replay:
    """Each of `joints` from its recorded first count at rest, under the recorded references from
    their apply times (0 before the first), sampled at the counter times. `table` maps joint
    names to Joint entries (default the joint table)."""
    joints = check_joints(joints)
    table = J.JOINTS if table is None else table
    specs = [table[n] for n in joints]
    cols = [REPLAY_JOINTS.index(n) for n in joints]
    dt = M.PHYSICS_DT_S
    t_end = max(recording.counted_s[-1], recording.applied_s[-1]) + dt
    n = int(np.ceil(t_end / dt)) + 1
    step_t = np.arange(n) * dt
    row = np.searchsorted(recording.applied_s, step_t, side="right") - 1
    refs = np.where(row[:, None] >= 0, recording.dsr[np.maximum(row, 0)][:, cols], 0.0)
    recorded = np.stack([recording.angle_deg(s, c) for s, c in zip(specs, cols)], axis=1)
    params = M.parameters(specs)
    state = M.initial_state(specs, recorded[0], recording.pose_deg(0))
    theta, volt, dsr = (np.zeros((n, len(specs))) for _ in range(3))
    M.advance(params, state, refs, n, dt, theta, volt, dsr)
    at = np.minimum(np.round(recording.counted_s / dt).astype(int), n - 1)
    return Replay(joints, recording.counted_s, recorded, np.rad2deg(theta[at]))


def fit(recordings, name, max_evaluations=40):
    """Joint `name`'s table entry fitted (FITTED, gravity) by least squares to `recordings`, each
    recording weighing the same; returns (entry, mean RMS error before, after) in deg."""
    from scipy.optimize import least_squares

    (name,) = check_joints([name])
    start = J.JOINTS[name]
    x0 = np.array([getattr(start, f) for f in FITTED])
    gravity = name in GRAVITY_JOINTS

    def entry(z):
        values = dict(zip(FITTED, x0 * np.exp(z[:len(FITTED)])))
        if gravity:
            values["gravity_Nm"] = start.gravity_Nm + z[-1] * GRAVITY_SCALE_NM
        return replace(start, **values)

    def residuals(z):
        table = {name: entry(z)}
        out = []
        for r in recordings:
            result = replay(r, [name], table)
            err = (result.simulated_deg - result.recorded_deg)[:, 0]
            out.append(err / np.sqrt(len(err)))
        return np.concatenate(out)

    def mean_rms(table):
        return float(np.mean([replay(r, [name], table).errors()[name]["rms_error_deg"] for r in recordings]))

    z0 = np.zeros(len(FITTED) + gravity)
    z = least_squares(residuals, z0, diff_step=0.03, max_nfev=max_evaluations).x
    return entry(z), mean_rms(J.JOINTS), mean_rms({name: entry(z)})


@dataclass(frozen=True)
class JointFits:
    """Per joint fitted (`fit`), its fitted table entry and the mean RMS error (deg) over the
    recordings before and after."""

    joints: tuple
    entries: tuple
    before_deg: tuple
    after_deg: tuple

    def fitted(self, k) -> dict:
        """Joint k's fitted values: FITTED, and gravity_Nm for the joints that carry the arm."""
        names = FITTED + (("gravity_Nm",) if self.joints[k] in GRAVITY_JOINTS else ())
        return {f: getattr(self.entries[k], f) for f in names}

    def to_dict(self) -> dict:
        return {"joints": {name: {"mean_rms_error_deg": {"before": b, "after": a}, "fitted": self.fitted(k)}
                           for k, (name, b, a) in enumerate(zip(self.joints, self.before_deg, self.after_deg))}}

    def summary(self) -> str:
        """A line per joint: the mean RMS error before → after, and the fitted values."""
        return "\n".join(f"{name}: mean RMS error {b:.2f}° → {a:.2f}°; "
                         + ", ".join(f"{f} = {v:.3g}" for f, v in self.fitted(k).items())
                         for k, (name, b, a) in enumerate(zip(self.joints, self.before_deg, self.after_deg)))


def replay_files(references, counters, joints=REPLAY_JOINTS, fit_joints=False):
    """The recordings (SR and COUNT files, pairwise) replayed into the model: the Replay of one
    pair, or with `fit_joints` the JointFits of `joints` over every pair."""
    names = check_joints(joints)
    if len(references) != len(counters) or (len(references) > 1 and not fit_joints):
        raise ValueError(f"{len(references)} --references and {len(counters)} --counters: give one of each "
                         f"(several pairs only with --fit)")
    recordings = [Recording.read(r, c) for r, c in zip(references, counters)]
    if not fit_joints:
        return replay(recordings[0], names)
    rows = [fit(recordings, name) for name in names]
    return JointFits(names, *(tuple(col) for col in zip(*rows)))


GOAL_RMS_DEG = 1.0
"""The joint model's goal: a mean RMS error per joint of at most this (deg) over recordings it was
not fitted to."""
FITTED_STEPS_DEG = (1, 5, 10)
"""The single-joint recordings the joint table is fitted on (their step, deg); the others are held out."""
GROUPS = ("fitted", "held out", "multi-joint")


@dataclass(frozen=True)
class DatasetReplay:
    """The lab's dataset replayed: per recording its group (GROUPS), its name and per joint its RMS
    error (deg); single-joint recordings on their joint alone, multi-joint ones on J1–J4 together."""

    rows: tuple

    def means_deg(self) -> dict:
        """Per joint, per group: the mean RMS error over the group's recordings (deg)."""
        out = {}
        for name in REPLAY_JOINTS:
            errors = {g: [e[name] for group, _, e in self.rows if group == g and name in e] for g in GROUPS}
            out[name] = {g: float(np.mean(v)) for g, v in errors.items() if v}
        return out

    def to_dict(self) -> dict:
        return {"mean_rms_error_deg": self.means_deg(),
                "recordings": [{"group": g, "name": n, "rms_error_deg": e} for g, n, e in self.rows]}

    def summary(self) -> str:
        """A line per joint: its mean RMS error per group, and how many recordings each holds."""
        count = {g: sum(1 for group, _, _ in self.rows if group == g) for g in GROUPS}
        return "\n".join(f"{name}: " + ", ".join(f"{g} {v:.2f}°" for g, v in means.items())
                         for name, means in self.means_deg().items()) + \
            "\nmean RMS error over " + ", ".join(f"{n} {g}" for g, n in count.items()) + " recordings"


def replay_dataset(root) -> DatasetReplay:
    """Every recording under `root` (the lab's accuracy_and_precision_test_data: joint_N/ folders of
    single-joint runs, SR_0-40-0_STEP_EVERY_4.csv, and a folder per multi-joint trajectory) replayed."""
    root = Path(root)
    pairs = sorted(p for p in root.glob("*/SR_*.csv") if _counters(p).is_file())
    if not pairs:
        raise ValueError(f"{root}: no SR_*.csv with its COUNT_*.csv in any folder; give the dataset's "
                         f"accuracy_and_precision_test_data folder")
    rows = []
    for sr in pairs:
        folder = sr.parent.name
        single = folder.startswith("joint_")
        group = (GROUPS[0] if _step_deg(sr) in FITTED_STEPS_DEG else GROUPS[1]) if single else GROUPS[2]
        rec = Recording.read(sr, _counters(sr))
        errors = replay(rec, ["J" + folder.split("_")[1]] if single else REPLAY_JOINTS).errors()
        rows.append((group, f"{folder}/{sr.stem[3:]}", {n: e["rms_error_deg"] for n, e in errors.items()}))
    return DatasetReplay(tuple(rows))


def _counters(sr: Path) -> Path:
    """The COUNT file the lab logged beside the SR file `sr` (the same name after its prefix)."""
    return sr.with_name("COUNT_" + sr.name[3:])


def _step_deg(sr: Path) -> int:
    """The step (deg) of a single-joint recording named SR_0-40-0_STEP_EVERY_REPEATS.csv."""
    parts = sr.stem.split("_")
    if len(parts) != 5 or not parts[2].isdigit():
        raise ValueError(f"{sr}: a single-joint recording is named SR_0-40-0_STEP_EVERY_REPEATS.csv (the lab's "
                         f"names); rename it, or move it out of {sr.parent.name}/")
    return int(parts[2])
