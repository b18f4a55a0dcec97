"""The link's state machine: plain scalar functions on flat state.

Timing (the definition used)
    A broadcast offered at step k (time t, leader position p_l given with the offer and frozen
    from then on) starts transmitting at ``t_tx = t`` if the modem is free, else when the
    current transmission ends (queue of one, below). A whole frame is on air whatever the
    payload: ``air = frame_bytes * 8 / bit_rate + preamble``. The signal leaves the leader
    from ``t_tx`` (first bit) to ``t_end = t_tx + air`` (last bit); a receiver can decode only
    once the last bit has arrived, then needs ``processing_delay``. This is how the Micro-Modem
    reports a packet: ``$CATXP`` at start and ``$CATXF`` at end of transmission, the received
    ``$CARXD`` after the whole packet (GobySoft/goby3 ``mm_driver.cpp``), and WHOI quote a
    packet duration (rate 6: packet 2.95 s, whole signal 3.25 s). So, for follower f::

        t_arr = t_end + |p_l - p_f(t_arr)| / sound_speed + processing_delay

    In discrete time (steps k' with times t_k') the packet is resolved at the first step
    k' whose time satisfies ``t_k' >= t_end + |p_l - p_f(t_k')| / c + processing_delay``
    (with the follower position *at that step*, given to :meth:`.AcousticLink.step`; a 1e-9 s
    tolerance absorbs float rounding of ``k * dt``). At that step it is delivered, or lost:
    beyond ``max_range`` (range at that step) or by the loss draw. Ranges are Euclidean in
    the plane (or in 3-D if positions have three components).

    The leader position is the one given with the offer: a queued broadcast keeps its offer
    position (the leader moves at most ~2 m/s x one air time, a few ms of delay).

Half-duplex
    One transmission at a time. A broadcast offered while the modem is busy waits in a queue
    of one and starts exactly when the modem frees (continuous time, not the next step); a
    newer offer replaces a queued one (newest velocity wins; the old one counts as
    superseded).

Loss and the draw order
    ``none``: no draws. ``bernoulli``: each follower loses each packet independently with
    probability p. ``gilbert_elliott``: a two-state (good/bad) Markov chain per follower, all
    starting good; before each packet the state moves (good -> bad with p_good_to_bad, bad ->
    good with p_bad_to_good), then the packet is lost with loss_good or loss_bad. Every draw is
    a ``Generator.random()`` double from the one generator of the run, taken when a packet
    *starts transmitting* (so in the order packets are sent), followers in name order:
    bernoulli draws ``rng.random(n_followers)`` (lost where ``< p``); Gilbert-Elliott draws
    ``rng.random((n_followers, 2))``, column 0 the transition (moves where ``< p`` of the
    current state), column 1 the loss (where ``< loss`` of the new state). Draws are made for
    every follower, in range or not, so the stream depends only on the number of packets sent.

Implementation
    The timing, the queue of one and the losses are plain scalar functions on flat state
    (:func:`link_offer`, :func:`link_advance`, :func:`link_resolve`, :func:`link_start`):
    :class:`.AcousticLink` (the engine's and the ``acoustic_channel`` node's) calls them on
    Python lists, and the batched engine (``auv_sim.batch``) compiles the same functions
    with numba on numpy arrays, so there is one copy of the link's logic. Ranges are
    ``sqrt(dx^2 + dy^2)`` (:func:`link_range`), the same bits in both.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from auv_sim.sea.channel.config import ChannelConfig

#: Tolerance of time comparisons (s): ``k * dt`` and sums of air times are not exact floats.
TIME_EPS = 1e-9

# AcousticLink keeps its state in Python lists and calls these; auv_sim.batch compiles the
# very same functions with numba on numpy arrays. Only indexing by one int, no slices, no
# objects: the code reads the same in both.

#: Integer state: offered, superseded, frames sent, first frame with a follower still
#: waiting, sample step of the queued broadcast (-1: none), number of followers.
LI_OFFERED, LI_SUPERSEDED, LI_SENT, LI_OPEN, LI_QSTEP, LI_NF = range(6)
LI_SIZE = 6
#: Float state: modem busy until (s); the queued broadcast's sample time, raw velocity
#: (u, v, r) and leader position (x, y, z).
LF_BUSY, LF_QT, LF_QU, LF_QV, LF_QR, LF_QX, LF_QY, LF_QZ = range(8)
LF_SIZE = 8
#: A frame's row: sample time, leader position (x, y, z) at the offer, start and end of
#: transmission (s), raw velocity (u, v, r); its sample step is in the int list ``fs``.
FR_T, FR_X, FR_Y, FR_Z, FR_START, FR_END, FR_U, FR_V, FR_R = range(9)
FR_SIZE = 9
#: Constants: air time (s), sound speed (m/s), processing delay (s), max range (m), loss
#: model (:data:`LOSS_CODES`), p, p_good_to_bad, p_bad_to_good, loss_good, loss_bad.
LC_AIR, LC_C, LC_PROC, LC_RANGE, LC_LOSS, LC_P, LC_PGB, LC_PBG, LC_LG, LC_LB = range(10)
#: How many constants a link has (the length of :func:`link_constants`).
LC_SIZE = 10
#: The loss models' codes in the constant ``LC_LOSS``.
LOSS_CODES = {'none': 0, 'bernoulli': 1, 'gilbert_elliott': 2}
#: ``pend[j * nf + i]``: follower i and frame j: resolved, on its way, on its way and lost
#: by the draw.
P_DONE, P_WAY, P_WAY_LOST = 0, 1, 2
#: What :func:`link_resolve` reports: ``ev[3n:3n+3]`` = (frame, follower, what),
#: ``evf[2n:2n+2]`` = (arrival time s, range m).
E_DELIVERED, E_LOST, E_LOST_RANGE = 0, 1, 2
#: Counters per follower i: ``cnt[3 i + ...]``.
C_DELIVERED, C_LOST, C_LOST_RANGE = 0, 1, 2


def link_constants(config: 'ChannelConfig') -> list:
    """The :data:`LC_SIZE` constants of a configuration."""
    loss = config.loss
    return [float(config.air_time), float(config.sound_speed),
            float(config.processing_delay), float(config.max_range),
            float(LOSS_CODES[loss.model]), float(loss.p), float(loss.p_good_to_bad),
            float(loss.p_bad_to_good), float(loss.loss_good), float(loss.loss_bad)]


def draws_per_frame(loss_code: int, n_followers: int) -> int:
    """Uniform doubles drawn when a frame starts: none, one or two per follower."""
    return 0 if loss_code == 0 else n_followers if loss_code == 1 else 2 * n_followers


def link_range(dx: float, dy: float, dz: float) -> float:
    """Distance (m) of a leader-follower difference; the same bits in Python and compiled
    (libm's hypot and CPython's differ in the last bit now and then)."""
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def link_start(si, sf, fs, fr, pend, ge, u, c, step, sample_time, vu, vv, vr, x, y, z,
               start):
    """Frame ``si[LI_SENT]`` starts at ``start`` (s): the modem is busy for its air time, and
    each follower's loss is decided from the frame's uniforms ``u[j w : (j + 1) w]``
    (:func:`draws_per_frame`; Bernoulli: ``u < p``; Gilbert-Elliott: the state moves where
    ``u[2 i] <`` its transition probability, then the loss where ``u[2 i + 1] <`` the new
    state's)."""
    j = si[LI_SENT]
    nf = si[LI_NF]
    end = start + c[LC_AIR]
    sf[LF_BUSY] = end
    fs[j] = step
    b = j * FR_SIZE
    fr[b + FR_T] = sample_time
    fr[b + FR_X] = x
    fr[b + FR_Y] = y
    fr[b + FR_Z] = z
    fr[b + FR_START] = start
    fr[b + FR_END] = end
    fr[b + FR_U] = vu
    fr[b + FR_V] = vv
    fr[b + FR_R] = vr
    model = c[LC_LOSS]
    for i in range(nf):
        lost = False
        if model == 1.0:
            lost = u[j * nf + i] < c[LC_P]
        elif model == 2.0:
            m = 2 * (j * nf + i)
            bad = ge[i] == 1
            if u[m] < (c[LC_PBG] if bad else c[LC_PGB]):
                bad = not bad
            ge[i] = 1 if bad else 0
            lost = u[m + 1] < (c[LC_LB] if bad else c[LC_LG])
        pend[j * nf + i] = P_WAY_LOST if lost else P_WAY
    si[LI_SENT] = j + 1


def link_advance(si, sf, fs, fr, pend, ge, u, c, t):
    """At time t (s): the queued broadcast starts when the modem freed (at its busy-until
    time, not at t)."""
    if si[LI_QSTEP] >= 0 and sf[LF_BUSY] <= t + TIME_EPS:
        step = si[LI_QSTEP]
        si[LI_QSTEP] = -1
        link_start(si, sf, fs, fr, pend, ge, u, c, step, sf[LF_QT], sf[LF_QU], sf[LF_QV],
                   sf[LF_QR], sf[LF_QX], sf[LF_QY], sf[LF_QZ], sf[LF_BUSY])


def link_offer(si, sf, fs, fr, pend, ge, u, c, k, t, vu, vv, vr, x, y, z):
    """The trigger offers velocity (vu, vv, vr) at step k (time t, s), the leader at
    (x, y, z): 0 sent now, 1 queued, 2 replaced the queued one (superseded)."""
    si[LI_OFFERED] += 1
    link_advance(si, sf, fs, fr, pend, ge, u, c, t)
    if sf[LF_BUSY] <= t + TIME_EPS:
        link_start(si, sf, fs, fr, pend, ge, u, c, k, t, vu, vv, vr, x, y, z, t)
        return 0
    code = 1
    if si[LI_QSTEP] >= 0:
        si[LI_SUPERSEDED] += 1
        code = 2
    si[LI_QSTEP] = k
    sf[LF_QT] = t
    sf[LF_QU] = vu
    sf[LF_QV] = vv
    sf[LF_QR] = vr
    sf[LF_QX] = x
    sf[LF_QY] = y
    sf[LF_QZ] = z
    return code


def link_resolve(si, fr, pend, cnt, c, t, fx, fy, fz, ev, evf):
    """At time t (s), follower i at (fx[i], fy[i], fz[i]): every frame whose last bit plus
    processing has reached a follower (``t >= end + range / c + processing_delay``, to
    TIME_EPS) is resolved for it: lost beyond max_range, lost by its draw, or delivered.
    Writes the events in frame then follower order into ``ev``/``evf``; returns their
    number."""
    nf = si[LI_NF]
    n = 0
    for j in range(si[LI_OPEN], si[LI_SENT]):
        b = j * FR_SIZE
        waiting = False
        for i in range(nf):
            p = pend[j * nf + i]
            if p == P_DONE:
                continue
            rng_m = link_range(fr[b + FR_X] - fx[i], fr[b + FR_Y] - fy[i],
                               fr[b + FR_Z] - fz[i])
            arrival = fr[b + FR_END] + rng_m / c[LC_C] + c[LC_PROC]
            if t + TIME_EPS < arrival:
                waiting = True
                continue
            pend[j * nf + i] = P_DONE
            if rng_m > c[LC_RANGE]:
                cnt[3 * i + C_LOST] += 1
                cnt[3 * i + C_LOST_RANGE] += 1
                what = E_LOST_RANGE
            elif p == P_WAY_LOST:
                cnt[3 * i + C_LOST] += 1
                what = E_LOST
            else:
                cnt[3 * i + C_DELIVERED] += 1
                what = E_DELIVERED
            ev[3 * n] = j
            ev[3 * n + 1] = i
            ev[3 * n + 2] = what
            evf[2 * n] = arrival
            evf[2 * n + 1] = rng_m
            n += 1
        if not waiting and j == si[LI_OPEN]:
            si[LI_OPEN] = j + 1
    return n


def link_in_flight(si, pend, i):
    """Frames still on their way to follower i."""
    nf = si[LI_NF]
    n = 0
    for j in range(si[LI_OPEN], si[LI_SENT]):
        if pend[j * nf + i] != P_DONE:
            n += 1
    return n


def link_busy_time(fr, sent, t):
    """Time on air (s) of the first ``sent`` frames up to time t, summed in frame order."""
    busy = 0.0
    for j in range(sent):
        b = j * FR_SIZE
        busy += max(0.0, min(fr[b + FR_END], t) - fr[b + FR_START])
    return busy
