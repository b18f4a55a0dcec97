"""Acoustic channel node: the modem link between the leader's broadcaster and the followers.

In the graph only when ``channel.kind`` is not ``ideal``. It runs the core's
:class:`~auv_sim.sea.channel.link.AcousticLink` (generator seeded with ``channel.seed``) on:

- ``/formation/leader_velocity`` (what the broadcaster's trigger offered, stamp = sample
  step) and the broadcaster's status (its cumulative count tells a late broadcast from
  none);
- the true positions: the leader's at the sample step (frozen at send time), every
  follower's at each step, from :func:`auv_sim.graph_plan.truth_topic` (odometry, or
  ground truth when the sensors are noisy).

and publishes, at each step k, every broadcast delivered at k to follower f on
``/<f>/acoustic/leader_velocity`` (geometry_msgs/TwistStamped as the broadcaster's, with the
quantised values received and the *sample* step as stamp: a header stamp is the time of
the data), then its status ``/sim/acoustic_channel/status`` (layout
:func:`auv_sim.graph_plan.channel_status`: cumulative offered, sent, superseded, queued,
busy time, and per follower delivered, lost, lost to range, in flight). A guidance node
acts on step k once that status and as many deliveries as it counts have come.

Order of the link's calls: the engine offers step k's broadcast and then steps the link
to k. This node, to keep the broadcaster off each step's critical path, steps the link to
k first and offers step k's broadcast at step k + 1 (at the last step N it waits for the
broadcaster's step N and offers it after stepping). The link gives the same result in
either order within a step (:class:`~auv_sim.sea.channel.link.AcousticLink`: nothing offered at k
is delivered before k + 1, and the queue is advanced by time, not by call), so the
deliveries and every random draw are the engine's; the counts of the status of step
k < N lack step k's offer, the final status has them all.

Free mode (``mode: free``): the link steps on each set of the followers' true positions
of one sample (the plant publishes every vehicle's odometry at the same stamps), at the
sample's stamp; each broadcast is offered as it arrives, at its own sample time (the
engine's send time), before the link steps past it. A delivery goes out, as in lockstep,
at the first sample whose time has reached its arrival, stamped with its sample time, and
reliable, transient local, keep last 1 (a held value, as the broadcast it carries). The
deliveries are those of the engine's link within the odometry's sample interval; a
broadcast that comes after the link has stepped past its sample is sent from its sample
time still (the frame's time tag), and reaches the followers at the next sample.

Parameters: ``scenario``, ``recording``, ``mode``; free: ``time_zero``.
"""
from __future__ import annotations

from typing import NoReturn

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from auv_sim import graph_plan
from auv_sim.bags import cdr
from auv_sim.sea.channel import AcousticLink
from auv_sim.graph import free_node, ros_params
from auv_sim.graph.lockstep_node import LockstepNode, run_node, stamp_of, step_of


class AcousticChannelNode(LockstepNode):
    role = 'channel'
    free_capable = True

    def __init__(self, node_name: str = graph_plan.CHANNEL_NODE, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        sc = self.scenario
        if not graph_plan.acoustic(sc):
            raise ros_params.GraphConfigError(
                f'scenario {sc.name!r}: channel.kind = {sc.channel.kind!r} and '
                f'{len(sc.followers)} follower(s): no acoustic link to simulate')
        self.leader = sc.leader.name
        self.followers = sorted(f.name for f in sc.followers)
        self.link = AcousticLink(sc.channel, self.followers,
                                 rng=np.random.default_rng(sc.channel.seed))
        self.dt = sc.dt
        self.enc = cdr.Vector6StampedEncoder(f'{self.leader}/base_link')
        # free mode's own, declared in both modes so that the node lists it alike
        self._time_zero = self.declare_parameter('time_zero', -1.0).value
        self.pubs = {f: self.plan_pub(graph_plan.acoustic_topic(f), TwistStamped,
                                      free_node.HELD_QOS)
                     for f in self.followers}
        self.make_status(graph_plan.channel_status(sc))
        self._twist_decode = cdr.vector6_stamped_decoder()
        self._status_decode = cdr.joint_state_position_decoder()
        self.positions = {}           # step -> {vehicle: (x, y)}
        self.leader_at = {}           # step -> leader (x, y)
        self.bcounts = {}             # broadcaster step -> cumulative broadcasts
        self.broadcasts = {}          # sample step -> (u, v, r)
        self.n_broadcasts = 0
        self.offered_upto = -1        # broadcaster steps offered to the link so far
        self.k = 0
        self.truth_subs = {}
        if self.free:
            self._init_free()
            return
        for v in [self.leader] + self.followers:
            topic = graph_plan.truth_topic(sc, v)
            self.truth_subs[v] = self.plan_sub(topic, Odometry, self._truth_cb(v))
        self.plan_sub(graph_plan.LEADER_VELOCITY_TOPIC, TwistStamped, self._broadcast_cb)
        self.plan_sub(graph_plan.status_topic('leader_broadcaster'), JointState,
                      self._bstatus_cb)

    # -- free driver -------------------------------------------------------------
    def _init_free(self) -> None:
        sc = self.scenario
        self.clock = free_node.sample_clock(self, sc.dt, self._time_zero)
        self.stepped = -1            # the last sample step the link was stepped to
        self.pending = []            # broadcasts not yet offered: (step, t, velocity)
        for v in [self.leader] + self.followers:
            self.plan_sub(graph_plan.truth_topic(sc, v), Odometry, self._free_truth_cb(v),
                          free_node.ODOMETRY_QOS)
        self.plan_sub(graph_plan.LEADER_VELOCITY_TOPIC, TwistStamped,
                      self._free_broadcast_cb, free_node.HELD_QOS)

    def _free_truth_cb(self, vehicle):
        decode = cdr.odometry_decoder()
        leader = vehicle == self.leader

        def cb(data):
            d = decode(data)
            ns = d[0] * 1_000_000_000 + d[1]
            k = (ns + self.dt_ns // 2) // self.dt_ns
            if leader:
                self.leader_at[k] = (d[2], d[3])
                self._offer_free()
                return
            if k <= self.stepped:
                return               # a sample the link has stepped past: too late
            here = self.positions.setdefault(k, {})
            here[vehicle] = (d[2], d[3])
            if len(here) == len(self.followers):
                self._step_free(k, d[0], d[1])
        return cb

    def _free_broadcast_cb(self, data) -> None:
        d = self._twist_decode(data)
        ns = d[0] * 1_000_000_000 + d[1]
        self.pending.append(((ns + self.dt_ns // 2) // self.dt_ns, ns * 1e-9,
                             (d[2], d[3], d[7])))
        self.n_broadcasts += 1
        self._offer_free()

    def _leader_position(self, j: int):
        """The leader's true position at sample step ``j``: that sample's, else (a sample
        lost on a best-effort reader) the newest before it; None before any."""
        at = self.leader_at.get(j)
        if at is None:
            older = [i for i in self.leader_at if i <= j]
            if older:
                at = self.leader_at[max(older)]
        return at

    def _offer_free(self) -> None:
        """Offer the broadcasts that came, in order, once the leader's position at their
        sample is known; keep the leader's positions of the samples still to offer."""
        while self.pending:
            j, t, velocity = self.pending[0]
            at = self._leader_position(j)
            if at is None:
                return
            self.link.offer(j, t, velocity, at)
            self.pending.pop(0)
        if len(self.leader_at) > 64:
            newest = max(self.leader_at)
            for i in [i for i in self.leader_at if i < newest - 32]:
                del self.leader_at[i]

    def _step_free(self, k: int, sec: int, nsec: int) -> None:
        sample = self.clock.accept_stamp(sec, nsec)
        here = self.positions.pop(k)
        for old in [i for i in self.positions if i < k]:
            del self.positions[old]   # samples a follower's odometry never completed
        if sample is None:
            return
        self._offer_free()
        self.stepped = k
        self._deliver(k, sample.t_ns * 1e-9, here, (sec, nsec))

    # -- callbacks ----------------------------------------------------------------
    def _truth_cb(self, vehicle):
        decode = cdr.odometry_decoder()
        leader = vehicle == self.leader

        def cb(data):
            d = decode(data)
            k = step_of(d[0], d[1], self.dt_ns)
            xy = (d[2], d[3])
            if leader:
                self.leader_at[k] = xy
            else:
                self.positions.setdefault(k, {})[vehicle] = xy
            self.poll()
        return cb

    def _broadcast_cb(self, data) -> None:
        d = self._twist_decode(data)
        self.broadcasts[step_of(d[0], d[1], self.dt_ns)] = (d[2], d[3], d[7])
        self.n_broadcasts += 1
        self.poll()

    def _bstatus_cb(self, data) -> None:
        p = self._status_decode(data)
        self.bcounts[int(p[2])] = (int(p[3]), int(p[4]))    # (event, cumulative)
        self.poll()

    def wait_for(self):
        k = self.k
        have = self.positions.get(k, {})
        missing = [self.truth_subs[f] for f in self.followers if f not in have]
        return missing or None

    # -- lockstep -----------------------------------------------------------------
    def _offer_ready(self, j: int) -> bool:
        """Broadcaster step j known, with its broadcast and the leader's position."""
        b = self.bcounts.get(j)
        if b is None or self.n_broadcasts < b[1]:
            return False
        return not b[0] or (j in self.broadcasts and j in self.leader_at)

    def _offer(self, j: int) -> None:
        event, _ = self.bcounts.pop(j)
        if event:
            self.link.offer(j, j * self.dt, self.broadcasts.pop(j), self.leader_at[j])
        self.leader_at.pop(j, None)
        self.offered_upto = j

    def act(self) -> None:
        k = self.k
        here = self.positions.get(k)
        if here is None or len(here) < len(self.followers):
            return
        final = k >= self.n_steps
        if k >= 1 and self.offered_upto < k - 1 and not self._offer_ready(k - 1):
            return
        if final and not self._offer_ready(k):
            return
        if k >= 1 and self.offered_upto < k - 1:
            self._offer(k - 1)
        self.positions.pop(k)
        self._deliver(k, k * self.dt, here, None, offer_last=final)
        self.step_done(k)

    def _deliver(self, k: int, t: float, here, header, offer_last: bool = False) -> None:
        """Step the link to step ``k`` (time ``t``, s; the followers at ``here``), publish
        what it delivers and the status (stamped ``header``; lockstep: ``k * dt``)."""
        for d in self.link.step(k, t, here):
            sec, nsec = stamp_of(d.sample_step, self.dt_ns)
            if header is not None:
                sec, nsec = divmod(round(d.sample_time * 1e9), 1_000_000_000)
            u, v, r = d.velocity.tolist()
            self.pubs[d.follower].publish(self.enc.pack(sec, nsec, u, v, 0.0, 0.0, 0.0, r))
        if offer_last:
            self._offer(k)
        c = self.link.counters(t)
        values = [float(c.offered), float(c.sent), float(c.superseded), float(c.queued),
                  c.busy_time]
        for f in self.followers:
            values += [float(c.delivered[f]), float(c.lost[f]), float(c.lost_range[f]),
                       float(c.in_flight[f])]
        self.publish_status(k, values, header)


def main(args=None) -> NoReturn:
    """The ``acoustic_channel`` executable (``ros2 run auv_etc acoustic_channel``): the
    acoustic link's node, until the run ends
    (:func:`~auv_sim.graph.lockstep_node.run_node`)."""
    return run_node(AcousticChannelNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
