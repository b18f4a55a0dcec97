"""Quaternion round trips of headings (what topics carry)."""
import math

import numpy as np
import pytest

from auv_control.reference import Reference
from auv_sim.measurement import (measure, measure_pose, quaternion_from_yaw, roundtrip_reference,
                                 roundtrip_yaw, yaw_from_quaternion)

ANGLES = [0.0, 0.7, -0.7, 3.0, -3.0, math.pi, 4.0, -10.0, 25.3]


@pytest.mark.parametrize('psi', ANGLES)
def test_quaternion_is_unit_and_inverts_up_to_wrapping(psi):
    qz, qw = quaternion_from_yaw(psi)
    np.testing.assert_allclose(qz * qz + qw * qw, 1.0, rtol=1e-15)
    back = yaw_from_quaternion(qz, qw)
    assert -math.pi <= back <= math.pi
    np.testing.assert_allclose(math.remainder(back - psi, 2 * math.pi), 0.0, atol=1e-12)


@pytest.mark.parametrize('psi', ANGLES)
def test_roundtrip_is_bitwise_the_message_path(psi):
    assert roundtrip_yaw(psi) == yaw_from_quaternion(*quaternion_from_yaw(psi))


def test_measure_changes_only_heading():
    s = (1.5, -2.0, 7.0, 0.9, -0.02, 0.01)
    m = measure(s)
    assert m[:2] == s[:2] and m[3:] == s[3:]
    assert m[2] == roundtrip_yaw(7.0)
    assert measure_pose(s) == m[:3]


def test_reference_roundtrip_changes_only_psi_d():
    r = Reference(1.0, 2.0, 8.0, 1.0, -0.02, 0.02, 0.0, 0.001, 0.0)
    rr = roundtrip_reference(r)
    assert rr.psi_d == roundtrip_yaw(8.0)
    assert rr._replace(psi_d=8.0) == r
