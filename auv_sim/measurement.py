"""What crosses a topic: headings as yaw quaternions, and back.

Odometry, the sonar's leader pose and a follower's reference all carry a heading as a
quaternion about z. A heading that makes that round trip comes back wrapped to
(-pi, pi] and possibly changed in the last bits, so the in-process engine applies exactly
the same round trip (these functions) as the ROS nodes do when they build and read
messages. That is what makes the engine and the graph agree to the last bit.
"""
from __future__ import annotations

import math

_sin, _cos, _atan2 = math.sin, math.cos, math.atan2


def quaternion_from_yaw(psi: float) -> tuple[float, float]:
    """Yaw quaternion ``(qz, qw) = (sin(psi/2), cos(psi/2))`` (qx = qy = 0).

    Parameters
    ----------
    psi : float
        Heading, rad (any value; unwrapped is fine).
    """
    half = 0.5 * psi
    return _sin(half), _cos(half)


def yaw_from_quaternion(qz: float, qw: float) -> float:
    """Heading of a yaw quaternion (qx = qy = 0), rad in (-pi, pi].

    ``atan2(2 qw qz, 1 - 2 qz^2)`` (the ZYX yaw formula with qx = qy = 0); the inverse of
    :func:`quaternion_from_yaw` up to wrapping and rounding. Nodes pass the message's z and
    w fields only, so engine and graph evaluate the very same expression.
    """
    return _atan2(2.0 * (qw * qz), 1.0 - 2.0 * (qz * qz))


def heading_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading (yaw of the ZYX Euler angles) of any unit quaternion, rad in (-pi, pi]:
    ``atan2(2 (qw qz + qx qy), 1 - 2 (qy^2 + qz^2))``. A free-running node reads a
    foreign vehicle's full attitude with it; with qx = qy = 0 it is
    :func:`yaw_from_quaternion` to the last bit."""
    return _atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def roundtrip_yaw(psi: float) -> float:
    """psi -> quaternion -> psi, exactly as a message carries it (rad, wrapped)."""
    qz, qw = quaternion_from_yaw(psi)
    return yaw_from_quaternion(qz, qw)


def measure(state):
    """The state as odometry carries it: psi round-tripped through the quaternion.

    Parameters
    ----------
    state : sequence of 6 float
        Plant state (x m, y m, psi rad unwrapped, u m/s, v m/s, r rad/s).

    Returns
    -------
    tuple of 6 float
        (x, y, psi_measured, u, v, r), psi_measured in (-pi, pi].
    """
    x, y, psi, u, v, r = state
    return (x, y, roundtrip_yaw(psi), u, v, r)


def measure_pose(state) -> tuple[float, float, float]:
    """Leader pose (x, y, psi) as the follower's sonar (a PoseStamped) carries it."""
    return (state[0], state[1], roundtrip_yaw(state[2]))


def roundtrip_reference(reference):
    """A follower reference as its controller receives it over ``/<f>/reference``.

    Only the heading psi_d changes (quaternion round trip); every other field is a float64
    in the message and comes through unchanged.
    """
    return reference._replace(psi_d=roundtrip_yaw(reference.psi_d))
