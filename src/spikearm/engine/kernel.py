"""The compiled network step. All arrays are prepared once by Simulator; nothing is allocated per step.

Per step dt (docs/model.md): synaptic DPI currents decay exactly, delayed pulses charge them, the
membrane DPI current advances in the log domain (linearly implicit Euler on u = ln I_mem, which
stays stable when SHUNT makes the membrane stiff, and never steps past the equilibrium
drive/shunt that the exact flow approaches but cannot cross — a large synaptic jump would
otherwise carry I_mem from rest over threshold in one step), threshold
crossing emits a spike, resets I_mem to I_0 and holds it for the refractory period.

`net` = (leak, gain, thr, dc, tau_mem, refr_steps, nmda_thr, syn_decay, ahp_decay, ahp_jump,
syn_ptr, syn_post, syn_dend, syn_jump, syn_delay, syn_pulse) — per synapse the current its pulse adds
in each of its `syn_pulse` steps, from `syn_delay` steps on (Simulator); `state` = (imem, syn, ahp, refr_left,
pending, spiked, n_spiked). `spiked[:n_spiked[0]]` holds the neurons that fired in the last step.
"""

import numpy as np
from numba import njit

AMPA, NMDA, GABA, SHUNT = 0, 1, 2, 3
MAX_LOG_STEP = 30.0
SYN_FLOOR_A = 1e-21
"""Synaptic currents below this (far under I_0) are zero."""


@njit(cache=True, nogil=True, inline="always")
def deliver(pre, t, net, state):
    """Queue the pulses of presynaptic id `pre` firing at step t (after each entry's delay)."""
    syn_ptr, syn_post, syn_dend, syn_jump, syn_delay, syn_pulse = net[10], net[11], net[12], net[13], net[14], net[15]
    pending = state[4]
    ring = pending.shape[0]
    for e in range(syn_ptr[pre], syn_ptr[pre + 1]):
        for k in range(syn_pulse[e]):  # the pulse charges the DPI over its steps
            pending[(t + syn_delay[e] + k) % ring, syn_dend[e], syn_post[e]] += syn_jump[e]


@njit(cache=True, nogil=True)
def network_step(t, dt_s, i0_A, net, state):
    """Advance every neuron by one step t; afterwards `spiked` holds this step's spikes."""
    leak, gain, thr, dc, tau_mem, refr_steps, nmda_thr, syn_decay, ahp_decay, ahp_jump = net[:10]
    imem, syn, ahp, refr_left, pending, spiked, n_spiked = state
    for s in range(n_spiked[0]):
        deliver(spiked[s], t, net, state)
    n_spiked[0] = 0
    slot = t % pending.shape[0]
    for i in range(imem.shape[0]):
        for d in range(4):
            p = pending[slot, d, i]
            if syn[d, i] == 0.0 and p == 0.0:
                continue  # a silent dendrite stays silent (most of them, most of the time)
            v = syn[d, i] * syn_decay[d, i] + p
            syn[d, i] = v if v > SYN_FLOOR_A else 0.0  # no denormals (slow) from endless decay
            pending[slot, d, i] = 0.0
        ahp[i] *= ahp_decay[i]
        if refr_left[i] > 0:
            refr_left[i] -= 1
            imem[i] = i0_A
            continue
        x = imem[i]
        i_nmda = syn[NMDA, i] if x > nmda_thr[i] else 0.0
        i_in = dc[i] + syn[AMPA, i] + i_nmda - syn[GABA, i] - ahp[i]
        if i_in < 0.0:
            i_in = 0.0
        if x <= i0_A and i_in <= leak[i]:
            imem[i] = i0_A  # at rest with no net drive: the step below would only clamp it back to I_0
            continue
        shunt = 1.0 + syn[SHUNT, i] / leak[i]
        drive = gain[i] / leak[i] * (i_in - leak[i])
        g_x = tau_mem[i] * (x + gain[i])
        f = (drive - shunt * x) / g_x  # du/dt
        df = -x * (shunt * gain[i] + drive) / (g_x * (x + gain[i]))  # ∂f/∂u ≤ 0
        du = f * dt_s / (1.0 - df * dt_s)  # linearly implicit Euler: stable under strong shunting
        if du > MAX_LOG_STEP:
            du = MAX_LOG_STEP
        x_eq = drive / shunt  # where du/dt = 0: the flow never crosses it, so neither may a step
        x = min(x * np.exp(du), x_eq) if f > 0.0 else max(x * np.exp(du), x_eq)
        if x < i0_A:
            x = i0_A
        if x >= thr[i]:
            spiked[n_spiked[0]] = i
            n_spiked[0] += 1
            ahp[i] += ahp_jump[i]
            refr_left[i] = refr_steps[i]
            x = i0_A
        imem[i] = x


@njit(cache=True, nogil=True)
def run_steps(t0, n_steps, dt_s, i0_A, net, state, ev_step, ev_src, ev_pos,
              out_step, out_id, n_out, rec_ids, rec_imem, rec_syn):
    """Advance `n_steps` from absolute step `t0` with input events; return the steps done.

    Stops early (returning fewer steps) when the spike buffer could overflow in the next step.
    """
    n = state[0].shape[0]
    cap = out_step.shape[0]
    n_ev = ev_step.shape[0]
    spiked, n_spiked = state[5], state[6]
    syn, imem = state[1], state[0]
    for k in range(n_steps):
        if n_out[0] + n > cap:
            return k
        t = t0 + k
        while ev_pos[0] < n_ev and ev_step[ev_pos[0]] <= t:
            deliver(n + ev_src[ev_pos[0]], t, net, state)
            ev_pos[0] += 1
        network_step(t, dt_s, i0_A, net, state)
        for s in range(n_spiked[0]):
            out_step[n_out[0]] = t
            out_id[n_out[0]] = spiked[s]
            n_out[0] += 1
        for r in range(rec_ids.shape[0]):
            rec_imem[k, r] = imem[rec_ids[r]]
            for d in range(4):
                rec_syn[k, d, r] = syn[d, rec_ids[r]]
    return n_steps
