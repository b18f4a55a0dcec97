"""What CDR costs per message: auv_sim.bags.cdr's template codecs against rosbags' typestore.

For each message the graph sends (the frame ids, names and sizes of formation_etc):
encode (``Encoder.pack`` vs ``typestore.serialize_cdr`` of the message object) and decode
(a topic's cached ``PrefixDecoder`` vs ``typestore.deserialize_cdr``), microseconds per
message, best of ``--repeat`` runs taken in turn. ``--compare FILE`` adds the same figures
for another version of the module (``git show REV:auv_sim/bags/cdr.py > /tmp/old_cdr.py``) and
checks that both encode the same bytes.

Usage: ``python bench/bench_cdr.py [--repeat 5] [--number 20000] [--compare FILE]``.
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import timeit
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _cases(cdr):
    """(name, typename, encoder, pack args, decoder factory) of the graph's messages."""
    from auv_sim import graph_plan

    status = graph_plan.CONTROLLER_STATUS
    return [
        ('Odometry', 'nav_msgs/msg/Odometry', cdr.OdometryEncoder('world', 'follower_1/base_link'),
         (12, 340_000_000, 1.5, -2.25, 0.29, 0.96, 0.7, -0.01, 0.002), cdr.odometry_decoder),
        ('PoseStamped', 'geometry_msgs/msg/PoseStamped', cdr.PoseStampedEncoder('world'),
         (12, 340_000_000, 4.0, 5.0, 0.6, 0.8), cdr.pose_stamped_decoder),
        ('WrenchStamped', 'geometry_msgs/msg/WrenchStamped',
         cdr.Vector6StampedEncoder('follower_1/base_link'),
         (12, 340_000_000, 1.25, 0.0, 0.0, 0.0, 0.0, -0.5), cdr.vector6_stamped_decoder),
        ('Clock', 'rosgraph_msgs/msg/Clock', cdr.ClockEncoder(), (12, 340_000_000), None),
        (f'JointState ({len(status)})', 'sensor_msgs/msg/JointState',
         cdr.JointStateEncoder(status), (12, 340_000_000, [0.5 * i for i in range(len(status))]),
         cdr.joint_state_position_decoder),
        ('MultiDOFJointTrajectory', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
         cdr.ReferenceEncoder('follower_1', 'world'),
         (12, 340_000_000, 1.0, 2.0, 0.1, 0.995, 0.5, 0.01, 0.02, 0.003, 0.004, 0.005),
         cdr.reference_decoder),
    ]


def _codecs(cdr):
    """[(encode, decode)] thunks of one cdr module, in :func:`_cases` order, and the bytes."""
    out = []
    for _, _, enc, args, make_decoder in _cases(cdr):
        data = enc.pack(*args)
        dec = cdr.stamp_ns if make_decoder is None else make_decoder()
        dec(data)                           # the first message: slow parse, layout cached
        out.append(((lambda enc=enc, args=args: enc.pack(*args)),
                    (lambda dec=dec, data=data: dec(data)), data))
    return out


def _best(fns, number, repeat) -> list[float]:
    """us per call of each of ``fns``, best of ``repeat``, measured in turn (this machine
    drifts: alternating keeps the comparison fair)."""
    best = [float('inf')] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            best[i] = min(best[i], timeit.timeit(fn, number=number) / number * 1e6)
    return best


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--repeat', type=int, default=5)
    p.add_argument('--number', type=int, default=20000)
    p.add_argument('--compare', type=Path, help='another version of auv_sim/bags/cdr.py')
    args = p.parse_args()
    from auv_sim.bags import cdr
    from auv_sim.bags.bag import typestore

    store = typestore()
    other = None
    if args.compare:
        spec = importlib.util.spec_from_file_location('other_cdr', args.compare)
        other = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(other)
    n, r = args.number, args.repeat
    ours = _codecs(cdr)
    theirs = _codecs(other) if other else [(None, None, None)] * len(ours)
    print(f'{"us per message":26s} {"encode":>7s} {"typestore":>9s} {"decode":>7s} '
          f'{"typestore":>9s}' + ('   compare: encode decode same bytes' if other else ''))
    for (name, typename, *_), (enc, dec, data), (o_enc, o_dec, o_data) in zip(
            _cases(cdr), ours, theirs):
        msg = store.deserialize_cdr(data, typename)
        fns = [enc, dec, lambda: store.serialize_cdr(msg, typename),
               lambda: store.deserialize_cdr(data, typename)] + ([o_enc, o_dec] if other else [])
        t = _best(fns, n, r)
        line = f'{name:26s} {t[0]:7.2f} {t[2]:9.2f} {t[1]:7.2f} {t[3]:9.2f}'
        if other:
            line += f'   {t[4]:15.2f} {t[5]:6.2f} {str(o_data == data):>10s}'
        print(line, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
