"""The compiled network step, activity-driven. All arrays are prepared once by Simulator; nothing is
allocated per step.

Per step dt (docs/model.md): synaptic DPI currents decay exactly, delayed pulses charge them, the
membrane DPI current advances in the log domain (linearly implicit Euler on u = ln I_mem, which
stays stable when SHUNT makes the membrane stiff, and never steps past the equilibrium
drive/shunt that the exact flow approaches but cannot cross — a large synaptic jump would
otherwise carry I_mem from rest over threshold in one step), threshold
crossing emits a spike, resets I_mem to I_0 and holds it for the refractory period.

Only *awake* neurons are stepped. A neuron falls asleep after a step that leaves it not
refractory, with no pulse still due, and with dc + AMPA + NMDA ≤ leak: its membrane can only
relax to I_0 and stay there (excitation only decays, inhibition only lowers the drive), and each
of its currents only decays on its own. When a pulse wakes it (`deliver`) or the state is read
(`catch_up`), the steps it slept are made up: its membrane set to I_0 at once if a bound says it
is surely there by then (`surely_at_rest`), else its relaxation replayed step by step, the same
float operations in the same order (the neurons woken together side by side), until it is; then
its currents' decays in closed form, I · c^n, exact but for the float32 rounding of the n
multiplies stepping would do (≈ 1e-5 relative). Spikes are those of stepping every neuron
(tests/test_engine_reference.py, tests/test_digests.py), states those to float32 rounding.
A network with no neuron awake and no spike to deliver is `at_rest`: nothing changes until the
next input.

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
BLOCK = 64
"""Neurons per block: blocks without an awake neuron are passed over at once."""
QUIET_STEPS = 32
"""A neuron may sleep only this many steps after its last pulse (busy ones would wake at once)."""
REST_BLOCK = 64
"""Steps per block of the bound on a sleeping membrane's way back to I_0 (`surely_at_rest`)."""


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
    step's spikes; which neurons are awake (a flag per neuron, those woken since the last step,
    a count per block of BLOCK ids and in all), the last step a sleeping neuron's currents were
    brought to, the last step a pulse is due for each neuron, and the lanes of a catch-up."""

    imem: np.ndarray
    syn: np.ndarray
    ahp: np.ndarray
    refr_left: np.ndarray
    pending: np.ndarray
    spiked: np.ndarray
    n_spiked: np.ndarray
    is_awake: np.ndarray  # bool per neuron
    woken: np.ndarray  # neurons woken since the last step, woken[:n_woken[0]]
    n_woken: np.ndarray  # (1,)
    block_awake: np.ndarray  # awake neurons per block of BLOCK consecutive ids
    n_awake: np.ndarray  # (1,)
    asleep_at: np.ndarray  # a sleeping neuron's state is that after this step
    due: np.ndarray  # last step with a pulse pending for the neuron
    lane_id: np.ndarray  # neurons whose sleep is being replayed, lane_id[:m]
    lane_steps: np.ndarray  # steps each lane has still to replay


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
def input_current(dc, ampa, i_nmda, gaba, ahp):
    """(excitatory drive dc + AMPA + NMDA, net input ≥ 0) of a membrane (A)."""
    i_exc = dc + ampa + i_nmda
    i_in = i_exc - gaba - ahp
    if i_in < 0.0:
        i_in = 0.0
    return i_exc, i_in


@jit_inline
def membrane(x, i_in, shunt_A, leak, gain, tau_mem, dt_s, i0_A):
    """I_mem after one step off rest (before the threshold test), never below I_0."""
    shunt = 1.0 + shunt_A / leak
    drive = gain / leak * (i_in - leak)
    g_x = tau_mem * (x + gain)
    f = (drive - shunt * x) / g_x  # du/dt
    df = -x * (shunt * gain + drive) / (g_x * (x + gain))  # ∂f/∂u ≤ 0
    du = f * dt_s / (1.0 - df * dt_s)  # linearly implicit Euler: stable under strong shunting
    if du > MAX_LOG_STEP:
        du = MAX_LOG_STEP
    x_eq = drive / shunt  # where du/dt = 0: the flow never crosses it, so neither may a step
    x = min(x * np.exp(du), x_eq) if f > 0.0 else max(x * np.exp(du), x_eq)
    if x < i0_A:
        x = i0_A
    return x


@jit_inline
def excitation_bound(dc, ampa, nmda):
    """An upper bound of dc + AMPA + NMDA as any step computes it (A); without pulses it only falls."""
    return (float(dc) + float(ampa) + float(nmda)) * (1.0 + 1e-6)


@jit_inline
def relax_rate(i_exc_A, shunt_A, leak, gain, tau_mem, dt_s, i0_A):
    """A lower bound of how far ln I_mem falls in each step (0: none) while the membrane is above
    I_0, its input below `i_exc_A` and its SHUNT current below `shunt_A`.

    r = (A + I_0)/(τ (I_0 + gain)) · dt / (1 + (shunt_A + i_exc_A)·dt / (4 leak τ)), A = gain (leak −
    i_exc_A)/leak: `membrane`'s f and ∂f/∂u bounded term by term; a step's float rounding moves
    ln I_mem by far less than the margin taken off r. It grows as the input falls."""
    if not i_exc_A < leak:
        return 0.0
    a = gain * (leak - i_exc_A) / leak
    rate = (a + i0_A) / (tau_mem * (i0_A + gain)) * dt_s / (1.0 + (shunt_A + i_exc_A) * dt_s / (4.0 * leak * tau_mem))
    return max(rate * (1.0 - 1e-6) - 1e-7, 0.0)


@jit_inline
def surely_at_rest(i, n_steps, dt_s, i0_A, net, state):
    """Whether sleeping neuron i is surely at I_0 after `n_steps` steps without pulses, stepped from
    its state now. At I_0 it stays there (the sleep's condition). Above it (it fell asleep with
    dc + AMPA + NMDA < leak) its fall of ln I_mem is summed by blocks of REST_BLOCK steps, each at
    the rate its AMPA and NMDA allow at the block's start (they decay at most by their factor c,
    float32 rounding included, each step; SHUNT, GABA and adaptation only slow the fall less, or
    not at all, as they decay)."""
    need = np.log(float(state.imem[i]) / i0_A)
    if need <= 0.0:
        return True
    leak, gain, tau, dc = float(net.leak[i]), float(net.gain[i]), float(net.tau_mem[i]), float(net.dc[i])
    shunt, ampa, nmda = float(state.syn[SHUNT, i]), float(state.syn[AMPA, i]), float(state.syn[NMDA, i])
    fall_ampa = min(float(net.syn_decay[AMPA, i]) * (1.0 + 1e-7), 1.0) ** REST_BLOCK
    fall_nmda = min(float(net.syn_decay[NMDA, i]) * (1.0 + 1e-7), 1.0) ** REST_BLOCK
    fastest = relax_rate(excitation_bound(dc, 0.0, 0.0), shunt, leak, gain, tau, dt_s, i0_A)
    done, k, n = 0.0, 0, n_steps - 2  # two steps' margin
    while k < n:
        if done + fastest * (n - k) < need:
            return False  # not even at the rate of no input left
        rate = relax_rate(excitation_bound(dc, ampa, nmda), shunt, leak, gain, tau, dt_s, i0_A)
        steps = min(REST_BLOCK, n - k)
        done += rate * steps
        if done >= need:
            return True
        k += steps
        ampa, nmda = ampa * fall_ampa, nmda * fall_nmda
    return False


@jit_inline
def settled_decays(i, n_steps, net, state):
    """Neuron i's currents after `n_steps` steps in which its membrane stays at I_0, in closed form:
    I · c^n for a step's decay factor c, zero under SYN_FLOOR_A — what n steps give, but for the
    float32 rounding of their n multiplies (at most n · 6e-8 relative)."""
    syn, ahp = state.syn, state.ahp
    for d in range(4):
        if syn[d, i] != 0.0:
            v = float(syn[d, i]) * float(net.syn_decay[d, i]) ** n_steps
            syn[d, i] = v if v > SYN_FLOOR_A else 0.0
    ahp[i] = float(ahp[i]) * float(net.ahp_decay[i]) ** n_steps


@jit_inline
def relax_step(i, dt_s, i0_A, net, state):
    """One step of sleeping neuron i (no pulse arrives, it cannot fire), as `network_step` does it."""
    syn, ahp, imem = state.syn, state.ahp, state.imem
    for d in range(4):
        if syn[d, i] != 0.0:
            syn[d, i] = decayed(syn[d, i], net.syn_decay[d, i], np.float32(0.0))
    ahp[i] *= net.ahp_decay[i]
    x = imem[i]
    i_nmda = syn[NMDA, i] if x > net.nmda_thr[i] else 0.0
    i_in = input_current(net.dc[i], syn[AMPA, i], i_nmda, syn[GABA, i], ahp[i])[1]
    if not (x <= i0_A and i_in <= net.leak[i]):
        imem[i] = membrane(x, i_in, syn[SHUNT, i], net.leak[i], net.gain[i], net.tau_mem[i], dt_s, i0_A)


@jit_inline
def begin_catch_up(i, t, dt_s, i0_A, net, state, m):
    """Start bringing sleeping neuron i to the end of step t: at once if its membrane is surely at
    I_0 by then (only its currents decay), else as replay lane m. Returns the lanes in use."""
    n_steps = t - state.asleep_at[i]
    state.asleep_at[i] = t
    if n_steps <= 0:
        return m
    if surely_at_rest(i, n_steps, dt_s, i0_A, net, state):
        state.imem[i] = i0_A
        settled_decays(i, n_steps, net, state)
        return m
    state.lane_id[m], state.lane_steps[m] = i, n_steps
    return m + 1


@jit_inline
def replay_lanes(m, dt_s, i0_A, net, state):
    """Replay the steps of the `m` lanes' neurons, one step of each lane in turn: their chains are
    independent, so the processor overlaps them (each neuron's own steps stay in order). A lane
    whose membrane is back at I_0 finishes with its currents' decays alone: a sleeping neuron's
    excitation stays at or below the leak, so every further step would leave I_mem at I_0."""
    lane_id, lane_steps = state.lane_id, state.lane_steps
    while m > 0:
        k = 0
        for r in range(m):
            i = lane_id[r]
            relax_step(i, dt_s, i0_A, net, state)
            left = lane_steps[r] - 1
            if left > 0 and state.imem[i] <= i0_A:  # at rest: it stays there (the sleep's condition)
                settled_decays(i, left, net, state)
            elif left > 0:
                lane_id[k], lane_steps[k] = i, left
                k += 1
        m = k


@jit
def catch_up(i, t, dt_s, i0_A, net, state):
    """Bring sleeping neuron i to the end of step t as `network_step` would (no pulse arrives, it
    cannot fire): its membrane set to I_0 or replayed until it is there, then its currents' decays
    in closed form."""
    replay_lanes(begin_catch_up(i, t, dt_s, i0_A, net, state, 0), dt_s, i0_A, net, state)


@jit_inline
def deliver(pre, t, net, state):
    """Queue the pulses of presynaptic id `pre` firing at step t (after each entry's delay); a
    sleeping target is marked awake and listed in `woken`, to be caught up before the step."""
    pending, due, is_awake, woken, n_woken = state.pending, state.due, state.is_awake, state.woken, state.n_woken
    syn_post, syn_dend, syn_jump, syn_delay, syn_pulse = (net.syn_post, net.syn_dend, net.syn_jump, net.syn_delay,
                                                          net.syn_pulse)
    mask = pending.shape[0] - 1
    for e in range(net.syn_ptr[pre], net.syn_ptr[pre + 1]):
        # indices unsigned: Numba adds a negative-index wrap to every signed one (≈ 15 % of a step)
        post, start, d, jump = np.uint64(syn_post[e]), t + syn_delay[e], np.uint64(syn_dend[e]), syn_jump[e]
        for k in range(syn_pulse[e]):  # the pulse charges the DPI over its steps
            pending[np.uint64((start + k) & mask), d, post] += jump
        due[post] = max(due[post], start + syn_pulse[e] - 1)
        if not is_awake[post]:
            is_awake[post] = True
            woken[n_woken[0]] = post
            n_woken[0] += 1


@jit
def at_rest(state):
    """True when no neuron is awake and no spike waits for delivery: until the next input the
    network's steps change nothing that is ever read (sleeping neurons are caught up when read)."""
    return state.n_awake[0] == 0 and state.n_spiked[0] == 0 and state.n_woken[0] == 0


@jit
def catch_up_all(t, dt_s, i0_A, net, state):
    """Bring every sleeping neuron to the end of step t, so the state arrays hold that step's values."""
    m = 0
    for i in range(state.imem.shape[0]):
        if not state.is_awake[i]:
            m = begin_catch_up(i, t, dt_s, i0_A, net, state, m)
    replay_lanes(m, dt_s, i0_A, net, state)


@jit_inline
def deliver_spikes(t, dt_s, i0_A, net, state):
    """Deliver the last step's spikes (`spiked`, then emptied) from step t on; the neurons their
    pulses wake, and any input events woke, are caught up to the end of step t − 1 and counted awake."""
    spiked, n_spiked, block_awake, n_awake = state.spiked, state.n_spiked, state.block_awake, state.n_awake
    for s in range(n_spiked[0]):
        deliver(spiked[s], t, net, state)
    n_spiked[0] = 0
    m = 0
    for w in range(state.n_woken[0]):  # woken by this step's pulses: as they were before it
        i = state.woken[w]
        m = begin_catch_up(i, t - 1, dt_s, i0_A, net, state, m)
        block_awake[i // BLOCK] += 1
        n_awake[0] += 1
    replay_lanes(m, dt_s, i0_A, net, state)
    state.n_woken[0] = 0


@jit_inline
def network_step(t, dt_s, i0_A, net, state):
    """Advance every awake neuron by one step t (a sleeping one would not change); afterwards
    `spiked` holds this step's spikes, by id. An awake neuron falls asleep after a step that
    leaves it not refractory, with no pulse due for QUIET_STEPS, and either at I_0 with its drive
    at most the leak or above I_0 with dc + AMPA + NMDA below it."""
    leak, gain, thr, dc, tau_mem, refr_steps = net.leak, net.gain, net.thr, net.dc, net.tau_mem, net.refr_steps
    nmda_thr, syn_decay, ahp_decay, ahp_jump = net.nmda_thr, net.syn_decay, net.ahp_decay, net.ahp_jump
    imem, syn, ahp, refr_left, pending, spiked, n_spiked = state.imem, state.syn, state.ahp, state.refr_left, \
        state.pending, state.spiked, state.n_spiked
    is_awake, block_awake, n_awake, asleep_at, due = (state.is_awake, state.block_awake, state.n_awake,
                                                      state.asleep_at, state.due)
    deliver_spikes(t, dt_s, i0_A, net, state)
    slot = t & (pending.shape[0] - 1)
    n = imem.shape[0]
    for b in range(block_awake.shape[0]):
        if block_awake[b] == 0:
            continue
        for i in range(np.uint64(b * BLOCK), np.uint64(min(n, (b + 1) * BLOCK))):  # unsigned: see `deliver`
            if not is_awake[i]:
                continue
            sleeps = False
            for d in range(4):
                p = pending[slot, d, i]
                if syn[d, i] == 0.0 and p == 0.0:
                    continue  # a silent dendrite stays silent (most of them, most of the time)
                syn[d, i] = decayed(syn[d, i], syn_decay[d, i], p)
                pending[slot, d, i] = 0.0
            ahp[i] *= ahp_decay[i]
            if refr_left[i] > 0:
                refr_left[i] -= 1
                imem[i] = i0_A
                continue
            x = imem[i]
            i_nmda = syn[NMDA, i] if x > nmda_thr[i] else 0.0
            i_exc, i_in = input_current(dc[i], syn[AMPA, i], i_nmda, syn[GABA, i], ahp[i])
            if x <= i0_A and i_in <= leak[i]:
                imem[i] = i0_A  # at rest with no net drive: the step below would only clamp it back to I_0
                # excitation only decays: it stays so
                if i_exc <= leak[i] and due[i] + QUIET_STEPS <= t and imem[i] == x:
                    sleeps = True
            else:
                x = membrane(x, i_in, syn[SHUNT, i], leak[i], gain[i], tau_mem[i], dt_s, i0_A)
                if x >= thr[i]:
                    spiked[n_spiked[0]] = i
                    n_spiked[0] += 1
                    ahp[i] += ahp_jump[i]
                    refr_left[i] = refr_steps[i]
                    x = i0_A
                elif due[i] + QUIET_STEPS <= t and excitation_bound(dc[i], syn[AMPA, i], syn[NMDA, i]) < leak[i]:
                    sleeps = True  # it relaxes to I_0 on its own (catch_up replays or skips that)
                imem[i] = x
            if sleeps:
                is_awake[i] = False
                block_awake[b] -= 1
                n_awake[0] -= 1
                asleep_at[i] = t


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
                catch_up(i, t, dt_s, i0_A, net, state)
            probe.imem[k, r] = imem[i]
            for d in range(4):
                probe.syn[k, d, r] = syn[d, i]
        k += 1
    catch_up_all(t0 + k - 1, dt_s, i0_A, net, state)
    return k
