"""CDR (XCDR1) of the standard messages the graph sends, laid out by rosbags' typestore.

The nodes publish serialized bytes and take raw subscriptions. The graph sends ~20 messages
a step and reads ~40 at ~1 ms of wall time a step, so the typestore on every message would
cost it dearly (``bench/bench_cdr.py``, us per message, one run, load ~9 on 2 cores):

    =======================  ========  =========  ========  ===========
    message                  our pack  serialize  our read  deserialize
    =======================  ========  =========  ========  ===========
    Odometry                 0.18      5.72       0.37      9.34
    PoseStamped              0.14      2.71       0.34      4.53
    WrenchStamped            0.14      2.67       0.30      4.03
    Clock (read: stamp_ns)   0.10      1.03       0.17      1.24
    JointState (15 names)    0.40      13.15      0.44      15.14
    MultiDOFJointTrajectory  0.20      7.01       0.59      13.39
    =======================  ========  =========  ========  ===========

So a codec asks the typestore only for the layout (once; the typestore itself costs a
process ~0.2 s): it serializes a message with each variable field (stamp, doubles) set to a
distinct sentinel, and where the sentinels land gives one ``struct`` format for the whole
message (a sequence's count: the first byte that changes with one element more). Encoding
is then one ``struct`` call, the same bytes as the hand-written layouts this replaced;
decoding too, for a little-endian message of the cached length, bytes between the stamp and
the next field (frame ids, names, counts) and counts read. Any other message is parsed by
the typestore and, if little-endian, teaches its layout. Fields are named by paths.
"""
from __future__ import annotations

import struct
from functools import lru_cache, partial
from operator import itemgetter

import numpy as np
from rosbags.interfaces import Nodetype

from auv_sim.bags.typestore import typestore

ODOM, POSE, WRENCH = ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseStamped',
                      'geometry_msgs/msg/WrenchStamped')   # TwistStamped: the same layout
CLOCK, JOINTS = 'rosgraph_msgs/msg/Clock', 'sensor_msgs/msg/JointState'
REF = 'trajectory_msgs/msg/MultiDOFJointTrajectory'


def _paths(spec: str) -> tuple:
    """``'a.{x,y} b'`` -> ``('a.x', 'a.y', 'b')``."""
    out = []
    for word in spec.split():
        head, brace, names = word.partition('{')
        out += [head + n for n in names.rstrip('}').split(',')] if brace else [word]
    return tuple(out)


STAMP = 'header.stamp.{sec,nanosec} '
ODOM_PACK = _paths(STAMP + 'pose.pose.position.{x,y} pose.pose.orientation.{z,w} '
                   'twist.twist.linear.{x,y} twist.twist.angular.z')
ODOM_ALL = _paths(STAMP + 'pose.pose.position.{x,y,z} pose.pose.orientation.{x,y,z,w} '
                  'twist.twist.linear.{x,y,z} twist.twist.angular.{x,y,z}')
POSE_PACK = _paths(STAMP + 'pose.position.{x,y} pose.orientation.{z,w}')
WRENCH_PACK = _paths(STAMP + 'wrench.force.{x,y,z} wrench.torque.{x,y,z}')
REF_PACK = _paths(STAMP + 'points.0.transforms.0.translation.{x,y} '
                  'points.0.transforms.0.rotation.{z,w} '
                  'points.0.velocities.0.linear.{x,y} points.0.velocities.0.angular.z '
                  'points.0.accelerations.0.linear.{x,y} points.0.accelerations.0.angular.z')
REF_ALL = _paths(STAMP + 'points.0.transforms.0.translation.{x,y,z} '
                 'points.0.transforms.0.rotation.{x,y,z,w} points.0.velocities '
                 'points.0.velocities.0.linear.{x,y,z} points.0.velocities.0.angular.{x,y,z} '
                 'points.0.accelerations points.0.accelerations.0.linear.{x,y,z} '
                 'points.0.accelerations.0.angular.{x,y,z}')


def _positions(msg) -> tuple:
    """The stamp and every position of a JointState."""
    return _paths(STAMP) + tuple(f'position.{i}' for i in range(len(msg.position)))


def _at(msg, path: str, *value):
    """The field at ``path`` of ``msg``, set to ``value`` first if one is given."""
    *head, key = path.split('.')
    for k in head:
        msg = msg[int(k)] if k.isdigit() else getattr(msg, k)
    if value and key.isdigit():
        msg[int(key)] = value[0]
    elif value:
        setattr(msg, key, value[0])
    return msg[int(key)] if key.isdigit() else getattr(msg, key)


def _new(typename: str, given=()):
    """A typestore message: the ``given`` {path: value}, other numbers 0, sequences empty."""
    store = typestore()

    def zero(kind, arg):
        if kind == Nodetype.NAME:
            return _new(arg)
        if kind == Nodetype.BASE:
            return '' if arg[0] == 'string' else 0
        (ekind, earg), n = arg                 # an ARRAY of n, or a SEQUENCE
        n *= kind == Nodetype.ARRAY
        base = ekind == Nodetype.BASE and earg[0] != 'string'
        return np.zeros(n, earg[0]) if base else [zero(ekind, earg) for _ in range(n)]
    msg = store.types[typename](*(zero(*desc) for _, desc in store.fielddefs[typename][1]))
    for path, value in dict(given).items():
        _at(msg, path, value)
    return msg


@lru_cache(maxsize=None)
def _codes(typename: str, paths: tuple) -> tuple:
    """(struct code, is a sequence's count) of each field at ``paths``, from the typestore."""
    store, out = typestore(), []
    for path in paths:
        desc = (Nodetype.NAME, typename)
        for key in path.split('.'):
            desc = desc[1][0] if key.isdigit() else dict(store.fielddefs[desc[1]][1])[key]
        count = desc[0] == Nodetype.SEQUENCE
        out.append(('I' if count else np.dtype(desc[1][0]).char, count))
    return tuple(out)


def _layout(msg, typename: str, paths):
    """(LE CDR of ``msg`` with its fields at ``paths`` set to sentinels, [(offset, struct
    code)] of those fields), or None if one is not found once, in order. Changes ``msg``."""
    store, todo, fields = typestore(), [], []
    for k, (path, (code, count)) in enumerate(zip(paths, _codes(typename, tuple(paths)))):
        tag = bytes((k % 256, 0xA5, 0x5A, 0xC3, 0x96, 0x69, 0xF1, 0x3C))[:struct.calcsize(code)]
        if not count:
            _at(msg, path, struct.unpack('<' + code, tag)[0])
        todo.append((path, code, not count and tag))
    raw = bytes(store.serialize_cdr(msg, typename, little_endian=True))
    for path, code, tag in todo:
        if tag:
            off = raw.find(tag) if raw.count(tag) == 1 else -1
        else:
            seq = _at(msg, path)
            _at(msg, path, np.append(seq, seq[:1]) if isinstance(seq, np.ndarray)
                else seq + seq[:1])
            more = bytes(store.serialize_cdr(msg, typename, little_endian=True))
            _at(msg, path, seq)
            off = next((i for i, (a, b) in enumerate(zip(raw, more)) if a != b), -1)
        if off < (fields[-1][0] + struct.calcsize(fields[-1][1]) if fields else 4):
            return None
        fields.append((off, code))
    return raw, fields


def _format(raw: bytes, fields, consts=None) -> tuple[str, list]:
    """struct format of ``fields`` [(offset, code)] of ``raw``, the bytes between as padding
    or, given a list ``consts``, those not all zero as ``s`` fields appended to it; and the
    names of its arguments in order: ``c<i>`` (consts[i]), ``v<k>`` (field k)."""
    fmt, names, pos = '<', [], 0
    for k, (off, code) in enumerate(fields):
        gap = raw[pos:off]
        if consts is not None and gap.strip(b'\0'):
            fmt += f'{len(gap)}s'
            names.append(f'c{len(consts)}')
            consts.append(gap)
        elif gap:
            fmt += f'{len(gap)}x'
        fmt, names, pos = fmt + code, names + [f'v{k}'] * bool(code), off + struct.calcsize(code)
    return fmt, names


class Encoder:
    """``pack(*values)``: CDR of the message ``_new(typename, given)`` with its fields at
    ``paths`` (or ``paths(msg)``; in byte order) set to ``values``, by one ``struct`` call."""

    def __init__(self, typename: str, paths, given=()) -> None:
        msg = _new(typename, given)
        paths = paths(msg) if callable(paths) else paths
        layout = _layout(msg, typename, paths)
        if layout is None:
            raise ValueError(f'{typename}: fields {paths} not found in byte order')
        consts = []
        fmt, names = _format(layout[0], [*layout[1], (len(layout[0]), '')], consts)
        # the constant runs as globals of the call: half the time of building a tuple
        self.pack = eval(f'lambda {", ".join(f"v{k}" for k in range(len(paths)))}: '  # noqa: S307
                         f'pk({", ".join(names)})', {'pk': struct.Struct(fmt).pack,
                                                     **{f'c{i}': c for i, c in enumerate(consts)}})


class OdometryEncoder(Encoder):
    """nav_msgs/Odometry: ``pack(sec, nsec, x, y, qz, qw, u, v, r)``, the rest zero."""
    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        super().__init__(ODOM, ODOM_PACK, {'header.frame_id': frame_id,
                                           'child_frame_id': child_frame_id})


class PoseStampedEncoder(Encoder):
    """geometry_msgs/PoseStamped: ``pack(sec, nsec, x, y, qz, qw)``."""
    def __init__(self, frame_id: str) -> None:
        super().__init__(POSE, POSE_PACK, {'header.frame_id': frame_id})


class Vector6StampedEncoder(Encoder):
    """geometry_msgs/WrenchStamped (TwistStamped's layout): ``pack(sec, nsec, *6 values)``."""
    def __init__(self, frame_id: str) -> None:
        super().__init__(WRENCH, WRENCH_PACK, {'header.frame_id': frame_id})


class ClockEncoder(Encoder):
    """rosgraph_msgs/Clock: ``pack(sec, nsec)``."""
    def __init__(self) -> None:
        super().__init__(CLOCK, ('clock.sec', 'clock.nanosec'))


class JointStateEncoder(Encoder):
    """sensor_msgs/JointState of ``names`` and positions: ``pack(sec, nsec, positions)``."""
    def __init__(self, names, frame_id: str = '') -> None:
        super().__init__(JOINTS, _positions, {
            'header.frame_id': frame_id, 'name': list(names), 'position': np.zeros(len(names))})
        pack = self.pack
        self.pack = lambda sec, nsec, values: pack(sec, nsec, *values)


class ReferenceEncoder(Encoder):
    """trajectory_msgs/MultiDOFJointTrajectory, one joint and point: ``pack(sec, nsec, x, y, qz,
    qw, u, v, r, udot, vdot, rdot)`` (transform, velocity, acceleration), the rest zero."""
    def __init__(self, joint: str, frame_id: str = 'world') -> None:
        point = _new(REF + 'Point', {'transforms': [_new('geometry_msgs/msg/Transform')],
                                     'velocities': [_new('geometry_msgs/msg/Twist')],
                                     'accelerations': [_new('geometry_msgs/msg/Twist')]})
        super().__init__(REF, REF_PACK, {'header.frame_id': frame_id, 'joint_names': [joint],
                                         'points': [point]})


def stamp_ns(data) -> int:
    """Header stamp (or Clock) of a serialized message, ns."""
    sec, nsec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec


class PrefixDecoder:
    """One topic's ``typename`` messages -> the values at ``paths`` (or ``paths(msg)``; stamp
    first; a sequence's path gives its length). ``locate(data)`` is the slow parse, by the
    typestore: it sets ``values`` and, from a little-endian message whose sentinel CDR has its
    length, caches the layout for the one-``struct`` reads."""

    def __init__(self, typename: str, paths) -> None:
        self.typename, self.paths, self.values = typename, paths, ()
        self.raw, self.spurious, self.misses = None, 0, 0
        #: (length, end of the prefix, prefix, struct, counts getter, counts) of the layout
        self.cache = (None, 0, None, None, None, None)

    def __call__(self, data):
        size, hi, prefix, body, counts, counted = self.cache
        if len(data) == size and data[1] == 1 and data[12:hi] == prefix:
            values = body.unpack_from(data)
            # counts after the prefix move what follows (same length: 2+1 vs 1+2 elements)
            if counts is None or counts(values) == counted:
                return values
        self.locate(data)
        return self.values

    def locate(self, data) -> None:
        store, d = typestore(), typestore().get_msgdef(self.typename)
        if len(data) < 4 or data[0] or data[1] > 1:
            raise ValueError(f'{self.typename}: not plain CDR (header {bytes(data[:4])!r})')
        # not store.deserialize_cdr: it refuses the trailing bytes rclpy leaves after some
        # messages. A copy of the bytes: the arrays of the message must take the sentinels.
        deserialize = d.deserialize_cdr_le if data[1] else d.deserialize_cdr_be
        msg = deserialize(memoryview(bytearray(data))[4:], 0, d.cls, store)[0]
        paths, values = self.paths(msg) if callable(self.paths) else self.paths, []
        for path in paths:
            try:
                values.append(_at(msg, path))
            except (IndexError, AttributeError) as err:
                raise ValueError(f'{self.typename} without {path} ({err})') from err
        counts = [i for i, v in enumerate(values) if isinstance(v, (list, np.ndarray))]
        self.values = tuple(len(v) if i in counts else v for i, v in enumerate(values))
        # a layout learnt again, unchanged: its padding differed (rclpy leaves padding
        # uninitialised); if that goes on, learn only every 64th slow parse
        self.misses += 1
        learn = data[1] and (self.spurious < 3 or self.misses % 64 == 0)
        raw, fields = (_layout(msg, self.typename, paths) if learn else None) or (b'', ())
        if len(raw) == len(data):
            self.spurious, self.raw = self.spurious + 1 if raw == self.raw else 0, raw
            body = struct.Struct(_format(raw, fields)[0])
            hi = fields[2][0] if len(fields) > 2 else len(data)
            self.values, getter = body.unpack_from(data), itemgetter(*counts) if counts else None
            self.cache = (len(data), hi, bytes(data[12:hi]), body, getter,
                          getter and getter(self.values))


#: -> (sec, nsec, x, y, z, qx, qy, qz, qw, u, v, w, p, q, r)
odometry_decoder = partial(PrefixDecoder, ODOM, ODOM_ALL)
#: -> (sec, nsec, x, y, z, qx, qy, qz, qw)
pose_stamped_decoder = partial(PrefixDecoder, POSE, _paths(
    STAMP + 'pose.position.{x,y,z} pose.orientation.{x,y,z,w}'))
#: WrenchStamped / TwistStamped -> (sec, nsec, a, b, c, d, e, f)
vector6_stamped_decoder = partial(PrefixDecoder, WRENCH, WRENCH_PACK)
#: JointState -> (sec, nsec, ``*position``)
joint_state_position_decoder = partial(PrefixDecoder, JOINTS, _positions)
#: MultiDOFJointTrajectory, first point -> (sec, nsec, x, y, z, qx, qy, qz, qw, n_vel, u, v,
#: w, p, q, r, n_acc, udot, vdot, wdot, pdot, qdot, rdot)
reference_decoder = partial(PrefixDecoder, REF, REF_ALL)
# For whole bags, read topic by topic: a layout is learnt once a topic.
#: -> (sec, nsec, x, y, qz, qw, u, v, r)
decode_odometry = PrefixDecoder(ODOM, ODOM_PACK).__call__
#: -> (sec, nsec, x, y, qz, qw)
decode_pose_stamped = PrefixDecoder(POSE, POSE_PACK).__call__
#: WrenchStamped / TwistStamped -> (sec, nsec, a, b, c, d, e, f)
decode_vector6_stamped = PrefixDecoder(WRENCH, WRENCH_PACK).__call__
#: -> (sec, nsec, x, y, qz, qw, u, v, r, udot, vdot, rdot) of the first point
decode_reference = PrefixDecoder(REF, REF_PACK).__call__
_JOINTS = PrefixDecoder(JOINTS, _positions)


def decode_joint_state_position(data):
    """-> (sec, nsec, position tuple)."""
    sec, nsec, *position = _JOINTS(data)
    return sec, nsec, tuple(position)
