"""A plain, uncompiled reference of the engine's step (engine/kernel.py), neuron by neuron.

Same arithmetic as the compiled kernel, written for reading, with the same number types
(float32 state, float64 where the kernel mixes in float64), so that spikes agree exactly.
"""

import math

import numpy as np

F64 = np.float64


def run(sim, duration_s, inputs):
    """(spikes as (step, neuron), final state {imem, syn, ahp, refr_left}) of `sim`'s network from
    rest, every neuron stepped every step; `sim` is not advanced."""
    (leak, gain, thr, dc, tau_mem, refr_steps, nmda_thr, syn_decay, ahp_decay, ahp_jump,
     syn_ptr, syn_post, syn_dend, syn_jump, syn_delay, syn_pulse) = sim.net
    n = len(leak)
    i0 = F64(0.5e-12)
    imem = np.full(n, np.float32(i0), np.float32)
    syn = np.zeros((4, n), np.float32)
    ahp = np.zeros(n, np.float32)
    refr_left = np.zeros(n, np.int64)
    ring = sim.state.pending.shape[0]
    pending = np.zeros((ring, 4, n), np.float32)
    ev_step = np.floor(inputs.times_s / sim.dt_s + 1e-6).astype(np.int64)
    spiked, out = [], []
    dt = F64(sim.dt_s)

    def deliver(pre, t):
        for e in range(syn_ptr[pre], syn_ptr[pre + 1]):
            for k in range(syn_pulse[e]):
                slot = (t + syn_delay[e] + k) % ring
                pending[slot, syn_dend[e], syn_post[e]] = pending[slot, syn_dend[e], syn_post[e]] + syn_jump[e]

    e = 0
    for t in range(int(round(duration_s / sim.dt_s))):
        while e < len(ev_step) and ev_step[e] <= t:
            deliver(n + inputs.channels[e], t)
            e += 1
        for i in spiked:
            deliver(i, t)
        spiked = []
        slot = t % ring
        for i in range(n):
            for d in range(4):
                v = syn[d, i] * syn_decay[d, i] + pending[slot, d, i]
                syn[d, i] = v if v > 1e-21 else np.float32(0)
                pending[slot, d, i] = 0
            ahp[i] = ahp[i] * ahp_decay[i]
            if refr_left[i] > 0:
                refr_left[i] -= 1
                imem[i] = i0
                continue
            x = imem[i]
            i_nmda = F64(syn[1, i]) if x > nmda_thr[i] else F64(0.0)
            i_in = (dc[i] + syn[0, i]) + i_nmda - syn[2, i] - ahp[i]
            i_in = max(i_in, F64(0.0))
            shunt = F64(1.0) + syn[3, i] / leak[i]
            drive = (gain[i] / leak[i]) * (i_in - leak[i])
            g_x = tau_mem[i] * (x + gain[i])
            f = (drive - shunt * x) / g_x
            df = -x * (shunt * gain[i] + drive) / (g_x * (x + gain[i]))
            du = f * dt / (F64(1.0) - df * dt)
            du = min(du, F64(30.0))
            stepped = F64(x) * math.exp(du)
            x_eq = drive / shunt  # the flow's equilibrium: a step may reach it, never cross it
            x = min(stepped, x_eq) if f > 0 else max(stepped, x_eq)
            x = max(x, i0)
            if x >= thr[i]:
                spiked.append(i)
                out.append((t, i))
                ahp[i] = ahp[i] + ahp_jump[i]
                refr_left[i] = refr_steps[i]
                x = i0
            imem[i] = x
    return out, {"imem": imem, "syn": syn, "ahp": ahp, "refr_left": refr_left}
