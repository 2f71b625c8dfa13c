"""The same chip model in Brian2: the peer of the benchmarks (optional extra `.[bench]`).

Equations are those of spikearm's engine (docs/model.md): u = ln(I_mem) advanced by the same
linearly implicit Euler step, never past the membrane's equilibrium (a per-step code block, as
Brian2's built-in integrators are all explicit), four exponentially decaying DPI currents (exact)
charged by per-synapse pulses after their delays, NMDA gating, subtractive GABA, shunting SHUNT,
adaptation, refractory period, I_mem ≥ I_0.
"""

import time

import numpy as np

from spikearm.engine.simulator import synapse_steps

MEMBRANE_STEP = """
shunt = 1 + I_shunt / leak
drive = gain / leak * (i_in - leak)
f = (drive - shunt * x) / (tau_mem * (x + gain))
df = -x * (shunt * gain + drive) / (tau_mem * (x + gain) ** 2)
u_eq = log(clip(drive / shunt, 1e-30, 1e30))
u_step = u + clip(f * dt / (1 - df * dt), -1e9, 30)
u_step = int(drive > shunt * x) * clip(u_step, -1e9, u_eq) + int(drive <= shunt * x) * clip(u_step, u_eq, 1e9)
u = clip(u + int(not_refractory) * (u_step - u), logI0, 1e9)
"""
EQUATIONS = """
x = exp(u) : 1
i_nmda = I_nmda * int(x > nmda_thr) : 1
i_in = clip(dc + I_ampa + i_nmda - I_gaba - I_ahp, 0, 1e9) : 1
u : 1
dI_ampa/dt = -I_ampa / tau_ampa : 1
dI_nmda/dt = -I_nmda / tau_nmda : 1
dI_gaba/dt = -I_gaba / tau_gaba : 1
dI_shunt/dt = -I_shunt / tau_shunt : 1
dI_ahp/dt = -I_ahp / tau_ahp : 1
leak : 1
gain : 1
dc : 1
nmda_thr : 1
log_thr : 1
ahp_jump : 1
tau_mem : second
tau_ampa : second
tau_nmda : second
tau_gaba : second
tau_shunt : second
tau_ahp : second
refr : second
"""
DENDRITE_VARS = ("I_ampa", "I_nmda", "I_gaba", "I_shunt")
PA = 1e12
"""Currents are carried in pA inside Brian2 (dimensionless), to keep float32-like ranges sane."""


def run(chip, inputs, duration_s, dt_s, target, workdir=None, threads=0):
    """Simulate `chip` with `inputs` in Brian2 on `target` ('cpp_standalone' with `threads` OpenMP
    threads, 0 for none, or 'cython').

    Returns dict(run_s, compile_s, spikes) — run_s is the simulation loop alone, timed by Brian2's
    binary: without OpenMP by CPU time (std::clock), with it by the wall clock (omp_get_wtime); the
    cython run by the wall clock (time.perf_counter around net.run)."""
    import brian2 as b2

    b2.start_scope()
    if target == "cpp_standalone":
        b2.set_device("cpp_standalone", directory=workdir, build_on_run=False)
        b2.prefs.devices.cpp_standalone.openmp_threads = threads
    else:
        b2.set_device("runtime")
        b2.prefs.codegen.target = target
    b2.defaultclock.dt = dt_s * b2.second
    n, m = chip.n_neurons, chip.n_inputs
    i0 = 0.5e-12 * PA
    g = b2.NeuronGroup(n, EQUATIONS, threshold="u > log_thr", reset="u = log(I0); I_ahp += ahp_jump",
                       refractory="refr", method="exact", namespace={"I0": i0, "logI0": np.log(i0)})
    g.u = np.log(i0)
    for name, arr in (("leak", chip.leak_A), ("gain", chip.gain_A), ("dc", chip.dc_A),
                      ("nmda_thr", chip.nmda_threshold_A), ("ahp_jump", chip.ahp_jump_A)):
        setattr(g, name, arr.astype(float) * PA)
    g.log_thr = np.log(chip.threshold_A.astype(float) * PA)
    g.tau_mem = chip.tau_mem_s.astype(float) * b2.second
    for d, var in enumerate(("tau_ampa", "tau_nmda", "tau_gaba", "tau_shunt")):
        setattr(g, var, np.minimum(chip.synapse_tau_s[d].astype(float), 1e6) * b2.second)
    g.tau_ahp = np.minimum(chip.ahp_tau_s.astype(float), 1e6) * b2.second
    # spikearm holds a neuron for refr_steps steps after its spike step; Brian2 lets it integrate
    # again once refractory has elapsed, one step earlier: add that step
    g.refr = (np.rint(chip.refractory_s.astype(float) / dt_s) + 1) * dt_s * b2.second
    g.run_regularly(MEMBRANE_STEP, when="groups", order=1)
    # spikearm adds a jump after the step's decay and uses it in the same step; Brian2 applies
    # it, then decays once before use: scale the jumps by 1/decay and send inputs a step early
    decay = np.exp(-dt_s / chip.synapse_tau_s.astype(float))
    delay, pulse, step_jump = synapse_steps(chip, dt_s, decay.astype(np.float32))
    steps = np.maximum(np.floor(inputs.times_s / dt_s + 1e-6).astype(np.int64) - 1, 0)
    pre = np.repeat(np.arange(n + m), np.diff(chip.syn_ptr))
    groups = [g]
    # a generator fires a channel at most once per step: simultaneous spikes go to extra layers
    order = np.lexsort((steps, inputs.channels))
    key = np.stack([inputs.channels[order], steps[order]], 1)
    new_group = np.r_[True, np.any(key[1:] != key[:-1], axis=1)] if len(key) else np.zeros(0, bool)
    start = np.maximum.accumulate(np.where(new_group, np.arange(len(key)), 0)) if len(key) else key[:, 0]
    layer = np.empty(len(key), np.int64)
    layer[order] = np.arange(len(key)) - start
    sources = [(g, 0, pre < n)]
    for k in range(int(layer.max()) + 1 if len(layer) else 1):
        sel = layer == k
        src = b2.SpikeGeneratorGroup(max(m, 1), inputs.channels[sel], steps[sel] * dt_s * b2.second)
        groups.append(src)
        sources.append((src, n, pre >= n))
    for d, var in enumerate(DENDRITE_VARS):
        for source, offset, sel in sources:
            sel = sel & (chip.syn_dendrite == d)
            if not sel.any():
                continue
            s = b2.Synapses(source, g, "w : 1", on_pre=f"{var}_post += w")
            # a pulse of k steps is k synapses, one for each of its steps
            k = pulse[sel]
            post = np.repeat(chip.syn_post[sel].astype(int), k)
            s.connect(i=np.repeat(pre[sel] - offset, k), j=post)
            s.w = np.repeat(step_jump[sel].astype(float), k) * PA / decay[d, post]
            part = np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)
            s.delay = (np.repeat(delay[sel], k) + part) * dt_s * b2.second
            groups.append(s)
    mon = b2.SpikeMonitor(g)
    net = b2.Network(*groups, mon)
    if target != "cpp_standalone":  # runtime targets generate and compile code on first run: not timed
        net.run(dt_s * b2.second)
        duration_s -= dt_s
    t0 = time.perf_counter()
    net.run(duration_s * b2.second)
    if target == "cpp_standalone":
        b2.device.build(directory=workdir, compile=True, run=False)
        compiled = time.perf_counter()
        b2.device.run(directory=workdir)
        run_s, compile_s = b2.device._last_run_time, compiled - t0  # the simulation loop alone
        spikes = int(mon.num_spikes)
        b2.device.reinit()
        b2.device.activate()
        b2.set_device("runtime")
    else:
        done = time.perf_counter()
        run_s, compile_s, spikes = done - t0, None, int(mon.num_spikes)
    return {"run_s": run_s, "compile_s": compile_s, "spikes": spikes}
