"""CDR (XCDR1, little endian) of the few standard messages the graph sends, by ``struct``.

The nodes publish serialized bytes (``Publisher.publish(bytes)``) and take raw
subscriptions, because building and reading nested rclpy message objects costs far more
than the maths of a step (an Odometry: ~11 us to serialize from Python, ~38 us to turn
back into Python objects; packing it here: ~1 us). The bytes deserialize
with ``rclpy.serialization`` to exactly the standard message (tested in test_cdr; they
differ from rclpy's own serialization only in padding, which rclpy leaves
uninitialised), so any ROS 2 tool reads them as usual. No rclpy import.

Encoders take the step stamp as (sec, nanosec) and the values; constant parts (frame ids,
names) are laid out once per encoder. Decoders accept either endianness and any string
lengths.
"""
from __future__ import annotations

import struct

ENCAPSULATION_LE = b'\x00\x01\x00\x00'


class _Layout:
    """Build the constant byte runs of a message with CDR alignment (relative to byte 4)."""

    def __init__(self, pos: int = 0) -> None:
        self.pos = pos          # relative to the end of the encapsulation header
        self.out = bytearray()

    def align(self, n: int) -> None:
        r = self.pos % n
        if r:
            self.out += b'\x00' * (n - r)
            self.pos += n - r

    def u32(self, v: int) -> None:
        self.align(4)
        self.out += struct.pack('<I', v)
        self.pos += 4

    def string(self, s: str) -> None:
        b = s.encode() + b'\x00'
        self.u32(len(b))
        self.out += b
        self.pos += len(b)

    def take(self) -> bytes:
        b = bytes(self.out)
        self.out = bytearray()
        return b


_STAMP = struct.Struct('<4siI')


class Encoder:
    """Base: ``ENC + stamp + const + dynamic``; subclasses define :meth:`pack`."""

    def _stamp(self, sec: int, nsec: int) -> bytes:
        return _STAMP.pack(ENCAPSULATION_LE, sec, nsec)


class OdometryEncoder(Encoder):
    """nav_msgs/Odometry: pose (x, y, yaw quaternion), body twist (u, v, r), zero covariance."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        lay = _Layout(8)
        lay.string(frame_id)
        lay.string(child_frame_id)
        lay.align(8)
        self.const = lay.take()
        self.body = struct.Struct('<7d288x6d288x')

    def pack(self, sec, nsec, x, y, qz, qw, u, v, r) -> bytes:
        return b''.join((self._stamp(sec, nsec), self.const,
                         self.body.pack(x, y, 0.0, 0.0, 0.0, qz, qw, u, v, 0.0, 0.0, 0.0, r)))


class PoseStampedEncoder(Encoder):
    def __init__(self, frame_id: str) -> None:
        lay = _Layout(8)
        lay.string(frame_id)
        lay.align(8)
        self.const = lay.take()
        self.body = struct.Struct('<7d')

    def pack(self, sec, nsec, x, y, qz, qw) -> bytes:
        return b''.join((self._stamp(sec, nsec), self.const,
                         self.body.pack(x, y, 0.0, 0.0, 0.0, qz, qw)))


class Vector6StampedEncoder(Encoder):
    """geometry_msgs/WrenchStamped or TwistStamped: header + 6 doubles."""

    def __init__(self, frame_id: str) -> None:
        lay = _Layout(8)
        lay.string(frame_id)
        lay.align(8)
        self.const = lay.take()
        self.body = struct.Struct('<6d')

    def pack(self, sec, nsec, a, b, c, d, e, f) -> bytes:
        return b''.join((self._stamp(sec, nsec), self.const, self.body.pack(a, b, c, d, e, f)))


class ClockEncoder(Encoder):
    def pack(self, sec, nsec) -> bytes:
        return self._stamp(sec, nsec)


class JointStateEncoder(Encoder):
    """sensor_msgs/JointState with constant ``name`` and ``position`` only."""

    def __init__(self, names, frame_id: str = '') -> None:
        lay = _Layout(8)
        lay.string(frame_id)
        lay.u32(len(names))
        for n in names:
            lay.string(n)
        lay.u32(len(names))
        lay.align(8)
        self.const = lay.take()
        self.n = len(names)
        # after n doubles the position is 8-aligned: velocity and effort counts (0, 0)
        self.body = struct.Struct(f'<{self.n}dII')

    def pack(self, sec, nsec, values) -> bytes:
        return b''.join((self._stamp(sec, nsec), self.const, self.body.pack(*values, 0, 0)))


class ReferenceEncoder(Encoder):
    """trajectory_msgs/MultiDOFJointTrajectory with one joint and one point:
    transform (x, y, yaw quaternion), velocity (u, v, r), acceleration (udot, vdot, rdot)."""

    def __init__(self, joint: str, frame_id: str = 'world') -> None:
        lay = _Layout(8)
        lay.string(frame_id)
        lay.u32(1)
        lay.string(joint)
        lay.u32(1)        # points
        lay.u32(1)        # transforms
        lay.align(8)
        self.const = lay.take()
        # transform (7 d), velocities count (u32 at an 8-aligned pos: no pad), pad to 8,
        # twist (6 d), accelerations count, pad, twist (6 d), time_from_start (i, I)
        self.body = struct.Struct('<7dI4x6dI4x6diI')

    def pack(self, sec, nsec, x, y, qz, qw, u, v, r, udot, vdot, rdot) -> bytes:
        return b''.join((self._stamp(sec, nsec), self.const, self.body.pack(
            x, y, 0.0, 0.0, 0.0, qz, qw, 1, u, v, 0.0, 0.0, 0.0, r,
            1, udot, vdot, 0.0, 0.0, 0.0, rdot, 0, 0)))


# -- decoding ---------------------------------------------------------------------------
class Reader:
    """Sequential XCDR1 reader (alignment relative to the byte after the header)."""

    __slots__ = ('data', 'pos', 'e')

    def __init__(self, data) -> None:
        self.data = data
        self.e = '<' if data[1] & 1 else '>'
        self.pos = 4

    def align(self, n: int) -> None:
        r = (self.pos - 4) % n
        if r:
            self.pos += n - r

    def u32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from(self.e + 'I', self.data, self.pos)
        self.pos += 4
        return v

    def header(self) -> tuple[int, int]:
        """(sec, nanosec) of a leading std_msgs/Header; skips its frame_id."""
        sec, nsec = struct.unpack_from(self.e + 'iI', self.data, 4)
        self.pos = 12
        n = self.u32()
        self.pos += n
        return sec, nsec

    def skip_string(self) -> None:
        n = self.u32()
        self.pos += n

    def doubles(self, n: int) -> tuple:
        self.align(8)
        v = struct.unpack_from(f'{self.e}{n}d', self.data, self.pos)
        self.pos += 8 * n
        return v

    def double_seq(self) -> tuple:
        n = self.u32()
        return self.doubles(n) if n else ()


def stamp_ns(data) -> int:
    """Header stamp (or Clock) of a serialized message, ns."""
    sec, nsec = struct.unpack_from(('<' if data[1] & 1 else '>') + 'iI', data, 4)
    return sec * 1_000_000_000 + nsec


def decode_odometry(data):
    """-> (sec, nsec, x, y, qz, qw, u, v, r)."""
    c = Reader(data)
    sec, nsec = c.header()
    c.skip_string()
    px, py, _pz, _qx, _qy, qz, qw = c.doubles(7)
    c.doubles(36)
    u, v, _lz, _ax, _ay, r = c.doubles(6)
    return sec, nsec, px, py, qz, qw, u, v, r


def decode_pose_stamped(data):
    """-> (sec, nsec, x, y, qz, qw)."""
    c = Reader(data)
    sec, nsec = c.header()
    px, py, _pz, _qx, _qy, qz, qw = c.doubles(7)
    return sec, nsec, px, py, qz, qw


def decode_vector6_stamped(data):
    """WrenchStamped / TwistStamped -> (sec, nsec, a, b, c, d, e, f)."""
    c = Reader(data)
    sec, nsec = c.header()
    return (sec, nsec, *c.doubles(6))


def decode_joint_state_position(data):
    """-> (sec, nsec, position tuple)."""
    c = Reader(data)
    sec, nsec = c.header()
    for _ in range(c.u32()):
        c.skip_string()
    return sec, nsec, c.double_seq()


def decode_reference(data):
    """First point of a MultiDOFJointTrajectory ->
    (sec, nsec, x, y, qz, qw, u, v, r, udot, vdot, rdot)."""
    c = Reader(data)
    sec, nsec = c.header()
    for _ in range(c.u32()):
        c.skip_string()
    if c.u32() < 1:
        raise ValueError('MultiDOFJointTrajectory without points')
    if c.u32() < 1:
        raise ValueError('trajectory point without transforms')
    x, y, _z, _qx, _qy, qz, qw = c.doubles(7)   # the first joint's transform
    if c.u32() < 1:
        raise ValueError('trajectory point without velocities')
    u, v, _vz, _wx, _wy, r = c.doubles(6)
    if c.u32() < 1:
        raise ValueError('trajectory point without accelerations')
    udot, vdot, _az, _bx, _by, rdot = c.doubles(6)
    return sec, nsec, x, y, qz, qw, u, v, r, udot, vdot, rdot


# -- fast decoders for a topic whose constant prefix repeats ------------------------------
_STAMP_LE = struct.Struct('<iI')


class PrefixDecoder:
    """Decoder for one topic: the first message is parsed field by field; after that, when
    the bytes between the stamp and the body (frame ids, names, counts) are the same as
    before, the body is unpacked at the known offset in one ``struct`` call.

    ``locate(reader)`` moves a :class:`Reader` positioned after the header to the start of
    the body; ``body(reader)`` returns the body format (after ``<``/``>``).
    Returns ``(sec, nsec, *body values)``.
    """

    def __init__(self, locate, body_format) -> None:
        self.locate = locate
        self.body_format = body_format
        self.off = None
        self.prefix = None
        self.body = None

    def __call__(self, data):
        off = self.off
        # bytes 4..11 are the stamp, which changes every message; the prefix starts after
        if off is not None and data[12:off] == self.prefix and data[1] == 1:
            return _STAMP_LE.unpack_from(data, 4) + self.body.unpack_from(data, off)
        r = Reader(data)
        sec, nsec = r.header()
        self.locate(r)
        st = struct.Struct(r.e + self.body_format(r))
        if r.e == '<':
            self.off, self.prefix, self.body = r.pos, bytes(data[12:r.pos]), st
        return (sec, nsec) + st.unpack_from(data, r.pos)


def _align8(r: Reader) -> None:
    r.align(8)


def _odom_locate(r: Reader) -> None:
    r.skip_string()
    r.align(8)


def odometry_decoder() -> PrefixDecoder:
    """-> (sec, nsec, x, y, z, qx, qy, qz, qw, u, v, w, p, q, r)."""
    return PrefixDecoder(_odom_locate, lambda r: '7d288x6d')


def pose_stamped_decoder() -> PrefixDecoder:
    """-> (sec, nsec, x, y, z, qx, qy, qz, qw)."""
    return PrefixDecoder(_align8, lambda r: '7d')


def vector6_stamped_decoder() -> PrefixDecoder:
    """WrenchStamped / TwistStamped -> (sec, nsec, a, b, c, d, e, f)."""
    return PrefixDecoder(_align8, lambda r: '6d')


def joint_state_position_decoder() -> PrefixDecoder:
    """JointState -> (sec, nsec, *position)."""
    def locate(r):
        for _ in range(r.u32()):
            r.skip_string()
        n = r.u32()
        locate.n = n
        r.align(8)
    return PrefixDecoder(locate, lambda r: f'{locate.n}d')


def reference_decoder() -> PrefixDecoder:
    """MultiDOFJointTrajectory (one joint, one point) ->
    (sec, nsec, x, y, z, qx, qy, qz, qw, n_vel, u, v, w, p, q, r, n_acc, udot, vdot, ..., rdot)."""
    def locate(r):
        for _ in range(r.u32()):
            r.skip_string()
        if r.u32() != 1 or r.u32() != 1:
            raise ValueError('reference: expected one point with one transform')
        r.align(8)
    return PrefixDecoder(locate, lambda r: '7dI4x6dI4x6d')
