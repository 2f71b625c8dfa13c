"""The compiled network step. All arrays are prepared once by Simulator; nothing is allocated per step.

Per step dt (docs/model.md): synaptic DPI currents decay exactly, delayed pulses charge them, the
membrane DPI current advances in the log domain (linearly implicit Euler on u = ln I_mem, which
stays stable when SHUNT makes the membrane stiff, and never steps past the equilibrium
drive/shunt that the exact flow approaches but cannot cross — a large synaptic jump would
otherwise carry I_mem from rest over threshold in one step), threshold
crossing emits a spike, resets I_mem to I_0 and holds it for the refractory period.

`Net` holds a chip instance's arrays as the kernel uses them (per synapse the current its pulse
adds in each of its `syn_pulse` steps, from `syn_delay` steps on); `State` what changes in time.
`state.spiked[:state.n_spiked[0]]` holds the neurons that fired in the last step.
"""

from typing import NamedTuple

import numpy as np

from .._jit import jit, jit_inline

AMPA, NMDA, GABA, SHUNT = 0, 1, 2, 3
MAX_LOG_STEP = 30.0
SYN_FLOOR_A = 1e-21
"""Synaptic currents below this (far under I_0) are zero."""


class Net(NamedTuple):
    """A chip instance's arrays for the kernel: per neuron (A, s, steps), per dendrite and neuron,
    and the synapse table in CSR order by presynaptic id (inputs after the neurons)."""

    leak: np.ndarray
    gain: np.ndarray
    thr: np.ndarray
    dc: np.ndarray
    tau_mem: np.ndarray
    refr_steps: np.ndarray
    nmda_thr: np.ndarray
    syn_decay: np.ndarray  # (4, n) per-step decay factor of each dendrite's DPI
    ahp_decay: np.ndarray
    ahp_jump: np.ndarray
    syn_ptr: np.ndarray
    syn_post: np.ndarray
    syn_dend: np.ndarray
    syn_jump: np.ndarray  # current added in each pulse step (A)
    syn_delay: np.ndarray  # steps
    syn_pulse: np.ndarray  # steps


class State(NamedTuple):
    """What the kernel advances: membrane and synaptic currents (A), refractory steps left, the
    ring of pending synaptic pulses (slot, dendrite, neuron) and the last step's spikes."""

    imem: np.ndarray
    syn: np.ndarray
    ahp: np.ndarray
    refr_left: np.ndarray
    pending: np.ndarray
    spiked: np.ndarray
    n_spiked: np.ndarray


class Events(NamedTuple):
    """Input events sorted by step: step, input channel, and the next one to deliver."""

    step: np.ndarray
    channel: np.ndarray
    next: np.ndarray  # (1,)


class Spikes(NamedTuple):
    """A spike buffer: step and neuron of each spike, and how many are held."""

    step: np.ndarray
    id: np.ndarray
    n: np.ndarray  # (1,)


class Probe(NamedTuple):
    """Neurons whose membrane (steps, neurons) and synaptic currents (steps, 4, neurons) are traced."""

    ids: np.ndarray
    imem: np.ndarray
    syn: np.ndarray


@jit_inline
def deliver(pre, t, net, state):
    """Queue the pulses of presynaptic id `pre` firing at step t (after each entry's delay)."""
    pending = state.pending
    ring = pending.shape[0]
    for e in range(net.syn_ptr[pre], net.syn_ptr[pre + 1]):
        for k in range(net.syn_pulse[e]):  # the pulse charges the DPI over its steps
            pending[(t + net.syn_delay[e] + k) % ring, net.syn_dend[e], net.syn_post[e]] += net.syn_jump[e]


@jit
def network_step(t, dt_s, i0_A, net, state):
    """Advance every neuron by one step t; afterwards `spiked` holds this step's spikes."""
    leak, gain, thr, dc, tau_mem, refr_steps = net.leak, net.gain, net.thr, net.dc, net.tau_mem, net.refr_steps
    nmda_thr, syn_decay, ahp_decay, ahp_jump = net.nmda_thr, net.syn_decay, net.ahp_decay, net.ahp_jump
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


@jit
def run_steps(t0, n_steps, dt_s, i0_A, net, state, events, out, probe):
    """Advance `n_steps` from absolute step `t0` with input `events`, spikes into `out`, traces
    into `probe`; return the steps done.

    Stops early (returning fewer steps) when the spike buffer could overflow in the next step.
    """
    n = state.imem.shape[0]
    cap = out.step.shape[0]
    n_ev = events.step.shape[0]
    spiked, n_spiked = state.spiked, state.n_spiked
    syn, imem = state.syn, state.imem
    for k in range(n_steps):
        if out.n[0] + n > cap:
            return k
        t = t0 + k
        while events.next[0] < n_ev and events.step[events.next[0]] <= t:
            deliver(n + events.channel[events.next[0]], t, net, state)
            events.next[0] += 1
        network_step(t, dt_s, i0_A, net, state)
        for s in range(n_spiked[0]):
            out.step[out.n[0]] = t
            out.id[out.n[0]] = spiked[s]
            out.n[0] += 1
        for r in range(probe.ids.shape[0]):
            probe.imem[k, r] = imem[probe.ids[r]]
            for d in range(4):
                probe.syn[k, d, r] = syn[d, probe.ids[r]]
    return n_steps
