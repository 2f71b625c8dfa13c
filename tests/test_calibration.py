"""The chip model against real DYNAP-SE2 recordings (authors' biases, hardware protocol): the two
shared ones it is fitted to, and five held out."""

import json
from importlib import resources

import pytest

from spikearm.chip.settings import RunSettings
from spikearm.dynapse2 import calibration
from spikearm.dynapse2.calibration import BOUNDED
from spikearm.experiments import calibrate, recordings

TOLERANCE = 0.25
"""±25 % on each population's median spike count per burst and response duration."""


@pytest.fixture(scope="module")
def report():
    return {name: recordings.compare(name, RunSettings(mismatch_cv=0.0)) for name in recordings.RECORDINGS}


@pytest.mark.parametrize("name", ["wta_ring4_offset1", "comparator_4pos"])
def test_the_same_neurons_respond_to_the_same_inputs(report, name):
    assert report[name]["same_responders"] == 1.0, report[name]["mismatched_cases"]


@pytest.mark.parametrize("name,population", [
    ("wta_ring4_offset1", "outR"), ("wta_ring4_offset1", "inR"),
    ("comparator_4pos", "cmprobp"), ("comparator_4pos", "cmprefp"), ("comparator_4pos", "linh"),
    ("comparator_4pos", "cmpout"),
])
def test_counts_and_durations_within_25_percent(report, name, population):
    chip, model = report[name]["recorded"][population], report[name]["simulated"][population]
    print(f"\n{name} {population}: count {chip['count']} vs {model['count']}, "
          f"last spike {chip['duration_ms']} vs {model['duration_ms']:.1f} ms")
    assert abs(model["count"] / chip["count"] - 1) <= TOLERANCE
    assert abs(model["duration_ms"] / chip["duration_ms"] - 1) <= TOLERANCE


def test_the_and_output_is_a_brief_onset_response_as_on_the_chip(report):
    """The chip's AND output fires 2 spikes stamped 1 ms after the onset (the stamps resolve 1 ms,
    so within 2 ms), on every match and never otherwise; the model's 2 within 1 ms."""
    chip = report["comparator_4pos"]["recorded"]["cmpout"]
    model = report["comparator_4pos"]["simulated"]["cmpout"]
    assert chip["count"] == model["count"] == 2
    assert model["duration_ms"] < 2.0 and model["responses"] == chip["responses"] == 4


def test_the_paper_sweeps_come_out_right_with_the_table_in_force():
    assert calibrate.sweep_errors(calibrate.CALIBRATION, [(0, 0.0)]) == 0


def test_units_differ_from_one_another_as_much_as_on_the_recorded_chip():
    """The per-neuron share of the mismatch is fitted to how far the chip's units of one
    population spread in spike count; every circuit at the whole CV would spread them ≈ 4× more."""
    chip = calibrate.chip_unit_spread()
    model = calibrate.unit_spread(calibrate.CALIBRATION)
    uniform = calibrate.unit_spread(calibrate.CALIBRATION.with_values(neuron_mismatch=1.0), seeds=range(4))
    print(f"\nspread of spike counts across units: chip {chip:.1%}, model {model:.1%}, "
          f"all circuits at CV 0.2 {uniform:.1%}")
    assert 0.75 < model / chip < 1.33
    assert uniform > 2.5 * chip


def test_a_fit_stage_brings_a_perturbed_table_back_to_the_recording():
    stage = calibrate.STAGES[0]
    factor = ("efficacy", "AMPA")
    start = calibrate.put(calibrate.CALIBRATION, factor, 5.0 * calibrate.get(calibrate.CALIBRATION, factor))

    def count_errors(table):
        report = recordings.compare(stage.recording, RunSettings(mismatch_cv=0.0, calibration=table))
        return [abs(report["simulated"][p]["count"] / chip["count"] - 1) for p, chip in report["recorded"].items()]

    assert min(count_errors(start)) > TOLERANCE
    fitted, _, (stage_cost,) = calibrate.fit(start, generations=3, population=4, workers=1, progress=False,
                                            stages=(stage,))
    assert stage_cost < calibrate.cost(start, (stage.recording,)) / 2
    assert max(count_errors(fitted)) <= TOLERANCE  # the stage's factors trade off: check the response


def test_the_neuron_mismatch_share_is_where_model_and_chip_units_spread_alike():
    seeds = range(2)
    share = calibrate.fit_neuron_mismatch(calibrate.CALIBRATION, seeds=seeds)
    model = calibrate.unit_spread(calibrate.put(calibrate.CALIBRATION, calibrate.NEURON_MISMATCH, share), seeds=seeds)
    assert 0.05 < share < 0.6
    assert abs(model / calibrate.chip_unit_spread() - 1) < 0.15


# --- held out: recordings the table never saw (other offsets and sizes, four joints on one core,
# the full network at the paper's biases) — does the calibration generalise?

_NMDA_TAIL = ("last spike too late (≈ 22 vs 15 ms): at the paper's NMDA gain (4,120) the model's NMDA-driven "
              "units end in a slow tail that the chip's do not have — at the fitted (4,80) they end in time")
HELD_OUT_GAPS = {
    ("interpolator_4x4", "cmprobp"): _NMDA_TAIL,
    ("interpolator_4x4", "cmprefp"): _NMDA_TAIL,
    ("interpolator_4x4", "linh"): _NMDA_TAIL + " (here the robot's drive goes through NMDA)",
    ("interpolator_4x4", "cmpout"): "the AND output answers a match with 2 spikes within 1 ms, the chip's with "
                                    "1-7 (median 1.5) within 2.5 ms",
    ("interpolator_4x4", "out_inA"): "18 vs 30 spikes: it relays the AND output's spikes, within 1 ms in the "
                                     "model, over 2.5 ms on the chip",
    ("interpolator_4x4", "signal"): "the output AND fires 2 spikes as the chip's, but within 1 ms, the chip's "
                                    "within 2.5 ms (as cmpout)",
    ("interpolator_4x4", "fine"): "core 1 answers an AMPA burst weaker on the chip (20 spikes) than core 0 (28); "
                                  "no fitted recording holds a core-1 neuron, so the model has no core-1 factor",
}
"""(recording, population) → why the model misses the ±25 % there (known defects, issue #2)."""


def _held_out_cases():
    for name in recordings.HELD_OUT:
        for pop in recordings.population_medians(recordings.load(name)):
            gap = HELD_OUT_GAPS.get((name, pop))
            yield pytest.param(name, pop, marks=pytest.mark.xfail(strict=True, reason=gap) if gap else ())


HELD_OUT_OTHER_RESPONDERS = {"interpolator_4x4": [10, 11]}
"""Cases where the chip's responders differ from the model's: in the full network's cases 10 and 11
(reference 3, robot in coarse cell 2) the chip's AND units 2 and 3 fire once each on one input —
which no model with alike AND units can match together with cases 2, 3, 6, 7 (test below)."""


@pytest.mark.parametrize("name", recordings.HELD_OUT)
def test_held_out_recordings_have_the_same_responders(report, name):
    print(f"\n{name}: same responders in {report[name]['same_responders']:.0%} of {report[name]['cases']} cases")
    assert report[name]["mismatched_cases"] == HELD_OUT_OTHER_RESPONDERS.get(name, [])


def _and_units(case, pop="cmpout"):
    return {i: case.neurons[(p, i)][0] for p, i in case.active() if p == pop}


def test_no_model_with_alike_and_units_gets_more_than_14_of_the_full_networks_16_cases():
    """Why cases 10 and 11 stay wrong (issue #16): they are cases 2, 3, 6, 7 shifted by AND units.
    In each the robot is in coarse cell k and the reference in k + 1, so AND units k and k + 1 each
    get one input. The chip's units 0, 1 stay silent (k = 0, 1) and its units 2, 3 fire once
    (k = 2); on a match its units 2, 3 fire 4-7 spikes, units 0, 1 only 1-2. Its units differ.
    The mismatch-free model's are alike: the same answer to a match on every unit and the same
    answer, shifted, to every one-input case. So it is right in cases 2, 3, 6, 7 or in 10, 11,
    never in all six."""
    chip = recordings.load("interpolator_4x4")
    model = recordings.simulate("interpolator_4x4", RunSettings(mismatch_cv=0.0))
    cell = [(min(i for p, i in c.active() if p == "cmprobp"), min(i for p, i in c.active() if p == "cmprefp"))
            for c in chip]
    one_input = [k for k, (robot, ref) in enumerate(cell) if ref == robot + 1]
    assert one_input == [2, 3, 6, 7, 10, 11]
    assert [_and_units(chip[k]) for k in one_input] == [{}] * 4 + [{2: 1, 3: 1}] * 2
    match = [k for k, (robot, ref) in enumerate(cell) if robot == ref]
    per_unit = [[_and_units(chip[k])[unit] for k in match if cell[k][0] == unit] for unit in range(4)]
    assert max(per_unit[0] + per_unit[1]) <= 2 < 4 <= min(per_unit[2] + per_unit[3])
    # the model: every unit alike, on a match and on one input
    answers = {(model[k].neurons[("cmpout", cell[k][0])][0], round(model[k].neurons[("cmpout", cell[k][0])][1], 6))
               for k in match}
    assert len(answers) == 1
    shifted = {frozenset(i - cell[k][0] for i in _and_units(model[k])) for k in one_input}
    assert len(shifted) == 1
    # so the best any such model can do on the six one-input cases: 4 (silent) or 2 (firing)
    assert max(sum(_and_units(chip[k]) == {} for k in one_input),
               sum(_and_units(chip[k]) != {} for k in one_input)) == 4


@pytest.mark.parametrize("name,population", list(_held_out_cases()))
def test_held_out_counts_and_durations_within_25_percent(report, name, population):
    chip, model = report[name]["recorded"][population], report[name]["simulated"].get(population)
    assert model is not None, f"{population} stays silent in the model"
    print(f"\n{name} {population}: count {chip['count']} vs {model['count']}, "
          f"last spike {chip['duration_ms']} vs {model['duration_ms']:.1f} ms")
    assert abs(model["count"] / chip["count"] - 1) <= TOLERANCE
    assert abs(model["duration_ms"] / chip["duration_ms"] - 1) <= TOLERANCE


def test_a_recording_of_ones_own_replays_like_the_shipped_one(tmp_path):
    """`of_network` describes a file by its script's sizes; a wrong size is named, not mis-mapped."""
    source = recordings.RECORDINGS["wta_ring16_offset3"]
    own = tmp_path / "mine.txt"
    own.write_text(resources.files("spikearm.data").joinpath(source.file).read_text())
    settings = RunSettings(mismatch_cv=0.0)
    mine = recordings.compare(recordings.of_network(own, "wta", positions=16, offsets=(3,)), settings)
    shipped = recordings.compare("wta_ring16_offset3", settings)
    assert mine["recorded"] == shipped["recorded"] and mine["simulated"] == shipped["simulated"]
    assert mine["recording"] == "mine.txt"
    with pytest.raises(ValueError, match=r"neuron ids \[37\] are not in the network.*positions"):
        recordings.load(recordings.of_network(own, "wta", positions=8, offsets=(3,)))
    own.write_text("{'events': []}")
    with pytest.raises(ValueError, match="not a recording in the authors' format"):
        recordings.load(recordings.of_network(own, "wta", positions=16, offsets=(3,)))


def test_cli_compares_ones_own_recording_and_draws_it(tmp_path, capsys):
    from spikearm.cli import main

    own = tmp_path / "four_rings.txt"
    own.write_text(resources.files("spikearm.data").joinpath("wta_4joints_ring4_offset1.txt").read_text())
    main(["calibrate", "--recording", str(own), "--joints", "4", "--offset", "1", "--plot", str(tmp_path / "png"),
          "--json", str(tmp_path / "cmp.json")])
    out = capsys.readouterr().out
    assert "four_rings.txt (held out): same responding neurons in 100% of 16 cases" in out
    assert (tmp_path / "png" / "four_rings.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "cmp.json").read_text())["recordings"][0]["cases"] == 16
    with pytest.raises(SystemExit) as code:  # sizes that do not fit the file: one line, the fix named
        main(["calibrate", "--recording", str(own), "--joints", "2"])
    assert code.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "check its sizes" in err


# --- what the recordings identify (factor ranges), the JSON of `spikearm calibrate`, the bounded table

def _coarse_profiles(monkeypatch):
    """Profiles on a coarse grid (×10 steps, one halving) and the unit spread on 2 instances: the
    same code as `spikearm calibrate --ranges`, a few seconds instead of a minute."""
    monkeypatch.setattr(calibrate, "PROFILE_STEPS", 1)
    monkeypatch.setattr(calibrate, "REFINE", 1)
    monkeypatch.setattr(calibrate, "SPREAD_SEEDS", range(2))


def test_factor_names_are_flat_strings_that_name_the_factor_back():
    for factor in calibrate.table_factors(calibrate.CALIBRATION):
        name = calibrate.factor_name(factor)
        assert isinstance(name, str) and calibrate.factor_named(name) == factor
    assert calibrate.factor_name(("core_efficacy", (2, "SHUNT"))) == "core_efficacy.2.SHUNT"
    assert calibrate.factor_name(("synapse_tau", None)) == "synapse_tau"


def test_the_cli_json_has_every_factor_its_range_and_every_recording(tmp_path, monkeypatch, capsys):
    from spikearm.cli import main

    _coarse_profiles(monkeypatch)
    path = tmp_path / "cal.json"
    main(["calibrate", "--json", str(path)])
    out = json.loads(path.read_text())
    factors = calibrate.factors_dict(calibrate.CALIBRATION)
    assert out["factors"] == pytest.approx(factors) and all(isinstance(k, str) for k in out["factors"])
    assert set(out["factor_ranges"]) == set(factors) and out["factor_range_margin"] > 0
    for name, (low, high) in out["factor_ranges"].items():
        assert low is None or low <= factors[name] * (1 + 1e-9), name
        assert high is None or high >= factors[name] * (1 - 1e-9), name
    assert [r["held_out"] for r in out["recordings"]] == [not r.fitted for r in recordings.RECORDINGS.values()]
    assert [r["name"] for r in out["recordings"] if r["held_out"]] == list(recordings.HELD_OUT)
    assert len(recordings.HELD_OUT) == 5
    for entry in out["recordings"]:
        k, n = entry["same_responders"]
        assert isinstance(k, int) and isinstance(n, int) and 0 <= k <= n == entry["cases"]
        assert set(entry["populations"]) == set(entry["recorded"])
        for ratios in entry["populations"].values():
            assert set(ratios) == {"count_ratio", "last_spike_ratio"}
            assert all(isinstance(v, float) and v >= 0 for v in ratios.values())
    fitted = {r["name"]: r for r in out["recordings"] if not r["held_out"]}
    assert all(r["same_responders"][0] == r["same_responders"][1] for r in fitted.values())
    assert out["sweep_errors"]["nominal"] == 0
    assert "factor ranges" in capsys.readouterr().out


def test_an_identified_factor_has_a_finite_range_and_an_unseen_one_has_none():
    """τ of the synapses sets every burst's duration: a few % off moves the fitted recordings'
    last spikes (the other factors held). The WTA's SHUNT (core 0) acts only between the
    recordings' cases, one input at a time, so nothing in them bounds it from below."""
    tau = calibrate.factor_range(calibrate.CALIBRATION, ("synapse_tau", None), steps=4, refine=2)
    value = calibrate.get(calibrate.CALIBRATION, ("synapse_tau", None))
    low, high = tau["range"]
    assert low is not None and high is not None and 0.5 * value < low <= value <= high < 2 * value
    shunt = calibrate.factor_range(calibrate.CALIBRATION, ("core_efficacy", (0, "SHUNT")), steps=1, refine=0)
    assert shunt["range"][0] is None


def test_the_bounded_table_keeps_every_factor_within_its_bounds():
    low, high = calibrate.BOUNDS
    assert (low, high) == (0.2, 5.0)
    assert set(calibrate.factors_dict(BOUNDED)) >= set(calibrate.factors_dict(calibrate.CALIBRATION))
    for factor in calibrate.table_factors(BOUNDED):
        ratio = calibrate.get(BOUNDED, factor) / calibrate.nominal(factor)
        assert low * (1 - 1e-6) <= ratio <= high * (1 + 1e-6), calibrate.factor_name(factor)
    clipped = calibrate.clipped(calibrate.CALIBRATION, calibrate.BOUNDS)
    assert all(low <= calibrate.get(clipped, f) / calibrate.nominal(f) <= high
               for f in calibrate.table_factors(clipped))


def test_in_the_box_the_wta_fits_but_the_and_answers_one_input():
    """The issue-#16 question: with every factor within [0.2, 5] × nominal the WTA recording fits as
    well as with CALIBRATION, but the comparator's AND output fires on one input (its inhibitor's
    SHUNT, at the authors' gain (0, 20), is ~1e5 too weak for its relays' NMDA (4, 80)); exempting
    core 2's SHUNT alone brings back the same responders on both recordings and the nominal sweeps."""
    settings = lambda table: RunSettings(mismatch_cv=0.0, calibration=table)  # noqa: E731
    wta = recordings.compare("wta_ring4_offset1", settings(BOUNDED))
    assert wta["same_responders"] == 1.0
    assert all(abs(wta["simulated"][p]["count"] / chip["count"] - 1) <= TOLERANCE
               for p, chip in wta["recorded"].items())
    assert recordings.compare("comparator_4pos", settings(BOUNDED))["same_responders"] < 0.5
    exempt = calibration.BOUNDED_EXCEPT_SHUNT
    outside = [calibrate.factor_name(f) for f in calibrate.table_factors(exempt)
               if not 0.2 <= calibrate.get(exempt, f) / calibrate.nominal(f) <= 5.0]
    assert outside == ["core_efficacy.2.SHUNT"]
    for name in recordings.NAMES:
        assert recordings.compare(name, settings(exempt))["same_responders"] == 1.0
    assert calibrate.sweep_errors(exempt, [(0, 0.0)]) == 0


def test_the_wta_recording_fixes_tau_times_the_log_of_the_jump_not_the_jump():
    """A ridge: with τ held, ten times the AMPA jump costs the WTA recording far more than the
    table; with τ refitted at that jump, about as little — the recordings fix τ·ln(jump/rheobase)."""
    (m, held, partner, refitted), = calibrate.ridge(calibrate.CALIBRATION, ("efficacy", "AMPA"), ("synapse_tau", None),
                                                   [10.0], names=("wta_ring4_offset1",))
    table = calibrate.cost(calibrate.CALIBRATION, ("wta_ring4_offset1",))
    print(f"\nAMPA ×10: τ held {held:.3f}, τ ×{partner:.2f} {refitted:.3f}; table {table:.3f}")
    assert held > 1.0 > 0.2 > refitted and partner < 0.9
