"""``/sim/markers``: the plant's MarkerArray for viewers (Foxglove, RViz); nothing reads it
back."""
from __future__ import annotations

from auv_sim.measurement import quaternion_from_yaw


class MarkerBuilder:
    """The MarkerArray of a step: every vehicle's true pose as an arrow (ns ``vehicles``,
    id its index, 4 m long), its name above it (ns ``names``), and each follower's true
    slot (112) as a sphere (ns ``slots``); frame ``world``, stamped with the step."""

    def __init__(self, scenario) -> None:
        from visualization_msgs.msg import Marker, MarkerArray

        self._Marker, self._MarkerArray = Marker, MarkerArray
        self.names = [v.name for v in scenario.vehicles]
        self.leader = scenario.leader.name
        self.offsets = {v.name: v.offset for v in scenario.followers}
        palette = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17),
                   (0.84, 0.15, 0.16), (0.58, 0.4, 0.74), (0.55, 0.34, 0.29),
                   (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13),
                   (0.09, 0.75, 0.81))
        self.colors = {n: (0.0, 0.0, 0.0) if n == self.leader else palette[i % 10]
                       for i, n in enumerate(self.names)}

    def _marker(self, sec, nsec, ns, i, kind, x, y, psi, scale, rgb, alpha=1.0):
        m = self._Marker()
        m.header.frame_id = 'world'
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        m.ns, m.id, m.type, m.action = ns, i, kind, self._Marker.ADD
        m.pose.position.x, m.pose.position.y = float(x), float(y)
        qz, qw = quaternion_from_yaw(psi)
        m.pose.orientation.z, m.pose.orientation.w = qz, qw
        m.scale.x, m.scale.y, m.scale.z = scale
        m.color.r, m.color.g, m.color.b = rgb
        m.color.a = alpha
        return m

    def build(self, sec: int, nsec: int, states):
        from math import cos, sin

        M = self._Marker
        out = self._MarkerArray()
        for i, n in enumerate(self.names):
            x, y, psi = states[n][:3]
            out.markers.append(self._marker(sec, nsec, 'vehicles', i, M.ARROW, x, y, psi,
                                            (4.0, 0.8, 0.8), self.colors[n]))
            label = self._marker(sec, nsec, 'names', i, M.TEXT_VIEW_FACING, x, y + 1.5,
                                 0.0, (0.0, 0.0, 1.2), self.colors[n])
            label.text = n
            out.markers.append(label)
        xl, yl, pl = states[self.leader][:3]
        for i, n in enumerate(self.names):
            if n not in self.offsets:
                continue
            Lx, Ly = self.offsets[n]
            out.markers.append(self._marker(
                sec, nsec, 'slots', i, M.SPHERE, xl + cos(pl) * Lx - sin(pl) * Ly,
                yl + sin(pl) * Lx + cos(pl) * Ly, 0.0, (0.8, 0.8, 0.8), (0.5, 0.5, 0.5),
                0.7))
        return out
