"""Sensor noise: odometry (pose and body velocity) and the followers' sonar of the leader.

Scenario section ``sensor_noise:``: the engine and the plant node
measure through :meth:`SensorNoise.for_vehicle` (the plant node then also publishes the
true state on ``/<v>/ground_truth``). Everything here is pure and seeded: every draw comes from a numpy Generator,
in a fixed, documented order, so that the engine and the graph can draw the same numbers.

Noise model
-----------
- odometry: ``(x, y, psi, u, v, r)_measured = true + sigma_i w_i``, w_i ~ N(0, 1)
  independent per channel and step (white noise; m, m, rad, m/s, m/s, rad/s). The heading
  noise is added to the plant's (unwrapped) psi; the quaternion round trip of
  ``auv_sim.measurement`` then applies to the noisy heading, as the message carries it.
- sonar: the follower's measurement of the leader's pose ``(x, y, psi)``: the same
  additive model with its own sigmas, and a dropout: at each step after the first the
  measurement is lost with probability p (independent per step), and the follower holds
  the last value it received (the held *measured* value, noise included). The first sample
  is never dropped: there is nothing to hold before it.
- a channel whose sigma is 0 returns the true value itself (bit for bit, -0.0 and all),
  not ``value + 0.0 * w``.

Draw order (per generator; the count depends only on the number of calls, never on the
sigmas or p):

- :meth:`SensorNoise.odometry`: one ``rng.standard_normal(6)`` per call, the channels in
  the order (x, y, psi, u, v, r);
- :meth:`SensorNoise.sonar`: one ``sonar_rng.standard_normal(3)`` (x, y, psi), then one
  ``sonar_rng.random()`` (the dropout uniform U; dropped when U < p; at the first call U is
  drawn and ignored).

With separate generators for the two (:meth:`SensorNoise.for_vehicle`, the way to use it
in the engine and the graph), each stream depends only on its own calls, so a node that
only publishes odometry and one that only publishes the sonar draw what the engine draws
without agreeing on an interleaving: vehicle i's odometry stream is
``default_rng(SeedSequence(seed, spawn_key=(i, 0)))``, its sonar stream ``spawn_key=(i,
1)`` (i = the vehicle's index in ``scenario.vehicles``). With one generator for both, the
caller must call ``odometry`` and ``sonar`` in the same order in the engine and the graph.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from auv_sim.validation import (ScenarioError, check_integer, check_mapping,
                                check_number, join_key, key_context)

ODOMETRY_CHANNELS = ('x', 'y', 'psi', 'u', 'v', 'r')
SONAR_CHANNELS = ('x', 'y', 'psi')
_SECTIONS = ('odometry', 'sonar', 'seed')


class SensorNoiseError(ScenarioError):
    """Invalid ``sensor_noise:`` configuration (bad input: the CLI exits 2)."""



@dataclass(frozen=True)
class SensorNoiseConfig:
    """Sensor noise of a run (scenario section ``sensor_noise:``).

    YAML (every key optional; an omitted sigma or p is 0)::

        sensor_noise:
          odometry: {x: 0.1, y: 0.1, psi: 0.01, u: 0.02, v: 0.02, r: 0.002}
          sonar: {x: 0.5, y: 0.5, psi: 0.02, dropout: 0.05}
          seed: 3

    Attributes
    ----------
    odometry_std : tuple of float
        Standard deviations of (x m, y m, psi rad, u m/s, v m/s, r rad/s), >= 0.
    sonar_std : tuple of float
        Standard deviations of the sonar's leader (x m, y m, psi rad), >= 0.
    sonar_dropout : float
        Probability p in [0, 1] that a sonar sample (after the first) is lost.
    seed : int
        Seed of the generators, >= 0.
    """

    odometry_std: tuple[float, float, float, float, float, float] = (0.0,) * 6
    sonar_std: tuple[float, float, float] = (0.0,) * 3
    sonar_dropout: float = 0.0
    seed: int = 0

    @property
    def enabled(self) -> bool:
        """Whether anything is perturbed (all zero: the ideal sensors)."""
        return any(self.odometry_std) or any(self.sonar_std) or self.sonar_dropout > 0.0

    @classmethod
    def from_mapping(cls, mapping: Mapping | None, *, where: str = 'sensor_noise',
                     source: str | None = None, ctx=None) -> 'SensorNoiseConfig':
        """Validate a ``sensor_noise:`` mapping (as parsed from YAML).

        Parameters
        ----------
        mapping : mapping or None
            None or empty: ideal sensors.
        where : str
            Key path of the section, used in messages.
        source : str, optional
            File (or ``--set``) the section came from, to start each message with.
        ctx : optional
            The scenario's key context (``auv_sim.scenario``), which names the file, base
            or ``--set`` of each key; replaces ``source``.

        Raises
        ------
        SensorNoiseError
            Unknown key, wrong type or value out of range; the message names the key path
            and the value.
        """
        ctx = (ctx or key_context(source)).raising(SensorNoiseError)

        def key(k):
            return join_key(where, k)

        def section(k, value, allowed):
            if not isinstance(value, Mapping):
                ctx.fail(key(k), value, 'must be a mapping')
            return check_mapping(ctx, key(k), dict(value), allowed)

        if mapping is None:
            return cls()
        top = section('', mapping, _SECTIONS)
        odo = section('odometry', top.get('odometry', {}) or {}, ODOMETRY_CHANNELS)
        son = section('sonar', top.get('sonar', {}) or {}, SONAR_CHANNELS + ('dropout',))
        seed = check_integer(ctx, key('seed'), top.get('seed', 0))
        return cls(
            odometry_std=tuple(check_number(ctx, key(f'odometry.{k}'), odo.get(k, 0.0),
                                            low=0.0) for k in ODOMETRY_CHANNELS),
            sonar_std=tuple(check_number(ctx, key(f'sonar.{k}'), son.get(k, 0.0), low=0.0)
                            for k in SONAR_CHANNELS),
            sonar_dropout=check_number(ctx, key('sonar.dropout'), son.get('dropout', 0.0),
                                       low=0.0, high=1.0),
            seed=seed)

    def to_dict(self) -> dict:
        """The full mapping, as ``from_mapping`` takes it back."""
        sonar = dict(zip(SONAR_CHANNELS, self.sonar_std))
        sonar['dropout'] = self.sonar_dropout
        return {'odometry': dict(zip(ODOMETRY_CHANNELS, self.odometry_std)),
                'sonar': sonar, 'seed': self.seed}


def perturb(value: float, sigma: float, w: float) -> float:
    """One channel's measurement: ``value + sigma w``, or ``value`` itself (bit for bit)
    when sigma is 0. A plain scalar function: the batched engine (``auv_sim.batch``)
    compiles this very one."""
    return value if sigma == 0.0 else value + sigma * w


def sonar_lost(u: float, p: float) -> bool:
    """Whether a sonar sample is lost: its dropout uniform ``u < p`` (the first sample is
    kept whatever this says). Plain, compiled by ``auv_sim.batch`` too."""
    return u < p


def stream_rng(seed: int, vehicle_index: int, stream: int) -> np.random.Generator:
    """The generator of one vehicle's stream: 0 odometry, 1 sonar.

    ``default_rng(SeedSequence(seed, spawn_key=(vehicle_index, stream)))``: independent
    streams from one seed, reproducible in any process.
    """
    return np.random.default_rng(np.random.SeedSequence(seed,
                                                        spawn_key=(vehicle_index, stream)))


class SensorNoise:
    """One vehicle's noisy sensors: its odometry and (followers) its sonar of the leader.

    Parameters
    ----------
    config : SensorNoiseConfig
    rng : numpy.random.Generator, optional
        Generator of the odometry draws, and of the sonar draws too unless ``sonar_rng``
        is given. Default ``np.random.default_rng(config.seed)``.
    sonar_rng : numpy.random.Generator, optional
        A separate generator for the sonar (see :meth:`for_vehicle`).

    Attributes
    ----------
    sonar_samples : int
        Sonar calls so far.
    sonar_dropouts : int
        Of them, how many were lost (the held value returned).
    sonar_fresh : bool or None
        Whether the last sonar call returned a new measurement (None before the first).
    """

    def __init__(self, config: SensorNoiseConfig, rng: np.random.Generator | None = None,
                 *, sonar_rng: np.random.Generator | None = None) -> None:
        if not isinstance(config, SensorNoiseConfig):
            raise SensorNoiseError(
                f'config must be a SensorNoiseConfig, got {type(config).__name__}')
        self.config = config
        self.rng = rng if rng is not None else np.random.default_rng(config.seed)
        self.sonar_rng = sonar_rng if sonar_rng is not None else self.rng
        self._odo = tuple(float(s) for s in config.odometry_std)
        self._son = tuple(float(s) for s in config.sonar_std)
        self._p = float(config.sonar_dropout)
        self._held = None
        self.sonar_samples = 0
        self.sonar_dropouts = 0
        self.sonar_fresh = None

    @classmethod
    def for_vehicle(cls, config: SensorNoiseConfig, vehicle_index: int) -> 'SensorNoise':
        """Vehicle ``vehicle_index``'s sensors with independent odometry and sonar streams
        (:func:`stream_rng` of ``config.seed``): the way the engine and the graph use it."""
        if isinstance(vehicle_index, bool) or not isinstance(vehicle_index, int) or \
                vehicle_index < 0:
            raise SensorNoiseError(f'vehicle_index must be an integer >= 0, '
                                   f'got {vehicle_index!r}')
        return cls(config, stream_rng(config.seed, vehicle_index, 0),
                   sonar_rng=stream_rng(config.seed, vehicle_index, 1))

    def odometry(self, eta, nu) -> tuple[tuple[float, float, float],
                                         tuple[float, float, float]]:
        """Odometry of one step: one ``standard_normal(6)`` draw.

        Parameters
        ----------
        eta : sequence of 3 float
            True pose (x m, y m, psi rad).
        nu : sequence of 3 float
            True body velocity (u m/s, v m/s, r rad/s).

        Returns
        -------
        eta_measured, nu_measured : tuple of 3 float each
        """
        w = self.rng.standard_normal(6).tolist()
        s = self._odo
        x, y, psi = eta
        u, v, r = nu
        return ((perturb(x, s[0], w[0]), perturb(y, s[1], w[1]), perturb(psi, s[2], w[2])),
                (perturb(u, s[3], w[3]), perturb(v, s[4], w[4]), perturb(r, s[5], w[5])))

    def sonar(self, leader_pose) -> tuple[float, float, float]:
        """The follower's sonar of the leader at one step: ``standard_normal(3)``, then
        ``random()`` for the dropout.

        Parameters
        ----------
        leader_pose : sequence of 3 float
            The leader's true pose (x m, y m, psi rad).

        Returns
        -------
        tuple of 3 float
            The new measurement, or the last one returned when this sample is lost
            (``sonar_fresh`` says which). The first call always measures.
        """
        w = self.sonar_rng.standard_normal(3).tolist()
        lost = sonar_lost(self.sonar_rng.random(), self._p)
        self.sonar_samples += 1
        if lost and self._held is not None:
            self.sonar_dropouts += 1
            self.sonar_fresh = False
            return self._held
        s = self._son
        x, y, psi = leader_pose
        self._held = (perturb(x, s[0], w[0]), perturb(y, s[1], w[1]),
                      perturb(psi, s[2], w[2]))
        self.sonar_fresh = True
        return self._held
