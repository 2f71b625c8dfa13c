"""The same networks on other platforms: a NIR graph read back by the `nir` package, and the PyNN
model run by NEST (a simulator spikearm did not write) giving the paper's sweeps' answers."""

import subprocess
import sys

import numpy as np
import pytest

from spikearm.chip.instance import from_spec
from spikearm.chip.interface import Target
from spikearm.chip.settings import RunSettings
from spikearm.dynapse2 import limits
from spikearm.experiments.sweeps import sweep_comparator, sweep_wta
from spikearm.network import topologies
from spikearm.platforms import nir_graph, pynn

nir = pytest.importorskip("nir", reason="NIR export needs the nir package (pip install nir)")
pytest.importorskip("pyNN.nest", reason="the PyNN tests need PyNN with NEST (pip install pyNN nest-simulator)")

NOMINAL = RunSettings(mismatch_cv=0.0)
DT_S = 5e-5
"""The NEST runs' time step: twice the model's default, to halve their time (the answers hold)."""


def test_nir_graph_holds_every_population_and_the_chips_synapses(tmp_path):
    """Written with nir.write and read back with nir.read: a LIF per neuron population of its size,
    an Input per input population, and the WTA's outR → inR weights exactly the chip's jumps at
    the shifted positions (i → i + 1), on AMPA's time constant."""
    net = topologies.shifted_wta(4, 1)
    nir_graph.write(tmp_path / "wta.nir", net)
    g = nir.read(str(tmp_path / "wta.nir"))
    lifs = {k: v for k, v in g.nodes.items() if isinstance(v, nir.LIF)}
    assert {k: v.tau.shape[0] for k, v in lifs.items()} == {"outR": 4, "inR": 4}
    assert [k for k, v in g.nodes.items() if isinstance(v, nir.Input)] == ["reference"]
    w = g.nodes["outR>inR.AMPA"].weight
    chip = from_spec(net, 0, 0.0)
    jump = chip.syn_jump_A[chip.syn_ptr[chip.ids("outR")[0]]]
    assert np.array_equal(np.argwhere(w > 0), [[0, 3], [1, 0], [2, 1], [3, 2]])  # (post, pre)
    assert np.allclose(w[w > 0], jump, rtol=1e-6, atol=0)
    assert np.all(g.nodes["inR>inR.SHUNT"].weight[~np.eye(4, dtype=bool)] < 0)  # every other inner: inhibition
    ampa = limits.DENDRITES.index("AMPA")
    assert np.allclose(g.nodes["inR.AMPA"].tau, chip.synapse_tau_s[ampa, chip.ids("inR")], rtol=1e-6, atol=0)
    assert ("outR>inR.AMPA", "inR.AMPA") in g.edges and ("inR.AMPA", "inR") in g.edges


def test_nir_export_of_the_closed_loop_delays_the_and_units_inhibition(tmp_path):
    """The loop's network as `spikearm export --format nir` writes it: its neuron populations, and
    the AND units' precise-delay GABA through Delay nodes."""
    from spikearm.cli import main

    main(["export", "--coarse", "4", "--fine", "4", "--offset", "1", "--joints", "1", "--preset", "paper",
          "--format", "nir", "--out", str(tmp_path / "net.nir")])
    g = nir.read(str(tmp_path / "net.nir"))
    lifs = {k for k, v in g.nodes.items() if isinstance(v, nir.LIF)}
    assert {"outR", "inR", "cmpout", "signal", "fine", "refR"} <= lifs
    delays = {k: v.delay for k, v in g.nodes.items() if isinstance(v, nir.Delay)}
    assert set(delays) == {"linh>cmpout.GABA.delay", "out_linh>signal.GABA.delay"}
    assert all(np.all(d > 0) for d in delays.values())


def verdicts(result) -> list:
    return [case["as_expected"] for case in result.cases]


def test_the_wta_on_nest_answers_as_the_chip_model():
    """Each burst's inner winner on NEST is the shifted position alone, as on the nominal chip
    model, with a spike count of the same order (62 on the model, 83 on NEST measured)."""
    target = Target.parse("pynn:nest")
    settings = RunSettings(mismatch_cv=0.0, dt_s=DT_S)
    on_nest, on_model = sweep_wta(4, 1, "wrap", settings, target=target), sweep_wta(4, 1, "wrap", settings)
    assert verdicts(on_nest) == verdicts(on_model) == [True] * 4
    for a, b in zip(on_nest.cases, on_model.cases):
        winner = (a["input"] + 1) % 4
        assert [k for k, c in enumerate(a["inner_counts"]) if c] == [winner]
        assert 0.5 < a["inner_counts"][winner] / b["inner_counts"][winner] < 2.0
    assert on_nest.chip == "pynn:nest"


def test_the_comparator_on_nest_gives_the_chip_models_verdicts():
    """All 24 robot/reference cases: the AND output fires for robot = reference only, on NEST as on
    the nominal chip model — without the NMDA gate the LIF form drops."""
    settings = RunSettings(mismatch_cv=0.0, dt_s=DT_S)
    on_nest = sweep_comparator(4, settings, target=Target.parse("pynn:nest"))
    assert verdicts(on_nest) == verdicts(sweep_comparator(4, settings)) == [True] * 24
    fired = [(c["robot"], c["reference"]) for c in on_nest.cases if any(c["output_counts"])]
    assert fired == [(k, k) for k in range(4)]


def test_the_authors_spinnaker_wta_shifts_every_input(capsys, tmp_path):
    """`sweep wta --chip pynn:nest --preset paper`: the authors' IF_curr_exp model shifts each input
    by the offset, its winner answering each of the burst's 10 spikes."""
    from spikearm.cli import main

    main(["sweep", "wta", "--positions", "4", "--offset", "1", "--chip", "pynn:nest", "--preset", "paper",
          "--json", str(tmp_path / "w.json")])
    out = capsys.readouterr().out
    assert "4 of 4 cases as the paper's network answers them" in out
    for i in range(4):
        counts = [0] * 4
        counts[(i + 1) % 4] = 10
        assert f"input {i}: inner winners [{(i + 1) % 4}] counts {counts}" in out


def test_the_exported_pynn_model_runs_on_its_own(tmp_path):
    """`export --format pynn` writes a JSON model and its runner; the runner, with only PyNN and NEST,
    answers a reference burst on the WTA's outer and inner rings."""
    net = topologies.shifted_wta(4, 1)
    runner = pynn.write(tmp_path / "wta.json", pynn.model(net, "paper"))
    times = ",".join(str(5 + 2 * k) for k in range(10))
    done = subprocess.run([sys.executable, str(runner), str(tmp_path / "wta.json"), "--input", f"reference:0:{times}",
                           "--duration-ms", "60"], capture_output=True, text=True, check=True, cwd=tmp_path)
    assert "outR: 10 spikes" in done.stdout and "inR: 10 spikes" in done.stdout, done.stdout


@pytest.mark.parametrize("argv, says", [
    (["sweep", "wta", "--chip", "pynn:brian"], "--chip 'pynn:brian': use model, virtual"),
    (["sweep", "wta", "--preset", "paper"], "--preset paper maps the network onto PyNN"),
    (["sweep", "wta", "--chip", "pynn:nest", "--preset", "paper", "--mismatch", "0.2"], "has no device mismatch"),
    (["calibrate-chip", "--joint", "J1", "--chip", "pynn:nest", "--out", "c.json"], "digital platform"),
    (["board", "check", "--chip", "pynn:nest"], "digital platform"),
])
def test_platform_mistakes_get_one_line(argv, says, capsys, tmp_path, monkeypatch):
    from spikearm.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as code:
        main(argv)
    err = capsys.readouterr().err
    assert code.value.code == 2 and err.count("\n") == 1 and says in err, err


def test_a_backend_that_is_not_installed_says_how_to_get_it():
    """sPyNNaker is not installed here: one line naming it and how to install it."""
    with pytest.raises(RuntimeError, match="pip install sPyNNaker"):
        pynn.runtime("spinnaker")


def test_the_closed_loop_on_nest_reaches_every_point(tmp_path):
    """`spikearm run --chip pynn:nest`: the paper's J1 loop, its network on NEST and the simulated
    joint in lock step, reaches 0, 3, 1, 2 in order and completes (nominal: no mismatch on NEST)."""
    import json

    from spikearm.cli import main

    main(["run", "--joint", "J1", "--trajectory", "0,3,1,2", "--range", "-60,60", "--preset", "paper",
          "--chip", "pynn:nest", "--json", str(tmp_path / "r.json")])
    run = json.loads((tmp_path / "r.json").read_text())
    joint = run["joints"][0]
    assert joint["completed"] and joint["reached"] == [0, 3, 1, 2], joint
    assert run["settings"]["chip"] == "pynn:nest" and run["settings"]["mismatch_cv"] == 0.0
