"""auv_sim.bags.cdr against rclpy's own serialization, and the decoders' fast path."""
from __future__ import annotations

import math

import pytest

from auv_sim.bags import cdr

serialization = pytest.importorskip('rclpy.serialization')

from geometry_msgs.msg import PoseStamped, Transform, Twist, TwistStamped, WrenchStamped  # noqa
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint  # noqa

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


def test_a_foreign_little_endian_layout_is_learnt_once_then_read_fast():
    """Odometry serialized by rclpy (another node's layout: other frame ids) is parsed by the
    typestore once; its layout, learnt from the sentinel CDR of that message, then serves every
    later message of the topic. Frame ids without padding after them: rclpy leaves padding
    uninitialised, which would make the cached bytes differ from message to message."""
    dec = _Counting(cdr.odometry_decoder())
    for k in range(40):
        odom = _odometry(k, 25_000_000 * k, 0.5 * k, -1.0, 0.6, 0.8, 0.1 * k, 0.2, -0.3,
                         frame='map', child='vehicle_1/b')   # 4 and 12 bytes with the NUL
        got = dec(serialization.serialize_message(odom))
        assert got == (k, 25_000_000 * k, 0.5 * k, -1.0, 0.0, 0.0, 0.0, 0.6, 0.8, 0.1 * k,
                       0.2, 0.0, 0.0, 0.0, -0.3)
    assert dec.slow == 1
    assert dec.decoder.cache[0] == len(serialization.serialize_message(odom))
    # the layout learnt from rclpy's message reads our encoder's (same frame ids) too
    ours = cdr.OdometryEncoder('map', 'vehicle_1/b').pack(7, 9, 1.0, 2.0, 0.0, 1.0, 3.0, 4.0, 5.0)
    assert dec(ours)[:3] == (7, 9, 1.0) and dec.slow == 1
    assert cdr.decode_odometry(ours) == (7, 9, 1.0, 2.0, 0.0, 1.0, 3.0, 4.0, 5.0)


def test_reference_decoder_follows_the_sequence_counts():
    """A point with two velocities (its own layout, the counts' places learnt by growing a
    sequence by one element) between standard ones: each decodes to its own fields."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp.sec, msg.joint_names = 4, ['follower_1']
    point = MultiDOFJointTrajectoryPoint()
    point.transforms = [Transform()]
    point.transforms[0].translation.x, point.transforms[0].rotation.w = 3.0, 1.0
    point.velocities = [Twist(), Twist()]
    point.velocities[0].linear.x, point.velocities[1].linear.x = 0.5, 9.0
    point.accelerations = [Twist()]
    point.accelerations[0].angular.z = -2.0
    msg.points = [point]
    two = serialization.serialize_message(msg)
    ours = cdr.ReferenceEncoder('follower_1', 'world').pack(5, 0, 1.0, 2.0, 0.0, 1.0, 0.25,
                                                            0.0, 0.0, 0.125, 0.0, 0.0)
    dec = _Counting(cdr.reference_decoder())
    for data in (two, two, ours, ours, two):
        got = dec(data)
        if data is two:
            assert got == (4, 0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2, 0.5, 0.0, 0.0, 0.0,
                           0.0, 0.0, 1, 0.0, 0.0, 0.0, 0.0, 0.0, -2.0)
        else:
            assert (got[:3], got[9:11], got[16:18]) == ((5, 0, 1.0), (1, 0.25), (1, 0.125))
    assert dec.slow == 3    # each layout is learnt once, the second message is read fast


def test_reference_decoder_without_a_velocity_says_so():
    msg = MultiDOFJointTrajectory()
    msg.joint_names = ['follower_1']
    point = MultiDOFJointTrajectoryPoint()
    point.transforms = [Transform()]
    msg.points = [point]
    with pytest.raises(ValueError, match=r'Trajectory without points\.0\.velocities\.0'):
        cdr.reference_decoder()(serialization.serialize_message(msg))
    with pytest.raises(ValueError, match='not plain CDR'):
        cdr.odometry_decoder()(b'\x00\x03\x00\x00' + bytes(704))


def test_vector6_encoder_is_a_twist_stamped_too():
    twist = TwistStamped()
    twist.header.stamp.sec, twist.header.frame_id = 8, 'leader/base_link'
    twist.twist.linear.x, twist.twist.linear.y, twist.twist.angular.z = 0.5, -0.25, 0.125
    data = cdr.Vector6StampedEncoder('leader/base_link').pack(8, 0, 0.5, -0.25, 0, 0, 0, 0.125)
    _same(data, twist)
    assert cdr.decode_vector6_stamped(serialization.serialize_message(twist)) == (
        8, 0, 0.5, -0.25, 0.0, 0.0, 0.0, 0.125)


def test_reference_decoder_checks_the_counts_of_a_cached_layout():
    """Two velocities and one acceleration, then one and two: the same length and the same
    bytes before the transform, but the acceleration elsewhere. (Frame id and joint name
    leave no padding before the transform: rclpy leaves padding uninitialised.)"""
    def reference(n_vel, n_acc):
        msg = MultiDOFJointTrajectory()
        msg.header.frame_id, msg.joint_names = 'map', ['vehicle']
        point = MultiDOFJointTrajectoryPoint()
        point.transforms = [Transform()]
        point.velocities = [Twist() for _ in range(n_vel)]
        point.accelerations = [Twist() for _ in range(n_acc)]
        point.velocities[0].linear.x = float(n_vel)
        point.accelerations[0].angular.z = 10.0 * n_acc
        msg.points = [point]
        return serialization.serialize_message(msg)

    a, b = reference(2, 1), reference(1, 2)
    dec = _Counting(cdr.reference_decoder())
    dec(a)
    size, hi, prefix = dec.decoder.cache[:3]
    assert (len(b), b[12:hi]) == (size, prefix)     # what the cached layout compares
    for data, n_vel, n_acc in ((a, 2, 1), (b, 1, 2), (b, 1, 2), (a, 2, 1)):
        got = dec(data)
        assert (got[9], got[10], got[16], got[22]) == (n_vel, n_vel, n_acc, 10.0 * n_acc)
    assert dec.slow == 3


def test_a_layout_whose_padding_changes_every_message_is_learnt_only_now_and_then(
        monkeypatch):
    """rclpy leaves padding uninitialised: a publisher may send other padding bytes each
    time. Each message then misses the cache (its bytes differ) but would teach the same
    layout; after three such, the decoder learns only every 64th slow parse."""
    data = bytearray(cdr.OdometryEncoder('world', 'leader/base_link').pack(
        1, 2, 3.0, 4.0, 0.0, 1.0, 5.0, 6.0, 7.0))
    pad = 16 + len('world\0')                   # the 2 bytes before child_frame_id's length
    assert data[pad:pad + 2] == b'\0\0'
    learnt = []
    layout = cdr._layout
    monkeypatch.setattr(cdr, '_layout', lambda *a: learnt.append(1) or layout(*a))
    dec = _Counting(cdr.odometry_decoder())
    for k in range(200):
        data[pad:pad + 2] = k.to_bytes(2, 'little')
        assert dec(bytes(data))[:3] == (1, 2, 3.0)
    assert dec.slow == 200 and len(learnt) == 1 + 3 + 3     # messages 1-4, 64, 128, 192
    data[pad:pad + 2] = (191).to_bytes(2, 'little')         # the 192nd, the last learnt
    assert dec(bytes(data))[:3] == (1, 2, 3.0) and dec.slow == 200
