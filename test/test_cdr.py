"""auv_sim.cdr against rclpy's own serialization, and the decoders' fast path."""
from __future__ import annotations

import math

import pytest

from auv_sim import cdr

serialization = pytest.importorskip('rclpy.serialization')

from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

STAMPS = [(0, 0), (3, 10_000_000), (399, 990_000_000)]


def _odometry(sec, nsec, x, y, qz, qw, u, v, r, frame='world', child='leader/base_link'):
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    m.header.frame_id, m.child_frame_id = frame, child
    p = m.pose.pose
    p.position.x, p.position.y = x, y
    p.orientation.z, p.orientation.w = qz, qw
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z = u, v, r
    return m


def _joint_state(sec, nsec, names, values):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    m.name = list(names)
    m.position = [float(v) for v in values]
    return m


def _same(data: bytes, msg) -> None:
    """Our bytes deserialize with rclpy to ``msg``. (Byte equality with rclpy's own
    serialization is no criterion: rclpy leaves padding bytes uninitialised.)"""
    assert serialization.deserialize_message(data, type(msg)) == msg


@pytest.mark.parametrize('sec,nsec', STAMPS)
def test_encoders_give_the_standard_messages(sec, nsec):
    args = (1.5, -2.25, math.sin(0.3), math.cos(0.3), 0.7, -0.01, 0.002)
    odom = _odometry(sec, nsec, *args)
    _same(cdr.OdometryEncoder('world', 'leader/base_link').pack(sec, nsec, *args), odom)
    got = cdr.odometry_decoder()(serialization.serialize_message(odom))
    assert got == (sec, nsec, 1.5, -2.25, 0.0, 0.0, 0.0, args[2], args[3], 0.7, -0.01, 0.0,
                   0.0, 0.0, 0.002)

    pose = PoseStamped()
    pose.header.stamp.sec, pose.header.stamp.nanosec = sec, nsec
    pose.header.frame_id = 'world'
    pose.pose.position.x, pose.pose.position.y = 4.0, 5.0
    pose.pose.orientation.z, pose.pose.orientation.w = 0.6, 0.8
    _same(cdr.PoseStampedEncoder('world').pack(sec, nsec, 4.0, 5.0, 0.6, 0.8), pose)
    assert (cdr.pose_stamped_decoder()(serialization.serialize_message(pose))
            == (sec, nsec, 4.0, 5.0, 0.0, 0.0, 0.0, 0.6, 0.8))

    wrench = WrenchStamped()
    wrench.header.stamp.sec, wrench.header.stamp.nanosec = sec, nsec
    wrench.header.frame_id = 'f/base_link'
    wrench.wrench.force.x, wrench.wrench.torque.z = 1.25, -0.5
    _same(cdr.Vector6StampedEncoder('f/base_link').pack(sec, nsec, 1.25, 0, 0, 0, 0, -0.5),
          wrench)
    assert (cdr.vector6_stamped_decoder()(serialization.serialize_message(wrench))
            == (sec, nsec, 1.25, 0.0, 0.0, 0.0, 0.0, -0.5))

    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = sec, nsec
    _same(cdr.ClockEncoder().pack(sec, nsec), clock)
    assert cdr.stamp_ns(serialization.serialize_message(clock)) == sec * 10**9 + nsec

    names = ('step', 'a', 'bb', 'ccc')
    js = _joint_state(sec, nsec, names, (7, 1, 2, 3))
    _same(cdr.JointStateEncoder(names).pack(sec, nsec, (7.0, 1.0, 2.0, 3.0)), js)
    assert (cdr.joint_state_position_decoder()(serialization.serialize_message(js))
            == (sec, nsec, 7.0, 1.0, 2.0, 3.0))


@pytest.mark.parametrize('sec,nsec', STAMPS)
def test_reference_encoder_round_trips_through_rclpy(sec, nsec):
    values = (1.0, 2.0, 0.1, 0.995, 0.5, 0.01, 0.02, 0.003, 0.004, 0.005)
    data = cdr.ReferenceEncoder('follower_1', 'world').pack(sec, nsec, *values)
    msg = serialization.deserialize_message(data, MultiDOFJointTrajectory)
    point = msg.points[0]
    assert msg.joint_names == ['follower_1'] and msg.header.frame_id == 'world'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nsec)
    t = point.transforms[0]
    got = (t.translation.x, t.translation.y, t.rotation.z, t.rotation.w,
           point.velocities[0].linear.x, point.velocities[0].linear.y,
           point.velocities[0].angular.z, point.accelerations[0].linear.x,
           point.accelerations[0].linear.y, point.accelerations[0].angular.z)
    assert got == values
    theirs = serialization.serialize_message(msg)
    assert cdr.reference_decoder()(data) == cdr.reference_decoder()(theirs)


class _Counting:
    """Wraps a PrefixDecoder's ``locate`` to count the slow (field by field) parses."""

    def __init__(self, decoder: cdr.PrefixDecoder) -> None:
        self.decoder = decoder
        self.slow = 0
        inner = decoder.locate

        def locate(r):
            self.slow += 1
            inner(r)
        decoder.locate = locate

    def __call__(self, data):
        return self.decoder(data)


def test_prefix_decoder_parses_a_topic_once_whatever_the_stamps():
    names = ('step', 'x', 'y')
    enc = cdr.JointStateEncoder(names)
    dec = _Counting(cdr.joint_state_position_decoder())
    for k in range(250):
        sec, nsec = divmod(k * 10_000_000, 1_000_000_000)
        assert dec(enc.pack(sec, nsec, (float(k), k * 0.5, -k))) == (sec, nsec, k, k * 0.5, -k)
    assert dec.slow == 1

    odom = cdr.OdometryEncoder('world', 'leader/base_link')
    dec = _Counting(cdr.odometry_decoder())
    for k in range(50):
        got = dec(odom.pack(k, 1000 * k, k + 0.5, 2.0, 0.0, 1.0, 0.1 * k, 0.0, -0.2))
        assert (got[0], got[1], got[2], got[9], got[14]) == (k, 1000 * k, k + 0.5, 0.1 * k,
                                                             -0.2)
    assert dec.slow == 1


def test_prefix_decoder_reparses_when_the_layout_changes():
    dec = _Counting(cdr.joint_state_position_decoder())
    a = cdr.JointStateEncoder(('step', 'x')).pack(1, 0, (1.0, 2.0))
    b = cdr.JointStateEncoder(('step', 'x', 'longer_name')).pack(2, 0, (3.0, 4.0, 5.0))
    c = cdr.JointStateEncoder(('step', 'x'), frame_id='other').pack(3, 0, (6.0, 7.0))
    assert dec(a) == (1, 0, 1.0, 2.0)
    assert dec(b) == (2, 0, 3.0, 4.0, 5.0)
    assert dec(c) == (3, 0, 6.0, 7.0)
    assert dec(a) == (1, 0, 1.0, 2.0)
    assert dec.slow == 4


def test_decoders_read_big_endian_and_never_cache_it():
    """A big-endian JointState (another DDS vendor may send one) decodes field by field."""
    import struct

    names = ('step', 'x')
    body = bytearray(b'\x00\x00\x00\x00')          # CDR_BE
    body += struct.pack('>iI', 5, 20)
    body += struct.pack('>I', 1) + b'\x00' + b'\x00' * 3    # frame_id '' (+ pad)
    body += struct.pack('>I', len(names))
    for n in names:
        s = n.encode() + b'\x00'
        body += struct.pack('>I', len(s)) + s
        body += b'\x00' * (-(len(body) - 4) % 4)
    body += struct.pack('>I', 2)
    body += b'\x00' * (-(len(body) - 4) % 8)
    body += struct.pack('>2d', 9.0, -1.5) + struct.pack('>II', 0, 0)
    dec = _Counting(cdr.joint_state_position_decoder())
    little = cdr.JointStateEncoder(names).pack(5, 20, (9.0, -1.5))
    assert dec(little) == (5, 20, 9.0, -1.5)
    assert dec(bytes(body)) == (5, 20, 9.0, -1.5)
    assert dec(bytes(body)) == (5, 20, 9.0, -1.5)
    assert dec.slow == 3
    assert dec(little) == (5, 20, 9.0, -1.5) and dec.slow == 3
