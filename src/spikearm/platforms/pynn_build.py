"""Build and run a PyNN model described as JSON (`spikearm export --format pynn` writes one, with this
file beside it): populations, spike-source inputs and projections in PyNN's units (ms, mV, nA,
nF). Needs only PyNN and a backend; spikearm runs its PyNN models with this same code.

    python NAME.py NAME.json [--backend nest|spiNNaker] [--duration-ms 100] [--input POP:INDEX:T1,T2,..]

runs the model with the given input spikes and prints each population's spike count.
"""

import argparse
import importlib
import json


def backend(name):
    """The PyNN backend module `pyNN.<name>` (nest, spiNNaker, ...)."""
    return importlib.import_module(f"pyNN.{name}")


def cell_type(sim, population):
    """A population's PyNN cell: `IF_curr_exp` or a LIF point neuron with one exponential current
    receptor per dendrite it receives on (`receptors`: name → tau_syn, ms)."""
    params = population["parameters"]
    if population["cell"] == "IF_curr_exp":
        return sim.IF_curr_exp(**params)
    receptors = {name: sim.CurrExpPostSynapticResponse(tau_syn=tau) for name, tau in population["receptors"].items()}
    return sim.PointNeuron(sim.LIF(**params), **receptors)


def build(sim, model, record=True):
    """Set `sim` up and build `model`: returns population name → PyNN Population (inputs are
    SpikeSourceArrays; neuron populations record spikes if `record`)."""
    sim.setup(timestep=model["timestep_ms"], min_delay=model["timestep_ms"])
    pops = {}
    for inp in model["inputs"]:
        pops[inp["name"]] = sim.Population(inp["size"], sim.SpikeSourceArray(spike_times=[]), label=inp["name"])
    for pop in model["populations"]:
        pops[pop["name"]] = sim.Population(pop["size"], cell_type(sim, pop), label=pop["name"])
        if record:
            pops[pop["name"]].record("spikes")
    for proj in model["projections"]:
        rows = [(int(i), int(j), float(w), float(proj["delay_ms"])) for i, j, w in
                zip(proj["pre"], proj["post"], proj["weight_nA"])]
        sim.Projection(pops[proj["source"]], pops[proj["target"]],
                       sim.FromListConnector(rows, column_names=["weight", "delay"]),
                       sim.StaticSynapse(), receptor_type=proj["receptor"])
    return pops


def spikes(population):
    """(index within the population, time ms) of the spikes recorded since the last call."""
    out = []
    for k, train in enumerate(population.get_data("spikes", clear=True).segments[0].spiketrains):
        out += [(int(train.annotations.get("source_index", k)), float(t)) for t in train.magnitude]
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description="Run a PyNN model written by `spikearm export --format pynn`.")
    parser.add_argument("model")
    parser.add_argument("--backend", default="nest")
    parser.add_argument("--duration-ms", type=float, default=100.0)
    parser.add_argument("--input", action="append", default=[], help="POP:INDEX:T1,T2,... input spike times (ms)")
    args = parser.parse_args(argv)
    with open(args.model) as f:
        model = json.load(f)
    sim = backend(args.backend)
    pops = build(sim, model)
    for text in args.input:
        name, index, times = text.split(":")
        pops[name][int(index)].spike_times = sim.Sequence(sorted(float(t) for t in times.split(",")))
    sim.run(args.duration_ms)
    for pop in model["populations"]:
        print(f"{pop['name']}: {len(spikes(pops[pop['name']]))} spikes")
    sim.end()


if __name__ == "__main__":
    main()
