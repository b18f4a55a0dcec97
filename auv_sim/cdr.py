"""CDR (XCDR1) of the standard messages the graph sends, laid out by rosbags' typestore.

The nodes publish serialized bytes and take raw subscriptions: building and reading nested
message objects costs more than the maths of a step. The typestore alone would too
(bench/bench_cdr.py, us per message, one run on this 2-core machine):

    ============  ==========  ==========  ===========  ===========
    message       encode fast  typestore  decode fast  typestore
    ============  ==========  ==========  ===========  ===========
    FIGURES
    ============  ==========  ==========  ===========  ===========

and the graph sends ~20 messages a step and reads ~40 at ~1 ms of wall time a step. So each
codec asks the typestore once for the layout: it serializes a template message with every
variable field (stamp, the doubles) set to a distinct sentinel, and the sentinels' places
give one ``struct`` format for the whole message (a sequence count: the first byte that
changes when the sequence grows). Encoding is then one ``struct`` call; decoding is one when
a little-endian message has the cached length and the cached constant bytes between the
stamp and the next field (frame ids, names, counts); any other message is parsed by the
typestore and, if little-endian, teaches the layout. No rclpy import.
"""
from __future__ import annotations

import struct

import numpy as np
from rosbags.interfaces import Nodetype

ODOM, POSE, WRENCH, CLOCK = ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseStamped',
                             'geometry_msgs/msg/WrenchStamped', 'rosgraph_msgs/msg/Clock')
JOINTS, REF = 'sensor_msgs/msg/JointState', 'trajectory_msgs/msg/MultiDOFJointTrajectory'
STAMP = ('header.stamp.sec', 'header.stamp.nanosec')


def _f(base: str, names: str) -> tuple:
    return tuple(f'{base}.{n}' for n in names)


_P, _T = 'points.0.', 'points.0.transforms.0.'
#: Field paths (``a.b``; ``0`` indexes a sequence) the encoders take, in byte order.
ODOM_PACK = (STAMP + _f('pose.pose.position', 'xy') + _f('pose.pose.orientation', 'zw')
             + _f('twist.twist.linear', 'xy') + ('twist.twist.angular.z',))
POSE_PACK = STAMP + _f('pose.position', 'xy') + _f('pose.orientation', 'zw')
WRENCH_PACK = STAMP + _f('wrench.force', 'xyz') + _f('wrench.torque', 'xyz')
REF_PACK = (STAMP + _f(_T + 'translation', 'xy') + _f(_T + 'rotation', 'zw')
            + sum((_f(f'{_P}{s}.0.linear', 'xy') + (f'{_P}{s}.0.angular.z',)
                   for s in ('velocities', 'accelerations')), ()))


def _store():
    from auv_sim.bag import typestore
    return typestore()


def _get(msg, path: str):
    for key in path.split('.'):
        msg = msg[int(key)] if key.isdigit() else getattr(msg, key)
    return msg


def _set(msg, path: str, value) -> None:
    head, _, key = path.rpartition('.')
    obj = _get(msg, head) if head else msg
    if isinstance(obj, np.ndarray) and not obj.flags.writeable:   # deserialized: a view
        obj = obj.copy()
        _set(msg, head, obj)
    if key.isdigit():
        obj[int(key)] = value
    else:
        setattr(obj, key, value)


def _new(typename: str, **given):
    """A typestore message with the ``given`` fields, the others zero or empty."""
    for name, (kind, arg) in _store().fielddefs[typename][1]:
        if name not in given and kind == Nodetype.NAME:
            given[name] = _new(arg)
        elif name not in given and kind == Nodetype.BASE:
            given[name] = '' if arg[0] == 'string' else 0
        elif name not in given:   # ARRAY (fixed length) or SEQUENCE (empty)
            (ekind, earg), n = arg
            n *= kind == Nodetype.ARRAY
            given[name] = (np.zeros(n, earg[0]) if ekind == Nodetype.BASE and earg[0] != 'string'
                           else [_new(earg) if ekind == Nodetype.NAME else '' for _ in range(n)])
    return _store().types[typename](**given)


def _layout(msg, typename: str, paths) -> tuple[bytes, list] | None:
    """(little-endian CDR of ``msg`` with each field at ``paths`` set to a sentinel,
    [(offset, struct code)] of those fields); None if one is not found once. Changes ``msg``."""
    store, fields, tags = _store(), [], []
    for k, path in enumerate(paths):
        desc = (Nodetype.NAME, typename)
        for key in path.split('.'):
            desc = desc[1][0] if key.isdigit() else dict(store.fielddefs[desc[1]][1])[key]
        code = 'I' if desc[0] == Nodetype.SEQUENCE else np.dtype(desc[1][0]).char
        tag = bytes((k % 256, 0xA5, 0x5A, 0xC3, 0x96, 0x69, 0xF1, 0x3C))[:struct.calcsize(code)]
        if desc[0] != Nodetype.SEQUENCE:
            _set(msg, path, struct.unpack('<' + code, tag)[0])
        tags.append((path, code, None if desc[0] == Nodetype.SEQUENCE else tag))
    raw = bytes(store.serialize_cdr(msg, typename, little_endian=True))
    for path, code, tag in tags:
        if tag is None:   # a count: the first byte that changes with one element more
            seq = _get(msg, path)
            _set(msg, path, np.concatenate([seq, seq[:1]]) if isinstance(seq, np.ndarray)
                 else [*seq, *seq[:1]])
            more = bytes(store.serialize_cdr(msg, typename, little_endian=True))
            _set(msg, path, seq)
            off = next((i for i, (a, b) in enumerate(zip(raw, more)) if a != b), -1)
        else:
            off = raw.find(tag) if raw.count(tag) == 1 else -1
        if off < 4 or (off - 4) % struct.calcsize(code):
            return None
        fields.append((off, code))
    return raw, fields


class Encoder:
    """``pack(*values)``: the CDR of the template ``msg`` with the fields at ``paths`` (in
    byte order) set to ``values``, by one ``struct`` call."""

    def __init__(self, msg, typename: str, paths) -> None:
        raw, fields = _layout(msg, typename, paths)
        fmt, consts, slots, pos = '<', [], [], 0   # slot: constant run i >= 0, value ~k < 0
        for k, (off, code) in enumerate([*fields, (len(raw), '')]):
            if off < pos:
                raise ValueError(f'{typename}: fields {paths} not in byte order')
            gap = raw[pos:off]
            if gap.strip(b'\0'):
                fmt += f'{len(gap)}s'
                slots.append(len(consts))
                consts.append(gap)
            elif gap:
                fmt += f'{len(gap)}x'
            if code:
                fmt += code
                slots.append(~k)
            pos = off + (struct.calcsize(code) if code else 0)
        # one call with the constant runs as globals: half the time of building the arguments
        params = ', '.join(f'v{k}' for k in range(len(fields)))
        args = ', '.join(f'c{s}' if s >= 0 else f'v{~s}' for s in slots)
        self.pack = eval(f'lambda {params}: pk({args})', {  # noqa: S307 (our own text)
            'pk': struct.Struct(fmt).pack, **{f'c{i}': c for i, c in enumerate(consts)}})


def _header(frame_id: str):
    return _new('std_msgs/msg/Header', frame_id=frame_id)


class OdometryEncoder(Encoder):
    """nav_msgs/Odometry: ``pack(sec, nsec, x, y, qz, qw, u, v, r)``, the rest zero."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        super().__init__(_new(ODOM, header=_header(frame_id), child_frame_id=child_frame_id),
                         ODOM, ODOM_PACK)


class PoseStampedEncoder(Encoder):
    """geometry_msgs/PoseStamped: ``pack(sec, nsec, x, y, qz, qw)``."""

    def __init__(self, frame_id: str) -> None:
        super().__init__(_new(POSE, header=_header(frame_id)), POSE, POSE_PACK)


class Vector6StampedEncoder(Encoder):
    """geometry_msgs/WrenchStamped, whose layout TwistStamped shares: ``pack(sec, nsec, *6)``."""

    def __init__(self, frame_id: str) -> None:
        super().__init__(_new(WRENCH, header=_header(frame_id)), WRENCH, WRENCH_PACK)


class ClockEncoder(Encoder):
    """rosgraph_msgs/Clock: ``pack(sec, nsec)``."""

    def __init__(self) -> None:
        super().__init__(_new(CLOCK), CLOCK, ('clock.sec', 'clock.nanosec'))


class JointStateEncoder(Encoder):
    """sensor_msgs/JointState, constant ``name``: ``pack(sec, nsec, positions)``."""

    def __init__(self, names, frame_id: str = '') -> None:
        msg = _new(JOINTS, header=_header(frame_id), name=list(names),
                   position=np.zeros(len(names)))
        super().__init__(msg, JOINTS, STAMP + _f('position', map(str, range(len(names)))))
        pack = self.pack
        self.pack = lambda sec, nsec, values: pack(sec, nsec, *values)


class ReferenceEncoder(Encoder):
    """trajectory_msgs/MultiDOFJointTrajectory, one joint, one point: ``pack(sec, nsec, x, y,
    qz, qw, u, v, r, udot, vdot, rdot)`` (transform, velocity, acceleration)."""

    def __init__(self, joint: str, frame_id: str = 'world') -> None:
        twist = 'geometry_msgs/msg/Twist'
        point = _new(REF + 'Point', transforms=[_new('geometry_msgs/msg/Transform')],
                     velocities=[_new(twist)], accelerations=[_new(twist)])
        super().__init__(_new(REF, header=_header(frame_id), joint_names=[joint],
                              points=[point]), REF, REF_PACK)


# -- decoding ---------------------------------------------------------------------------
def stamp_ns(data) -> int:
    """Header stamp (or Clock) of a serialized message, ns."""
    sec, nsec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec


class PrefixDecoder:
    """Decoder of one topic's ``typename`` messages -> the values at ``paths`` (or at
    ``paths(msg)``; a sequence's path gives its length).

    ``locate(data)`` is the slow parse, by the typestore (it sets ``values``); from a
    little-endian message it caches the layout when re-serializing the message with
    sentinels gives its length. A message of that length, little-endian, with the same bytes
    between the stamp and the next field as the cached one, is read by one ``unpack_from``.
    """

    def __init__(self, typename: str, paths) -> None:
        self.typename, self.paths = typename, paths
        self.size = self.lo = self.hi = self.prefix = self.body = None
        self.values = ()

    def __call__(self, data):
        if len(data) == self.size and data[1] == 1 and data[self.lo:self.hi] == self.prefix:
            return self.body.unpack_from(data)
        self.locate(data)
        return self.values

    def locate(self, data) -> None:
        store = _store()
        if len(data) < 4 or data[0] or data[1] > 1:
            raise ValueError(f'{self.typename}: not plain CDR (header {bytes(data[:4])!r})')
        d = store.get_msgdef(self.typename)
        # not store.deserialize_cdr: it refuses the trailing bytes rclpy leaves on some messages
        deserialize = d.deserialize_cdr_le if data[1] else d.deserialize_cdr_be
        msg = deserialize(memoryview(data)[4:], 0, d.cls, store)[0]
        paths = self.paths(msg) if callable(self.paths) else self.paths
        try:
            vals = [_get(msg, p) for p in paths]
        except (IndexError, AttributeError) as err:
            raise ValueError(f'{self.typename} without the field {err}') from err
        self.values = tuple(len(v) if isinstance(v, (list, np.ndarray))
                            else v.item() if isinstance(v, np.generic) else v for v in vals)
        got = _layout(msg, self.typename, paths) if data[1] else None
        if got is None or len(got[0]) != len(data):
            return
        fmt, pos, fields = '<', 0, got[1]
        for off, code in fields:
            fmt += f'{off - pos}x{code}'
            pos = off + struct.calcsize(code)
        run = next((i for i in range(1, len(fields)) if fields[i][0] != fields[i - 1][0]
                    + struct.calcsize(fields[i - 1][1])), len(fields))
        self.lo = fields[run - 1][0] + struct.calcsize(fields[run - 1][1])
        self.hi = fields[run][0] if run < len(fields) else len(data)
        self.prefix, self.body = bytes(data[self.lo:self.hi]), struct.Struct(fmt)
        self.size, self.values = len(data), self.body.unpack_from(data)


def _joint_paths(msg):
    return STAMP + _f('position', map(str, range(len(msg.position))))


_ODOM_ALL = (STAMP + _f('pose.pose.position', 'xyz') + _f('pose.pose.orientation', 'xyzw')
             + _f('twist.twist.linear', 'xyz') + _f('twist.twist.angular', 'xyz'))
_REF_ALL = STAMP + _f(_T + 'translation', 'xyz') + _f(_T + 'rotation', 'xyzw') + sum(
    ((_P + s,) + _f(f'{_P}{s}.0.linear', 'xyz') + _f(f'{_P}{s}.0.angular', 'xyz')
     for s in ('velocities', 'accelerations')), ())


def odometry_decoder() -> PrefixDecoder:
    """-> (sec, nsec, x, y, z, qx, qy, qz, qw, u, v, w, p, q, r)."""
    return PrefixDecoder(ODOM, _ODOM_ALL)


def pose_stamped_decoder() -> PrefixDecoder:
    """-> (sec, nsec, x, y, z, qx, qy, qz, qw)."""
    return PrefixDecoder(POSE, STAMP + _f('pose.position', 'xyz') + _f('pose.orientation', 'xyzw'))


def vector6_stamped_decoder() -> PrefixDecoder:
    """WrenchStamped / TwistStamped (one layout) -> (sec, nsec, a, b, c, d, e, f)."""
    return PrefixDecoder(WRENCH, WRENCH_PACK)


def joint_state_position_decoder() -> PrefixDecoder:
    """JointState -> (sec, nsec, *position)."""
    return PrefixDecoder(JOINTS, _joint_paths)


def reference_decoder() -> PrefixDecoder:
    """MultiDOFJointTrajectory, first point -> (sec, nsec, x, y, z, qx, qy, qz, qw, n_vel,
    u, v, w, p, q, r, n_acc, udot, vdot, wdot, pdot, qdot, rdot)."""
    return PrefixDecoder(REF, _REF_ALL)


# one decoder per kind for whole bags, read topic by topic (the layout is learnt per topic)
_BAG = {k: PrefixDecoder(t, p) for k, t, p in (
    ('odom', ODOM, ODOM_PACK), ('pose', POSE, POSE_PACK), ('v6', WRENCH, WRENCH_PACK),
    ('joints', JOINTS, _joint_paths), ('ref', REF, REF_PACK))}


def decode_odometry(data):
    """-> (sec, nsec, x, y, qz, qw, u, v, r)."""
    return _BAG['odom'](data)


def decode_pose_stamped(data):
    """-> (sec, nsec, x, y, qz, qw)."""
    return _BAG['pose'](data)


def decode_vector6_stamped(data):
    """WrenchStamped / TwistStamped -> (sec, nsec, a, b, c, d, e, f)."""
    return _BAG['v6'](data)


def decode_joint_state_position(data):
    """-> (sec, nsec, position tuple)."""
    sec, nsec, *position = _BAG['joints'](data)
    return sec, nsec, tuple(position)


def decode_reference(data):
    """First point of a MultiDOFJointTrajectory ->
    (sec, nsec, x, y, qz, qw, u, v, r, udot, vdot, rdot)."""
    return _BAG['ref'](data)
