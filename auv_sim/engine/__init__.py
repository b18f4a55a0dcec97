"""In-process engine: runs a whole scenario deterministically, following doc/explanation/design.md.

Step k = 0..N (N = scenario.steps, t_k = k dt), in this order:

1. measurement: every vehicle's plant state x_k through :func:`auv_sim.measurement.measure`
   (psi round-tripped through the odometry quaternion); the followers' sonar sees the
   leader's measured pose;
2. leader broadcaster: communication trigger on the leader's measured (u, v, r); a
   broadcast sampled at k becomes visible to the followers at k + 1 (before the first one
   arrives they use (0, 0, 0)). With ``channel.kind: acoustic`` it is offered instead to an
   :class:`auv_sim.sea.channel.link.AcousticLink` (generator seeded with ``channel.seed``) with the
   leader's (x, y) at k, the link is stepped with every follower's (x, y) at k, and each
   follower holds the newest (quantised) broadcast delivered to it up to k;
3. follower guidance: slot, LOS, virtual structure from the sonar pose at k, the last
   broadcast visible at k and the follower's own measured state; its reference's psi_d is
   round-tripped through the quaternion the ``/<f>/reference`` topic carries;
4. controller of every vehicle (law, actuator trigger, auxiliary states -> k + 1);
5. plant: one RK4 step per vehicle holding sat(tau_hat_k) over [t_k, t_{k+1}); not at k = N.

The non-ideal sea (each off by default, and then the step is the one above, the same
arithmetic in the same order):

- ``current:`` the plant steps with :func:`auv_sim.model.rk4_plant_step_with_current`
  and the current (V_c, beta_c) of step k, one :meth:`auv_sim.sea.current.OceanCurrent.step`
  per step k = 0..N (the one of step N is drawn and recorded, not used), generator
  ``default_rng(current.seed)``; ``RunRecord.current`` holds its world velocity per row;
- ``plant_model:`` the plant's coefficients (``VehicleParams.from_scenario``); the
  controllers, the reference and the guidance keep ``model:``;
- ``sensor_noise:`` vehicle i (index in ``scenario.vehicles``) draws its odometry from
  stream ``(seed, (i, 0))`` and, a follower, its sonar of the leader's true pose from
  ``(seed, (i, 1))`` (:meth:`auv_sim.sea.sensors.SensorNoise.for_vehicle`): one odometry draw
  per vehicle and one sonar draw per follower at every step k = 0..N, each stream in step
  order, so the order across vehicles does not matter; the heading noise is added before
  the quaternion round trip, as the plant node publishes the noisy heading. The record's
  state stays the true plant state; the acoustic channel (``channel:``) propagates between
  the true positions (leader at the offer, followers at every step), never noisy ones.

The engine calls the very same core objects as the ROS nodes do, so the graph reproduces
it to the last bit.

The package, in the order a run goes through it:

- :mod:`~auv_sim.engine.memory`: before the run, will its record fit
  (:func:`.check_memory`, :func:`.estimate_run_bytes`, :class:`.RecordTooLarge`);
- :mod:`~auv_sim.engine.stages`: the five stages of a step on the core objects
  (:class:`~auv_sim.engine.stages.Stages`: ``measure``, ``broadcast``, ``guide``,
  ``control``, ``integrate``);
- :mod:`~auv_sim.engine.run`: :func:`.run_scenario` and its step loop;
- :mod:`~auv_sim.engine.recorder`: the rows into arrays block by block, decimation
  (``record_every``), the statistics over every step, the first non-finite state;
- :mod:`~auv_sim.engine.divergence`: :class:`.Diverged` and what a diverged run keeps;
- :mod:`~auv_sim.engine.assemble`: the :class:`~auv_sim.results.record.RunRecord`.
"""
from auv_sim.engine.divergence import Diverged
from auv_sim.engine.memory import (MEMORY_SHARE, RecordTooLarge, check_memory,
                                   estimate_run_bytes, mem_available)
from auv_sim.engine.recorder import BLOCK
from auv_sim.engine.run import PROGRESS_EVERY, run_scenario

__all__ = ['BLOCK', 'MEMORY_SHARE', 'PROGRESS_EVERY', 'Diverged', 'RecordTooLarge',
           'check_memory', 'estimate_run_bytes', 'mem_available', 'run_scenario']
