"""The same networks on other platforms: the LIF form of the chip model (lif), a NIR graph
(nir_graph) and a PyNN model run on NEST or SpiNNaker (pynn)."""
