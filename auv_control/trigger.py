"""Trigger rules: when a held value is re-sampled.

Every rule works on the control-step grid k = 0..N (t_k = k dt) and holds a value vector
``held`` (one entry per channel). At each step, :meth:`Trigger.update` is given the current
continuous values; the rule decides per channel whether to re-sample, updates ``held`` and
records the event step. Common to all rules:

- k = 0 always fires on every channel (t_{i,0} = 0 in (97) and (124)).
- ``min_interval`` (s): a channel cannot fire again before ``ceil(min_interval/dt)`` steps
  have passed since its last event (the sampled Zeno guard, thesis note 8; 0 means one
  sample, the natural minimum of a sampled implementation).
- Thresholds fire at equality (``>=``), as (97) and (124) write them.

Rules:

- :class:`RelativeTrigger` (97): channel i fires when
  ``abs(value_i - held_i) >= C_i abs(held_i) + D_i``; channels are independent.
- :class:`JointTrigger` (124)-(126): the same test per channel with (A_i, B_i); when any
  channel fires, all are re-sampled (one message carries them all).
- :class:`DynamicTrigger` (Girard's dynamic rule on (97)) and :class:`JointDynamicTrigger`
  (on (124)-(126)): the static rule's slack accumulates in an internal variable eta per
  channel; see :class:`DynamicTrigger`.
- :class:`PeriodicTrigger`: all channels sample at t_j = j * period (the first step at or
  after it).
- :class:`ContinuousTrigger`: every step fires (no ETC).

The rules themselves are :func:`auv_control.kernels.relative_fires`,
:func:`~auv_control.kernels.joint_fires`, :func:`~auv_control.kernels.dynamic_fires`,
:func:`~auv_control.kernels.joint_dynamic_fires` (with
:func:`~auv_control.kernels.dynamic_eta`) and :func:`~auv_control.kernels.periodic_fires`
(one copy, which the batched engine compiles); these classes keep the held values and the
event lists.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from auv_control.kernels import (dynamic_constants, dynamic_eta, dynamic_fires,
                                 joint_dynamic_fires, joint_fires, periodic_fires,
                                 periodic_period_steps, relative_fires)
from auv_sim.validation import AuvEtcError


class TriggerError(AuvEtcError):
    """Invalid trigger configuration."""


def _steps_of(seconds: float, dt: float, what: str, at_least_one: bool = True) -> int:
    if not (math.isfinite(seconds) and seconds >= 0.0):
        raise TriggerError(f'{what} must be finite and >= 0, got {seconds!r}')
    # 1e-9 absorbs the rounding of e.g. 0.3 / 0.1 = 2.9999999999999996.
    n = int(math.ceil(seconds / dt - 1e-9))
    return max(n, 1) if at_least_one else n


class Trigger:
    """Base class: held values, event bookkeeping.

    Parameters
    ----------
    n : int
        Number of channels.
    dt : float
        Control step, s.
    names : sequence of str, optional
        Channel names (for records), default ``ch0, ch1, ...``.
    min_interval : float
        Minimum inter-event interval per channel, s.
    """

    kind = 'base'
    is_event_triggered = True

    def __init__(self, n: int, dt: float, names: Sequence[str] | None = None,
                 min_interval: float = 0.0) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise TriggerError(f'dt must be finite and > 0, got {dt!r}')
        self.n = int(n)
        self.dt = float(dt)
        self.names = tuple(names) if names is not None else tuple(f'ch{i}' for i in range(n))
        if len(self.names) != self.n:
            raise TriggerError(f'{self.n} channels but names {self.names!r}')
        self.min_steps = _steps_of(min_interval, dt, 'min_interval')
        self.held: tuple[float, ...] = (0.0,) * self.n
        self.events: list[list[int]] = [[] for _ in range(self.n)]
        self._last = [-1] * self.n          # step of each channel's last event, -1: none
        self._k_prev: int | None = None

    @property
    def counts(self) -> tuple[int, ...]:
        """Events per channel so far (k = 0 included)."""
        return tuple(len(e) for e in self.events)

    def event_steps(self, channel: int | str = 0) -> np.ndarray:
        """Event step indices of one channel, shape (M,), int."""
        i = self.names.index(channel) if isinstance(channel, str) else channel
        return np.asarray(self.events[i], dtype=int)

    def event_times(self, channel: int | str = 0) -> np.ndarray:
        """Event times t = k dt of one channel, shape (M,), s."""
        return self.event_steps(channel) * self.dt

    def _fire(self, k: int, i: int) -> None:
        self.events[i].append(k)
        self._last[i] = k

    def _check_k(self, k: int) -> None:
        if self._k_prev is not None and k <= self._k_prev:
            raise TriggerError(f'steps must increase: got {k} after {self._k_prev}')
        self._k_prev = k

    def update(self, k: int, values: Sequence[float]) -> tuple[tuple[float, ...],
                                                                tuple[bool, ...]]:
        """Decide the events of step k.

        Parameters
        ----------
        k : int
            Control step (strictly increasing between calls).
        values : sequence of n float
            Current continuous values.

        Returns
        -------
        held : tuple of n float
            Held values after this step's decision.
        fired : tuple of n bool
            Which channels were re-sampled at k.
        """
        raise NotImplementedError


class ContinuousTrigger(Trigger):
    """Every step is an event on every channel (no ETC)."""

    kind = 'continuous'
    is_event_triggered = False

    def update(self, k, values):
        self._check_k(k)
        held = tuple(float(v) for v in values)
        for i in range(self.n):
            self._fire(k, i)
        self.held = held
        return held, (True,) * self.n

    def update2(self, k, v0, v1):
        """Two-channel fast path of :meth:`update`: returns (held0, held1, fired0, fired1)."""
        if self._k_prev is not None and k <= self._k_prev:
            self._check_k(k)
        self._k_prev = k
        ev = self.events
        ev[0].append(k)
        ev[1].append(k)
        self._last[0] = self._last[1] = k
        self.held = (v0, v1)
        return v0, v1, True, True


class RelativeTrigger(Trigger):
    """Per-channel relative + absolute threshold (97).

    Parameters
    ----------
    C, D : sequence of n float
        Relative and absolute thresholds (>= 0); channel i fires when
        ``abs(value_i - held_i) >= C_i abs(held_i) + D_i``.
    """

    kind = 'relative'

    def __init__(self, C, D, dt, names=None, min_interval=0.0):
        C = tuple(float(c) for c in C)
        D = tuple(float(d) for d in D)
        if len(C) != len(D) or not C:
            raise TriggerError(f'C and D need the same, non-zero length, got {C!r} and {D!r}')
        for name, vals in (('C', C), ('D', D)):
            if not all(math.isfinite(v) and v >= 0.0 for v in vals):
                raise TriggerError(f'{name} must be finite and >= 0, got {vals!r}')
        super().__init__(len(C), dt, names, min_interval)
        self.C, self.D = C, D

    def _test(self, k, i, value):
        """Whether channel i fires at step k (the threshold test of (97)/(124))."""
        return relative_fires(k, self._last[i], value, self.held[i], self.C[i], self.D[i],
                              self.min_steps)

    def update(self, k, values):
        self._check_k(k)
        fired = tuple(self._test(k, i, values[i]) for i in range(self.n))
        held = list(self.held)
        for i in range(self.n):
            if fired[i]:
                held[i] = float(values[i])
                self._fire(k, i)
        self.held = tuple(held)
        return self.held, fired

    def update2(self, k, v0, v1):
        """Two-channel fast path of :meth:`update` (same tests, the bookkeeping of
        ``_fire`` inlined)."""
        kp = self._k_prev
        if kp is not None and k <= kp:
            self._check_k(k)                  # raises
        self._k_prev = k
        h0, h1 = self.held
        last = self._last
        C, D = self.C, self.D
        ms = self.min_steps
        f0 = relative_fires(k, last[0], v0, h0, C[0], D[0], ms)
        f1 = relative_fires(k, last[1], v1, h1, C[1], D[1], ms)
        if f0 or f1:
            ev = self.events
            if f0:
                h0 = v0
                ev[0].append(k)
                last[0] = k
            if f1:
                h1 = v1
                ev[1].append(k)
                last[1] = k
            self.held = (h0, h1)
        return h0, h1, f0, f1


class JointTrigger(RelativeTrigger):
    """Joint trigger (124)-(126): the per-channel test of (97) with (A_i, B_i); any
    channel firing re-samples all of them (one broadcast carries u, v and r).

    ``min_interval`` applies to the joint event (all channels share their last event).
    """

    kind = 'joint'

    def update(self, k, values):
        kp = self._k_prev
        if kp is not None and k <= kp:
            self._check_k(k)                  # raises
        self._k_prev = k
        if joint_fires(k, self._last[0], values, self.held, self.C, self.D, self.min_steps):
            self.held = tuple(map(float, values))
            for j in range(self.n):
                self._fire(k, j)
            return self.held, (True,) * self.n
        return self.held, (False,) * self.n

    def update2(self, k, v0, v1):
        held, fired = self.update(k, (v0, v1))
        return held[0], held[1], fired[0], fired[1]


class DynamicTrigger(RelativeTrigger):
    """Girard's dynamic triggering on the per-channel rule (97).

    A. Girard, "Dynamic triggering mechanisms for event-triggered control", IEEE Trans.
    Automatic Control 60(7), 1992-1997, 2015 (full version: arXiv:1301.2182). The paper's
    static mechanism samples when ``sigma alpha(|x|) - gamma(|e|)`` (the slack) reaches 0;
    its dynamic one adds an internal variable with ``eta' = -beta(eta) + slack``,
    ``eta(0) >= 0``, beta of class K_inf, and samples when ``eta + theta slack <= 0``
    (theta > 0); theta -> infinity gives back the static rule. (The equations as stated in
    the paper's sections on the static and the dynamic mechanism; their printed numbers
    could not be checked against the published text here.)

    Here, per channel i, the slack is the margin of (97),
    ``s_i = C_i abs(held_i) + D_i - abs(value_i - held_i)``
    (:func:`~auv_control.kernels.dynamic_slack`), beta(eta) = decay * eta, and on the step
    grid:

    - step k fires channel i when ``eta_i,k + theta s_i,k <= 0``
      (:func:`~auv_control.kernels.dynamic_fires`; k = 0 and ``min_interval`` as in (97));
    - then ``eta_i,k+1 = e^{-decay dt} eta_i,k + (1 - e^{-decay dt}) / decay * s_i,k^+``
      (decay = 0: ``eta + dt s``), the exact step of the ODE with the slack held over
      [t_k, t_{k+1}): ``s^+`` is the slack after the decision, with the held value the
      plant gets over the step (:func:`~auv_control.kernels.dynamic_eta`).

    At an event eta is not reset (Girard does not); held = value then, so the slack is
    ``C abs(held) + D >= 0`` and eta grows again. Between events no fire means
    ``s > -eta / theta``, so ``eta_{k+1} > (e^{-decay dt} - (1 - e^{-decay dt}) /
    (decay theta)) eta_k``: eta stays >= 0 by construction whenever
    ``theta >= (e^{decay dt} - 1) / decay`` (about dt; decay = 0: theta >= dt). A smaller
    theta, or ``min_interval`` holding off an event while the slack is negative, can take
    eta below 0; the rule then fires on the next step it may. A large theta is the static
    rule: with eta0 = 0 it fires when ``s <= -eta / theta``, i.e. (97)'s ``s <= 0`` for
    theta -> infinity. A small theta and a slow decay let the accumulated margin of quiet
    stretches pay for excursions beyond the static threshold: fewer events.

    Parameters
    ----------
    C, D : sequence of n float
        The thresholds of (97) (>= 0).
    theta : float
        > 0.
    decay : float
        beta's rate, 1/s (>= 0).
    eta0 : float
        eta(0) (>= 0), the same on every channel (in the channel's units times s).
    """

    kind = 'dynamic'

    def __init__(self, C, D, dt, names=None, min_interval=0.0, theta=1.0, decay=0.0,
                 eta0=0.0):
        super().__init__(C, D, dt, names, min_interval)
        for name, v, low_open in (('theta', theta, True), ('decay', decay, False),
                                  ('eta0', eta0, False)):
            v = float(v)
            if not (math.isfinite(v) and (v > 0.0 if low_open else v >= 0.0)):
                raise TriggerError(f'{name} must be finite and {">" if low_open else ">="} '
                                   f'0, got {v!r}')
        self.theta, self.decay, self.eta0 = float(theta), float(decay), float(eta0)
        self.a, self.b = dynamic_constants(self.decay, self.dt)
        self.eta: tuple[float, ...] = (self.eta0,) * self.n

    def update(self, k, values):
        self._check_k(k)
        eta, held = list(self.eta), list(self.held)
        C, D, th, ms = self.C, self.D, self.theta, self.min_steps
        fired = []
        for i in range(self.n):
            v = float(values[i])
            f = dynamic_fires(k, self._last[i], eta[i], v, held[i], C[i], D[i], th, ms)
            if f:
                held[i] = v
                self._fire(k, i)
            eta[i] = dynamic_eta(eta[i], v, held[i], C[i], D[i], self.a, self.b)
            fired.append(f)
        self.held, self.eta = tuple(held), tuple(eta)
        return self.held, tuple(fired)

    def update2(self, k, v0, v1):
        held, fired = self.update(k, (v0, v1))
        return held[0], held[1], fired[0], fired[1]


class JointDynamicTrigger(DynamicTrigger):
    """Girard's dynamic rule on the joint trigger (124)-(126), one eta per channel.

    Channel i keeps its own eta_i, stepped with its own slack
    ``A_i abs(held_i) + B_i - abs(value_i - held_i)`` exactly as in
    :class:`DynamicTrigger`; the broadcast fires (all channels re-sampled: one message)
    when any channel's ``eta_i + theta s_i <= 0``
    (:func:`~auv_control.kernels.joint_dynamic_fires`). Per channel rather than one eta
    on the minimum slack: the slacks are in different units (u, v in m/s, r in rad/s), so
    a minimum would let a quiet r channel's margin in rad/s pay for the u channel's
    excursion in m/s; per channel each eta is the accumulated margin of that channel's
    own static test, and theta -> infinity gives (124)-(126) exactly either way.
    ``min_interval`` applies to the joint event.
    """

    kind = 'dynamic'

    def update(self, k, values):
        kp = self._k_prev
        if kp is not None and k <= kp:
            self._check_k(k)                  # raises
        self._k_prev = k
        values = tuple(map(float, values))
        fired = joint_dynamic_fires(k, self._last[0], self.eta, values, self.held, self.C,
                                    self.D, self.theta, self.min_steps)
        if fired:
            self.held = values
            for j in range(self.n):
                self._fire(k, j)
        self.eta = tuple(dynamic_eta(self.eta[i], values[i], self.held[i], self.C[i],
                                     self.D[i], self.a, self.b) for i in range(self.n))
        return self.held, (fired,) * self.n


class PeriodicTrigger(Trigger):
    """Time-triggered sampling: all channels at t_j = j * period, each sample at the first
    step at or after it (:func:`~auv_control.kernels.periodic_fires`; a period of whole
    steps samples every ``period / dt``-th step), never more often than ``min_interval``
    allows."""

    kind = 'periodic'

    def __init__(self, period, dt, n, names=None, min_interval=0.0):
        super().__init__(n, dt, names, min_interval)
        if not (math.isfinite(period) and period > 0.0):
            raise TriggerError(f'period must be finite and > 0, got {period!r}')
        self.period = float(period)
        self.period_steps = periodic_period_steps(period, dt, self.min_steps)

    def update(self, k, values):
        self._check_k(k)
        if periodic_fires(k, len(self.events[0]), self.period_steps):
            self.held = tuple(float(v) for v in values)
            for i in range(self.n):
                self._fire(k, i)
            return self.held, (True,) * self.n
        return self.held, (False,) * self.n

    def update2(self, k, v0, v1):
        held, fired = self.update(k, (v0, v1))
        return held[0], held[1], fired[0], fired[1]


def take_thresholds(trigger: Trigger, new: Trigger) -> None:
    """Give ``trigger`` the thresholds of ``new`` (a trigger of the same kind built from a
    changed configuration) and keep its state: held values, events, eta. What a
    ``ros2 param set`` of a running node does; the caller recomputes the constants of its
    dt (a dynamic rule's a, b)."""
    if type(new) is not type(trigger):
        raise TriggerError(f'the trigger kind cannot change while running '
                           f'({trigger.kind} -> {new.kind})')
    for attr in ('C', 'D', 'min_steps', 'theta', 'decay', 'period', 'period_steps'):
        if hasattr(new, attr):
            setattr(trigger, attr, getattr(new, attr))


ACTUATOR_CHANNELS = ('tau_u', 'tau_r')
COMMUNICATION_CHANNELS = ('u', 'v', 'r')


def actuator_trigger_from_config(cfg, dt: float) -> Trigger:
    """Actuator trigger of one vehicle from an ``ActuatorTriggerConfig``."""
    if cfg.kind == 'continuous':
        return ContinuousTrigger(2, dt, ACTUATOR_CHANNELS)
    if cfg.kind == 'relative':
        return RelativeTrigger(cfg.C, cfg.D, dt, ACTUATOR_CHANNELS, cfg.min_interval)
    if cfg.kind == 'dynamic':
        return DynamicTrigger(cfg.C, cfg.D, dt, ACTUATOR_CHANNELS, cfg.min_interval,
                              cfg.theta, cfg.decay, cfg.eta0)
    if cfg.kind == 'periodic':
        return PeriodicTrigger(cfg.period, dt, 2, ACTUATOR_CHANNELS, cfg.min_interval)
    raise TriggerError(f'actuator_trigger.kind must be continuous, relative, dynamic or '
                       f'periodic, got {cfg.kind!r}')


def communication_trigger_from_config(cfg, dt: float) -> Trigger:
    """The leader's communication trigger from a ``CommunicationTriggerConfig``."""
    if cfg.kind == 'continuous':
        return ContinuousTrigger(3, dt, COMMUNICATION_CHANNELS)
    if cfg.kind == 'joint':
        return JointTrigger(cfg.A, cfg.B, dt, COMMUNICATION_CHANNELS, cfg.min_interval)
    if cfg.kind == 'dynamic':
        return JointDynamicTrigger(cfg.A, cfg.B, dt, COMMUNICATION_CHANNELS,
                                   cfg.min_interval, cfg.theta, cfg.decay, cfg.eta0)
    if cfg.kind == 'periodic':
        return PeriodicTrigger(cfg.period, dt, 3, COMMUNICATION_CHANNELS, cfg.min_interval)
    raise TriggerError(f'communication_trigger.kind must be continuous, joint, dynamic or '
                       f'periodic, got {cfg.kind!r}')
