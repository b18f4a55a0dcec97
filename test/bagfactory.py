"""Synthetic formation bags with known contents (doc/explanation/design.md topics and
types), for the replay and report tests. Written with rosbags' rosbag2 Writer: MCAP storage, metadata
version 9, zstd-compressed chunks, offered QoS profiles and RIHS01 hashes per topic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
QOS = Qos(
    QosHistory.KEEP_LAST, 1000, QosReliability.RELIABLE, QosDurability.VOLATILE,
    QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False,
)

CONTROLLER_NAMES = ['step', 'tau_u_continuous', 'tau_r_continuous', 'tau_u_held', 'tau_r_held',
                    'x_e', 'y_e', 'psi_e', 'x_d', 'y_d', 'psi_d', 'tau_u_event', 'tau_r_event',
                    'tau_u_events', 'tau_r_events']
BROADCASTER_NAMES = ['step', 'event', 'broadcasts', 'u_hat', 'v_hat', 'r_hat']
GUIDANCE_NAMES = ['step', 'broadcasts_received', 'u_l_hat', 'v_l_hat', 'r_l_hat', 'x_slot',
                  'y_slot', 'x_fd', 'y_fd', 'psi_fd', 'u_fd', 'v_fd', 'r_fd']


@dataclass
class Spec:
    """What a synthetic bag holds; the expected numbers follow from it."""

    dt: float = 0.1
    duration: float = 5.0
    followers: tuple = ('follower_1', 'follower_2')
    tau_u_every: int = 3  # actuator event every n steps (k = 0 included)
    tau_r_every: int = 4
    broadcast_every: int = 5  # leader-velocity broadcasts every n steps
    clock: bool = True
    statuses: bool = True
    extra_topics: dict = field(default_factory=dict)  # topic -> (msgtype, [(k, msg)])

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def dt_ns(self) -> int:
        return int(round(self.dt * 1e9))

    @property
    def vehicles(self) -> tuple:
        return ('leader',) + tuple(self.followers)

    def events(self, every: int) -> list[int]:
        return [k for k in range(self.steps + 1) if k % every == 0]


def _stamp(ns: int):
    return TS.types['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns: int, frame: str = 'world'):
    return TS.types['std_msgs/msg/Header'](stamp=_stamp(ns), frame_id=frame)


def _vec(x=0.0, y=0.0, z=0.0):
    return TS.types['geometry_msgs/msg/Vector3'](x=float(x), y=float(y), z=float(z))


def _quat(yaw):
    return TS.types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(x, y, yaw):
    T = TS.types
    return T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=0.0),
                                       orientation=_quat(yaw))


def state_of(spec: Spec, vehicle: str, k: int):
    """(x, y, psi, u, v, r) of a vehicle at step k: a straight run along x at 1 m/s."""
    t = k * spec.dt
    i = spec.vehicles.index(vehicle)
    return (t - 5.0 * i, -5.0 * i, 0.01 * t, 1.0 + 0.01 * i, 0.0, 0.01)


def error_of(spec: Spec, vehicle: str, k: int):
    """Known tracking errors (x_e, y_e, psi_e) decaying from 1 m."""
    t = k * spec.dt
    i = spec.vehicles.index(vehicle)
    return ((1.0 + i) * math.exp(-t), 0.5 * math.exp(-t), 0.1 * math.exp(-2 * t))


def odom(spec, vehicle, k):
    T = TS.types
    x, y, psi, u, v, r = state_of(spec, vehicle, k)
    cov = np.zeros(36, dtype=np.float64)
    return T['nav_msgs/msg/Odometry'](
        header=_header(k * spec.dt_ns), child_frame_id=f'{vehicle}/base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=_pose(x, y, psi), covariance=cov),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](linear=_vec(u, v), angular=_vec(0, 0, r)), covariance=cov),
    )


def joint_state(spec, k, names, values):
    return TS.types['sensor_msgs/msg/JointState'](
        header=_header(k * spec.dt_ns, ''), name=list(names),
        position=np.asarray(values, dtype=np.float64),
        velocity=np.zeros(0, dtype=np.float64), effort=np.zeros(0, dtype=np.float64))


class _ProjectWriter:
    """The project's BagWriter behind the two calls used here."""

    def __init__(self, path):
        from auv_sim.bags.bag import BagWriter

        self.bag = BagWriter(path)

    def add_connection(self, topic, msgtype, **_):
        return self.bag.add_topic(topic, msgtype)

    def write(self, cid, ns, data):
        self.bag.write(cid, ns, data)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.bag.close()


def write_bag(path: Path, spec: Spec | None = None, *, compress: bool = True,
              project_writer: bool = False) -> Spec:
    """Write a synthetic formation bag directory at ``path`` (must not exist).

    Default: rosbags' Writer (a bag "from elsewhere"); ``project_writer``: auv_sim.bags.bag.
    """
    spec = spec or Spec()
    T = TS.types
    if project_writer:
        writer = _ProjectWriter(path)
    else:
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    conns = {}

    def conn(topic, msgtype):
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=TS, offered_qos_profiles=[QOS])
        return conns[topic]

    def put(topic, msgtype, ns, msg):
        writer.write(conn(topic, msgtype), ns, TS.serialize_cdr(msg, msgtype))

    u_events = set(spec.events(spec.tau_u_every))
    r_events = set(spec.events(spec.tau_r_every))
    b_events = set(spec.events(spec.broadcast_every))
    with writer:
        # declare every topic up front (as a recorder does), then the steps
        if spec.clock:
            conn('/clock', 'rosgraph_msgs/msg/Clock')
        for v in spec.vehicles:
            conn(f'/{v}/odom', 'nav_msgs/msg/Odometry')
        for k in range(spec.steps + 1):
            ns = k * spec.dt_ns
            if spec.clock:
                put('/clock', 'rosgraph_msgs/msg/Clock', ns, T['rosgraph_msgs/msg/Clock'](clock=_stamp(ns)))
            for v in spec.vehicles:
                put(f'/{v}/odom', 'nav_msgs/msg/Odometry', ns, odom(spec, v, k))
            lx, ly, lpsi = state_of(spec, 'leader', k)[:3]
            for f in spec.followers:
                put(f'/{f}/sonar/leader_pose', 'geometry_msgs/msg/PoseStamped', ns,
                    T['geometry_msgs/msg/PoseStamped'](header=_header(ns), pose=_pose(lx, ly, lpsi)))
            n_b = sum(1 for j in b_events if j <= k)
            if k in b_events:
                _, _, _, u, v_, r = state_of(spec, 'leader', k)
                put('/formation/leader_velocity', 'geometry_msgs/msg/TwistStamped', ns,
                    T['geometry_msgs/msg/TwistStamped'](header=_header(ns, 'leader/base_link'),
                                                       twist=T['geometry_msgs/msg/Twist'](linear=_vec(u, v_), angular=_vec(0, 0, r))))
            if spec.statuses:
                put('/sim/leader_broadcaster/status', 'sensor_msgs/msg/JointState', ns,
                    joint_state(spec, k, BROADCASTER_NAMES, [k, k in b_events, n_b, 1.0, 0.0, 0.01]))
            for f in spec.followers:
                received = sum(1 for j in b_events if j <= k - 1)
                x, y, psi = state_of(spec, f, k)[:3]
                pt = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
                    transforms=[T['geometry_msgs/msg/Transform'](translation=_vec(x, y), rotation=_quat(psi))],
                    velocities=[T['geometry_msgs/msg/Twist'](linear=_vec(1.0), angular=_vec())],
                    accelerations=[T['geometry_msgs/msg/Twist'](linear=_vec(), angular=_vec())],
                    time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
                put(f'/{f}/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', ns,
                    T['trajectory_msgs/msg/MultiDOFJointTrajectory'](header=_header(ns), joint_names=[f], points=[pt]))
                if spec.statuses:
                    put(f'/sim/{f}_guidance/status', 'sensor_msgs/msg/JointState', ns,
                        joint_state(spec, k, GUIDANCE_NAMES, [k, received, 1.0, 0.0, 0.01, x, y, x, y, psi, 1.0, 0.0, 0.0]))
            for v in spec.vehicles:
                tu = 0.1 * math.cos(k * spec.dt)
                tr = 0.01 * math.sin(k * spec.dt)
                if k in u_events:
                    put(f'/{v}/thruster/surge_force', 'geometry_msgs/msg/WrenchStamped', ns,
                        T['geometry_msgs/msg/WrenchStamped'](header=_header(ns, f'{v}/base_link'),
                                                            wrench=T['geometry_msgs/msg/Wrench'](force=_vec(tu), torque=_vec())))
                if k in r_events:
                    put(f'/{v}/thruster/yaw_moment', 'geometry_msgs/msg/WrenchStamped', ns,
                        T['geometry_msgs/msg/WrenchStamped'](header=_header(ns, f'{v}/base_link'),
                                                            wrench=T['geometry_msgs/msg/Wrench'](force=_vec(), torque=_vec(0, 0, tr))))
                if spec.statuses:
                    xe, ye, pe = error_of(spec, v, k)
                    ue = sum(1 for j in u_events if j <= k)
                    re_ = sum(1 for j in r_events if j <= k)
                    put(f'/sim/{v}_controller/status', 'sensor_msgs/msg/JointState', ns,
                        joint_state(spec, k, CONTROLLER_NAMES,
                                    [k, tu, tr, tu, tr, xe, ye, pe, 0.0, 0.0, 0.0, k in u_events, k in r_events, ue, re_]))
            for topic, (msgtype, items) in spec.extra_topics.items():
                for kk, msg in items:
                    if kk == k:
                        put(topic, msgtype, ns, msg)
    return spec


def expected_counts(spec: Spec) -> dict[str, int]:
    n = spec.steps + 1
    out = {}
    if spec.clock:
        out['/clock'] = n
    for v in spec.vehicles:
        out[f'/{v}/odom'] = n
        out[f'/{v}/thruster/surge_force'] = len(spec.events(spec.tau_u_every))
        out[f'/{v}/thruster/yaw_moment'] = len(spec.events(spec.tau_r_every))
        if spec.statuses:
            out[f'/sim/{v}_controller/status'] = n
    for f in spec.followers:
        out[f'/{f}/sonar/leader_pose'] = n
        out[f'/{f}/reference'] = n
        if spec.statuses:
            out[f'/sim/{f}_guidance/status'] = n
    out['/formation/leader_velocity'] = len(spec.events(spec.broadcast_every))
    if spec.statuses:
        out['/sim/leader_broadcaster/status'] = n
    for topic, (_, items) in spec.extra_topics.items():
        out[topic] = len(items)
    return out


def write_fast_run_bag(path: Path, scenario) -> dict:
    """A bag with the full topic set of a formation run of ``scenario`` (every step of
    every per-step topic, broadcasts every 25 steps, thruster messages every step), written
    fast with the project's BagWriter: each topic's CDR is serialized once and only the
    header stamp and the status ``step`` are patched per step. Values are constant, so it
    is for timing and bookkeeping, not for numbers. Returns the expected per-topic counts.
    """
    import struct

    from auv_sim.bags.bag import BagWriter

    T = TS.types
    n = scenario.steps
    dt_ns = int(round(scenario.dt * 1e9))
    names = [v.name for v in scenario.vehicles]
    followers = [v.name for v in scenario.vehicles if v.is_follower]
    sentinel = struct.pack('<d', -12345.678)
    spec = Spec(dt=scenario.dt, duration=scenario.duration, followers=tuple(followers))
    templates = {}  # topic -> (msgtype, bytes, step offset or None, every)

    def add(topic, msgtype, msg, step_offset=False, every=1):
        data = bytes(TS.serialize_cdr(msg, msgtype))
        off = data.find(sentinel) if step_offset else None
        templates[topic] = (msgtype, bytearray(data), off, every)

    add('/clock', 'rosgraph_msgs/msg/Clock', T['rosgraph_msgs/msg/Clock'](clock=_stamp(0)))
    for v in names:
        add(f'/{v}/odom', 'nav_msgs/msg/Odometry', odom(spec, v, 0))
        w = T['geometry_msgs/msg/WrenchStamped'](header=_header(0, f'{v}/base_link'),
                                                wrench=T['geometry_msgs/msg/Wrench'](force=_vec(0.1), torque=_vec(0, 0, 0.01)))
        add(f'/{v}/thruster/surge_force', 'geometry_msgs/msg/WrenchStamped', w)
        add(f'/{v}/thruster/yaw_moment', 'geometry_msgs/msg/WrenchStamped', w)
        add(f'/sim/{v}_controller/status', 'sensor_msgs/msg/JointState',
            joint_state(spec, 0, CONTROLLER_NAMES, [-12345.678] + [0.0] * 14), step_offset=True)
    lx, ly, lpsi = state_of(spec, 'leader', 0)[:3]
    for f in followers:
        add(f'/{f}/sonar/leader_pose', 'geometry_msgs/msg/PoseStamped',
            T['geometry_msgs/msg/PoseStamped'](header=_header(0), pose=_pose(lx, ly, lpsi)))
        add(f'/sim/{f}_guidance/status', 'sensor_msgs/msg/JointState',
            joint_state(spec, 0, GUIDANCE_NAMES, [-12345.678] + [0.0] * 12), step_offset=True)
        pt = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=[T['geometry_msgs/msg/Transform'](translation=_vec(), rotation=_quat(0))],
            velocities=[T['geometry_msgs/msg/Twist'](linear=_vec(1.0), angular=_vec())],
            accelerations=[T['geometry_msgs/msg/Twist'](linear=_vec(), angular=_vec())],
            time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
        add(f'/{f}/reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
            T['trajectory_msgs/msg/MultiDOFJointTrajectory'](header=_header(0), joint_names=[f], points=[pt]))
    add('/sim/leader_broadcaster/status', 'sensor_msgs/msg/JointState',
        joint_state(spec, 0, BROADCASTER_NAMES, [-12345.678, 0, 0, 1.0, 0.0, 0.0]), step_offset=True)
    add('/formation/leader_velocity', 'geometry_msgs/msg/TwistStamped',
        T['geometry_msgs/msg/TwistStamped'](header=_header(0, 'leader/base_link'),
                                           twist=T['geometry_msgs/msg/Twist'](linear=_vec(1.0), angular=_vec())),
        every=25)
    counts = {}
    stamp = struct.Struct('<iI')
    dbl = struct.Struct('<d')
    with BagWriter(path) as bag:
        chans = {t: bag.add_topic(t, mt) for t, (mt, *_rest) in templates.items()}
        items = [(chans[t], buf, off, every, t) for t, (_, buf, off, every) in templates.items()]
        for k in range(n + 1):
            ns = k * dt_ns
            for cid, buf, off, every, t in items:
                if k % every:
                    continue
                stamp.pack_into(buf, 4, ns // 1_000_000_000, ns % 1_000_000_000)
                if off is not None:
                    dbl.pack_into(buf, off, float(k))
                bag.write(cid, ns, bytes(buf))
                counts[t] = counts.get(t, 0) + 1
    return counts


def rewrite(src: Path, dst: Path, *, chunk_size: int = 65536, fraction: float | None = None) -> Path:
    """Copy a bag through the project's BagWriter with small chunks (the recorder's layout);
    with ``fraction``, keep only that much of the .mcap and drop metadata.yaml, as a
    recorder killed mid-recording leaves it. Returns ``dst``."""
    from auv_sim.bags.bag import BagWriter, open_bag

    full = dst.with_name(dst.name + '_full') if fraction is not None else dst
    with open_bag(src) as bag, BagWriter(full, chunk_size=chunk_size) as w:
        ids = {name: w.add_topic(name, info.msgtype, offered_qos_profiles=info.offered_qos_profiles,
                                 type_hash=info.type_hash, msgdef=info.msgdef)
               for name, info in bag.topics.items()}
        for topic, t, data in bag.messages():
            w.write(ids[topic], t, data)
    if fraction is None:
        return dst
    raw = next(full.glob('*.mcap')).read_bytes()
    dst.mkdir(parents=True)
    (dst / f'{dst.name}_0.mcap').write_bytes(raw[: int(len(raw) * fraction)])
    return dst
