"""The paper's three experiments on the chip model, asserted at the level of spikes."""

import numpy as np
import pytest

from spikearm.chip.settings import RunSettings
from spikearm.experiments.sweeps import (
    comparator_case_correct,
    comparator_cases,
    sweep_comparator,
    sweep_interpolator,
    sweep_wta,
    wta_case_correct,
)


@pytest.mark.parametrize("n,x", [(4, 1), (4, 2), (8, 3), (16, 3), (6, -1)])
def test_wta_shifts_every_input_with_no_off_target_winner(n, x, nominal):
    result = sweep_wta(n, x, "wrap", nominal)
    assert len(result.cases) == n
    for case in result.cases:
        assert wta_case_correct(case, n, x), case


def test_clamped_wta_stops_at_the_end(nominal):
    result = sweep_wta(6, 2, "clamp", nominal)
    winners = [int(np.argmax(c["inner_counts"])) for c in result.cases]
    assert winners == [2, 3, 4, 5, 5, 5]
    assert all(wta_case_correct(c, 6, 2, "clamp") for c in result.cases)


@pytest.mark.parametrize("n", [4, 8])
def test_comparator_truth_table(n, nominal):
    result = sweep_comparator(n, nominal)
    assert [(c["robot"], c["reference"]) for c in result.cases] == comparator_cases(n)
    assert len(result.cases) == n + n * (n + 1)
    for case in result.cases:
        assert comparator_case_correct(case), case


@pytest.mark.parametrize("coarse,fine,offset,threshold", [(4, 4, 1, None), (4, 4, 1, 2), (6, 4, 2, None)])
def test_interpolator_signals_exactly_when_the_reference_is_reached(coarse, fine, offset, threshold, nominal):
    result = sweep_interpolator(coarse, fine, offset, threshold, nominal)
    f_star = result.header["fine_threshold"]
    assert f_star == (1 if threshold is None else threshold)
    for case in result.cases:
        expected = case["robot_coarse"] == case["reference"] and case["robot_fine"] == f_star
        assert (case["signal_count"] > 0) == expected, case
        winner = int(np.argmax(case["inner_counts"]))
        assert winner == (case["reference"] + offset) % coarse
        assert sum(case["inner_counts"]) == case["inner_counts"][winner]
    reached = [c["reference"] for c in result.cases if c["signal_count"]]
    assert reached == list(range(coarse - offset))


SEEDS = range(8)


def test_wta_and_comparator_survive_device_mismatch():
    """CV 0.2 across seeds: report the fraction of correct cases."""
    wta_ok, cmp_ok = [], []
    for seed in SEEDS:
        settings = RunSettings(seed=seed, mismatch_cv=0.2)
        wta_ok += [wta_case_correct(c, 4, 1) for c in sweep_wta(4, 1, "wrap", settings).cases]
        cmp_ok += [comparator_case_correct(c) for c in sweep_comparator(4, settings).cases]
    print(f"\nmismatch CV 0.2, {len(SEEDS)} seeds: WTA {np.mean(wta_ok):.1%} correct, "
          f"comparator {np.mean(cmp_ok):.1%} correct")
    assert np.mean(wta_ok) >= 0.95
    # the AND unit is the fragile part: its one-vs-two-input window is a factor < 2 wide
    # (docs/model.md, "Device mismatch"); measured 97 %
    assert np.mean(cmp_ok) >= 0.9


def population_totals(result):
    counts = result.record.counts(result.layout.n_neurons)
    return {name: int(counts[sl].sum()) for name, sl in result.layout.neuron_slices.items()}


def responses(result, population):
    """Cases in which `population` fired."""
    ids = set(result.layout.ids(population).tolist())
    return sum(bool(ids & fired) for fired in responders(result))


def responders(result):
    """Per case, the set of neurons that fired."""
    out = []
    for start in result.case_starts_s:
        w = result.record.window(start, start + result.settings.protocol.case_s)
        out.append(set(w.ids.tolist()))
    return out


@pytest.mark.parametrize("run", [
    lambda s: sweep_wta(4, 1, "wrap", s),
    lambda s: sweep_comparator(4, s),
    lambda s: sweep_interpolator(4, 4, 1, None, s),
], ids=["wta", "comparator", "interpolator"])
def test_halving_the_time_step_changes_spike_counts_by_less_than_5_percent(run):
    dt = RunSettings().dt_s
    for cv in (0.2, 0.0):
        a, b = run(RunSettings(seed=3, mismatch_cv=cv)), run(RunSettings(seed=3, mismatch_cv=cv, dt_s=dt / 2))
        coarse, fine = population_totals(a), population_totals(b)
        total_a, total_b = sum(coarse.values()), sum(fine.values())
        print(f"\nCV {cv}: dt {dt * 1e6:g} µs vs {dt * 5e5:g} µs: {total_a} vs {total_b} spikes")
        assert abs(total_a - total_b) / total_b < 0.05
    # on the nominal chip, per population and per case too (under mismatch an AND unit sitting
    # right at its threshold may gain or lose its one or two spikes, and the full-network sweep
    # then takes another path through its cases). An AND output answers a match with two
    # spikes; the relays after it (out_inA, then out_cmpA and out_linh) answer them with a
    # train whose slow tail the time grid moves, so such a population may move by up to 15 %
    # while the sweep's total stays within 5 %.
    for name in coarse:
        if fine[name] >= 40:  # enough spikes for a percentage to mean something
            allowed = max(0.15 * fine[name], responses(b, name))  # one spike per burst
            assert abs(coarse[name] - fine[name]) <= allowed, (name, coarse[name], fine[name])
    assert responders(a) == responders(b)


def test_a_16_ring_at_4_entries_per_synapse_survives_device_mismatch():
    """The 16-ring as deployed (its inner neurons' 64 entries: 4 per synapse, twice the spread of
    the authors' 16) keeps every case at CV 0.2 — measured 640 of 640 on seeds 0-39."""
    ok = [wta_case_correct(c, 16, 3) for seed in SEEDS
          for c in sweep_wta(16, 3, "wrap", RunSettings(seed=seed, mismatch_cv=0.2)).cases]
    print(f"\n16-ring, CV 0.2, {len(SEEDS)} seeds: {np.mean(ok):.1%} correct")
    assert np.mean(ok) >= 0.95


def test_a_sweep_says_per_case_what_the_paper_network_answers_and_which_cases_differ():
    """Nominal: every case as expected. CV 0.3, seed 1: the comparator's unit 1 stays silent on robot 1
    with reference 1 (case 11), and the summary and JSON say so."""
    nominal = sweep_comparator(4, RunSettings(0, 0.0)).to_dict()
    want = [r if r is not None and r == q else None for r, q in comparator_cases(4)]
    assert [c["expected"]["output"] for c in nominal["cases"]] == want and want.count(None) == 20
    assert nominal["differ"] == [] and nominal["as_expected"] == 24
    mismatched = sweep_comparator(4, RunSettings(1, 0.3))
    d = mismatched.to_dict()
    assert d["differ"] == [11] and not d["cases"][11]["as_expected"]
    assert (d["cases"][11]["robot"], d["cases"][11]["reference"], sum(d["cases"][11]["output_counts"])) == (1, 1, 0)
    assert "robot 1 reference 1: output [0, 0, 0, 0]   DIFFERS: expected output [1] alone" in mismatched.summary()
    assert mismatched.summary().endswith("23 of 24 cases as the paper's network answers them; differ: case 11")
