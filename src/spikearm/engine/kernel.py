"""The compiled network step, activity-driven. All arrays are prepared once by Simulator; nothing is
allocated per step.

Per step dt (docs/model.md): synaptic DPI currents decay exactly, delayed pulses charge them, the
membrane DPI current advances in the log domain (linearly implicit Euler on u = ln I_mem, which
stays stable when SHUNT makes the membrane stiff, and never steps past the equilibrium
drive/shunt that the exact flow approaches but cannot cross — a large synaptic jump would
otherwise carry I_mem from rest over threshold in one step), threshold
crossing emits a spike, resets I_mem to I_0 and holds it for the refractory period.

Only *awake* neurons are stepped. A neuron falls asleep after a step that leaves it at I_0, not
refractory, with no pulse still due, and with dc + AMPA + NMDA ≤ leak: from then on every step
would take the rest branch (excitation only decays, inhibition only lowers the drive), so its
membrane stays at I_0 and each of its currents only decays on its own. Those decays are replayed,
the same float operations in the same order, when a pulse wakes it (`deliver`) or the state is
read (`catch_up`); the result is bit for bit that of stepping it. A network with no neuron awake
and no spike to deliver is `at_rest`: nothing changes until the next input.

`Net` holds a chip instance's arrays as the kernel uses them (per synapse the current its pulse
adds in each of its `syn_pulse` steps, from `syn_delay` steps on); `State` what changes in time.
`state.spiked[:state.n_spiked[0]]` holds the neurons that fired in the last step, by id.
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
    ring of pending synaptic pulses (slot, dendrite, neuron; a power of two of slots) and the last
    step's spikes; which neurons are awake (a list and a flag per neuron), the last step a
    sleeping neuron's currents were brought to, and the last step a pulse is due for each neuron."""

    imem: np.ndarray
    syn: np.ndarray
    ahp: np.ndarray
    refr_left: np.ndarray
    pending: np.ndarray
    spiked: np.ndarray
    n_spiked: np.ndarray
    awake: np.ndarray  # ids of the awake neurons, awake[:n_awake[0]]
    n_awake: np.ndarray  # (1,)
    is_awake: np.ndarray  # bool per neuron
    asleep_at: np.ndarray  # a sleeping neuron's state is that after this step
    due: np.ndarray  # last step with a pulse pending for the neuron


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
def decayed(v, decay, p):
    """A synaptic current after one step's decay and pulse `p`, floored to zero."""
    v = v * decay + p
    return v if v > SYN_FLOOR_A else np.float32(0.0)  # no denormals (slow) from endless decay


@jit_inline
def catch_up(i, t, net, state):
    """Bring sleeping neuron i's currents to the end of step t (its membrane stays at I_0)."""
    syn, ahp = state.syn, state.ahp
    zero = np.float32(0.0)
    for _ in range(t - state.asleep_at[i]):
        changed = False
        for d in range(4):
            v = syn[d, i]
            if v != zero:  # a silent dendrite stays silent
                syn[d, i] = decayed(v, net.syn_decay[d, i], zero)
                changed = changed or syn[d, i] != v
        a = ahp[i]
        ahp[i] = a * net.ahp_decay[i]
        if not changed and ahp[i] == a:
            break  # a fixed point: every further step leaves it as it is
    state.asleep_at[i] = t


@jit_inline
def wake(i, t, net, state):
    """Neuron i is stepped again from step t on (a pulse is coming)."""
    if not state.is_awake[i]:
        catch_up(i, t - 1, net, state)
        state.is_awake[i] = True
        state.awake[state.n_awake[0]] = i
        state.n_awake[0] += 1


@jit_inline
def deliver(pre, t, net, state):
    """Queue the pulses of presynaptic id `pre` firing at step t (after each entry's delay)."""
    pending = state.pending
    mask = pending.shape[0] - 1
    for e in range(net.syn_ptr[pre], net.syn_ptr[pre + 1]):
        post, start = net.syn_post[e], t + net.syn_delay[e]
        for k in range(net.syn_pulse[e]):  # the pulse charges the DPI over its steps
            pending[(start + k) & mask, net.syn_dend[e], post] += net.syn_jump[e]
        state.due[post] = max(state.due[post], start + net.syn_pulse[e] - 1)
        wake(post, t, net, state)


@jit
def at_rest(state):
    """True when no neuron is awake and no spike waits for delivery: until the next input the
    network's steps change nothing that is ever read (sleeping neurons are caught up when read)."""
    return state.n_awake[0] == 0 and state.n_spiked[0] == 0


@jit
def catch_up_all(t, net, state):
    """Bring every sleeping neuron to the end of step t, so the state arrays hold that step's values."""
    for i in range(state.imem.shape[0]):
        if not state.is_awake[i]:
            catch_up(i, t, net, state)


@jit_inline
def step_neuron(i, t, slot, dt_s, i0_A, net, state):
    """Advance neuron i by step t; returns (spiked, may sleep)."""
    imem, syn, ahp, refr_left, pending = state.imem, state.syn, state.ahp, state.refr_left, state.pending
    leak, gain = net.leak, net.gain
    for d in range(4):
        p = pending[slot, d, i]
        if syn[d, i] == 0.0 and p == 0.0:
            continue  # a silent dendrite stays silent (most of them, most of the time)
        syn[d, i] = decayed(syn[d, i], net.syn_decay[d, i], p)
        pending[slot, d, i] = 0.0
    ahp[i] *= net.ahp_decay[i]
    if refr_left[i] > 0:
        refr_left[i] -= 1
        imem[i] = i0_A
        return False, False
    x = imem[i]
    i_nmda = syn[NMDA, i] if x > net.nmda_thr[i] else 0.0
    i_exc = net.dc[i] + syn[AMPA, i] + i_nmda
    i_in = i_exc - syn[GABA, i] - ahp[i]
    if i_in < 0.0:
        i_in = 0.0
    if x <= i0_A and i_in <= leak[i]:
        imem[i] = i0_A  # at rest with no net drive: the step below would only clamp it back to I_0
        # excitation only decays from here, so this holds at every later step without a pulse
        return False, i_exc <= leak[i] and state.due[i] <= t and imem[i] == x
    shunt = 1.0 + syn[SHUNT, i] / leak[i]
    drive = gain[i] / leak[i] * (i_in - leak[i])
    g_x = net.tau_mem[i] * (x + gain[i])
    f = (drive - shunt * x) / g_x  # du/dt
    df = -x * (shunt * gain[i] + drive) / (g_x * (x + gain[i]))  # ∂f/∂u ≤ 0
    du = f * dt_s / (1.0 - df * dt_s)  # linearly implicit Euler: stable under strong shunting
    if du > MAX_LOG_STEP:
        du = MAX_LOG_STEP
    x_eq = drive / shunt  # where du/dt = 0: the flow never crosses it, so neither may a step
    x = min(x * np.exp(du), x_eq) if f > 0.0 else max(x * np.exp(du), x_eq)
    if x < i0_A:
        x = i0_A
    if x >= net.thr[i]:
        ahp[i] += net.ahp_jump[i]
        refr_left[i] = net.refr_steps[i]
        imem[i] = i0_A
        return True, False
    imem[i] = x
    return False, False


@jit
def network_step(t, dt_s, i0_A, net, state):
    """Advance every awake neuron by one step t (the others would not change); afterwards
    `spiked` holds this step's spikes, by id."""
    awake, n_awake, is_awake, spiked, n_spiked = state.awake, state.n_awake, state.is_awake, state.spiked, state.n_spiked
    for s in range(n_spiked[0]):
        deliver(spiked[s], t, net, state)
    n_spiked[0] = 0
    slot = t & (state.pending.shape[0] - 1)
    n = n_awake[0]
    for k in range(1, n):
        if awake[k] < awake[k - 1]:  # neurons woken out of order: step them by id
            awake[:n].sort()
            break
    kept = 0
    for k in range(n):
        i = awake[k]
        fired, sleeps = step_neuron(i, t, slot, dt_s, i0_A, net, state)
        if fired:
            spiked[n_spiked[0]] = i
            n_spiked[0] += 1
        if sleeps:
            is_awake[i] = False
            state.asleep_at[i] = t
        else:
            awake[kept] = i
            kept += 1
    n_awake[0] = kept


@jit
def run_steps(t0, n_steps, dt_s, i0_A, net, state, events, out, probe):
    """Advance `n_steps` from absolute step `t0` with input `events`, spikes into `out`, traces
    into `probe`; return the steps done. While the network is at rest, steps up to the next input
    are skipped. On return every neuron's state is that after the last step done.

    Stops early (returning fewer steps) when the spike buffer could overflow in the next step.
    """
    n = state.imem.shape[0]
    cap = out.step.shape[0]
    n_ev = events.step.shape[0]
    spiked, n_spiked = state.spiked, state.n_spiked
    syn, imem = state.syn, state.imem
    k = 0
    while k < n_steps:
        if out.n[0] + n > cap:
            break
        t = t0 + k
        if probe.ids.shape[0] == 0 and at_rest(state):
            next_input = events.step[events.next[0]] if events.next[0] < n_ev else t0 + n_steps
            if next_input > t:
                k = min(next_input - t0, n_steps)  # those steps change nothing
                continue
        while events.next[0] < n_ev and events.step[events.next[0]] <= t:
            deliver(n + events.channel[events.next[0]], t, net, state)
            events.next[0] += 1
        network_step(t, dt_s, i0_A, net, state)
        for s in range(n_spiked[0]):
            out.step[out.n[0]] = t
            out.id[out.n[0]] = spiked[s]
            out.n[0] += 1
        for r in range(probe.ids.shape[0]):
            i = probe.ids[r]
            if not state.is_awake[i]:
                catch_up(i, t, net, state)
            probe.imem[k, r] = imem[i]
            for d in range(4):
                probe.syn[k, d, r] = syn[d, i]
        k += 1
    catch_up_all(t0 + k - 1, net, state)
    return k
