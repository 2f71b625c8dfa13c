"""Monte Carlo yield on a real Dask cluster: per bias point, the share of instances that get every case right."""

import json

import numpy as np
import pytest

from spikearm.chip.settings import RunSettings
from spikearm.cli import main
from spikearm.experiments.intervals import wilson_ci95
from spikearm.experiments.montecarlo import (
    LOOP_SUITE,
    BiasAxis,
    instance_ok,
    loop_suite_completed,
    run_yield,
    yield_curves,
)

# core 2's SHUNT gain: the authors' (0, 20) and a tenth of it, at which the AND answers one input alone
SHUNT = BiasAxis.parse("2:DESC_IGAIN_P=0,2:20:18")
INSTANCES = 6


@pytest.fixture(scope="module")
def two_workers():
    return run_yield("comparator", [SHUNT], INSTANCES, 0.2, "local", workers=2)


def test_yield_is_the_same_for_any_worker_count_and_matches_each_instance_run_alone(two_workers):
    one = run_yield("comparator", [SHUNT], INSTANCES, 0.2, "local", workers=1)
    assert np.array_equal(one.ok, two_workers.ok)
    alone = [[instance_ok("comparator", point, seed, 0.2) for seed in range(INSTANCES)] for point in two_workers.points]
    assert np.array_equal(np.array(alone), two_workers.ok)


def test_a_shunt_gain_too_weak_for_the_and_gate_yields_nothing(two_workers):
    report = two_workers.to_dict()
    weak, authors = report["points"]
    assert weak["biases"] == {"2:DESC_IGAIN_P": [0, 2]} and authors["biases"] == {"2:DESC_IGAIN_P": [0, 20]}
    assert weak["yield"] == 0.0 and authors["yield"] > 0.0
    assert report["best"] == authors and weak["instances"] == INSTANCES
    lo, hi = weak["ci95"]
    assert lo == 0.0 and 0.3 < hi < 0.5  # no success in 6 is no proof of a zero yield


def test_a_loop_instance_counts_when_it_completes_every_trajectory_of_the_suite_for_any_worker_count():
    """The closed loop's yield at SHUNT gain (0, 16) and at the recommended (0, 24), seeds 0 and 1
    (measured: neither instance completes the suite at 16, both at 24)."""
    shunt = BiasAxis.parse("2:DESC_IGAIN_P=0,16:24:8")
    two = run_yield("loop", [shunt], 2, 0.2, "local", workers=2)
    one = run_yield("loop", [shunt], 2, 0.2, "local", workers=1)
    assert np.array_equal(one.ok, two.ok)
    runs = [[loop_suite_completed(RunSettings(seed=seed, mismatch_cv=0.2, biases=point)) for seed in range(2)]
            for point in two.points]
    assert all(len(r) == len(LOOP_SUITE) for row in runs for r in row)
    assert np.array_equal(two.ok, [[all(r) for r in row] for row in runs])
    weak, recommended = two.to_dict()["points"]
    assert weak["yield"] == 0.0 and recommended["yield"] == 1.0


def test_wilson_interval_against_its_tabulated_values():
    assert wilson_ci95(0, 8) == pytest.approx((0.0, 0.3244), abs=1e-4)
    assert wilson_ci95(8, 10) == pytest.approx((0.4902, 0.9433), abs=1e-4)


@pytest.mark.parametrize("text,message", [
    ("2:DESC_IGAIN_P=0,40:10:5", "must be CORE:NAME=COARSE,FINE_LO:FINE_HI:STEP"),
    ("2:DESC_IGAIN=0,10:40:5", "unknown DYNAP-SE2 parameter 'DESC_IGAIN'"),
    ("2:DESC_IGAIN_P=0,250:260:5", "fine value 260 is out of range"),
    ("40:DESC_IGAIN_P=0,10", "core 40 does not exist"),
])
def test_a_bad_bias_axis_is_one_line(one_line_error, text, message):
    assert message in one_line_error(["yield", "--bias", text, "--instances", "2"])


def test_a_bias_on_a_core_the_network_does_not_use_is_refused():
    with pytest.raises(ValueError, match="this network uses cores 2; pick one of them"):
        instance_ok("comparator", (((0, "DESC_IGAIN_P"), (0, 20)),), 0, 0.2)


def test_cli_writes_the_documented_json(tmp_path):
    out = tmp_path / "y.json"
    main(["yield", "--network", "wta", "--instances", "3", "--workers", "1", "--json", str(out)])
    data = json.loads(out.read_text())
    (point,) = data["points"]
    assert point["biases"] == {} and point["instances"] == 3 and 0 <= point["yield"] <= 1
    assert data["best"] == point and data["network"] == "wta" and data["mismatch_cv"] == 0.2


def test_a_yield_curve_along_a_bias_holds_each_points_yield_as_run_alone():
    curves = yield_curves("comparator", (1,), (0.2,), INSTANCES, workers=1, axis=SHUNT)
    alone = run_yield("comparator", [SHUNT], INSTANCES, 0.2, "local", workers=1)
    rows = curves.to_dict()["curves"]
    assert [r["biases"] for r in rows] == [{"2:DESC_IGAIN_P": [0, 2]}, {"2:DESC_IGAIN_P": [0, 20]}]
    assert [r["yield"] for r in rows] == [float(ok.mean()) for ok in alone.ok]
    assert curves.to_dict()["axis"] == SHUNT.label
    with pytest.raises(ValueError, match="one mismatch CV"):
        yield_curves("comparator", (1,), (0.1, 0.2), INSTANCES, axis=SHUNT)
