"""Bag and CDR throughput: this project's bag layer against the ``mcap`` and ``rosbags``
libraries on the messages of a real bag, and the hand-written CDR codecs against rosbags'
typestore.

Usage: ``python bench/bench_bag.py BAG [--repeat 3]`` (BAG: a bag ``auv-etc run`` wrote,
e.g. formation_etc at 400 s: 800,000 messages on 20 topics).

Prints, each the best of ``--repeat`` rounds:

- write: messages/s into a new bag with zstd chunks (``auv_sim`` BagWriter, mcap's
  Writer, rosbags' Writer);
- read: messages/s of a whole-bag read and of a read of the three odometry topics;
- CDR: microseconds per Odometry decoded / encoded (hand-written against typestore).
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _best(fn, repeat: int) -> float:
    best = float('inf')
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _load(path):
    from auv_sim.bags.bag import open_bag

    with open_bag(path) as bag:
        topics = {name: (t.msgtype, t.msgdef) for name, t in bag.topics.items()}
        msgs = [(topic, t, bytes(data)) for topic, t, data in bag.messages()]
    return topics, msgs


def write_ours(dst, topics, msgs):
    from auv_sim.bags.bag import BagWriter

    with BagWriter(dst) as w:
        ids = {name: w.add_topic(name, msgtype) for name, (msgtype, _) in topics.items()}
        for topic, t, data in msgs:
            w.write(ids[topic], t, data)


class _Unbuffered:
    """What the recorder needs of a stream: every write reaches the OS at once."""

    def __init__(self, path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]
            self.pos += n
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        os.close(self.fd)


def write_mcap(dst, topics, msgs):
    from mcap.writer import CompressionType, Writer

    Path(dst).mkdir()
    stream = _Unbuffered(Path(dst) / 'bag_0.mcap')
    w = Writer(stream, chunk_size=4 * 2**20, compression=CompressionType.ZSTD)
    w.start(profile='ros2', library='bench')
    schemas = {}
    ids = {}
    for name, (msgtype, msgdef) in topics.items():
        if msgtype not in schemas:
            schemas[msgtype] = w.register_schema(msgtype, 'ros2msg', msgdef.encode())
        ids[name] = w.register_channel(name, 'cdr', schemas[msgtype],
                                       {'offered_qos_profiles': ''})
    for topic, t, data in msgs:
        w.add_message(ids[topic], t, data, t)
    w.finish()
    stream.close()


def write_rosbags(dst, topics, msgs):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from auv_sim.bags.bag import typestore

    store = typestore()
    w = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)   # zstd chunks
    with w:
        conns = {name: w.add_connection(name, msgtype, typestore=store)
                 for name, (msgtype, _) in topics.items()}
        for topic, t, data in msgs:
            w.write(conns[topic], t, data)


def read_ours(path, topics=None):
    from auv_sim.bags.bag import open_bag

    n = 0
    with open_bag(path) as bag:
        for _ in bag.messages(topics):
            n += 1
    return n


def read_mcap(path, topics=None):
    from mcap.reader import make_reader

    n = 0
    for f in sorted(Path(path).glob('*.mcap')):
        with open(f, 'rb') as stream:
            for _ in make_reader(stream).iter_messages(topics=topics, log_time_order=False):
                n += 1
    return n


def read_rosbags(path, topics=None):
    from rosbags.rosbag2 import Reader

    n = 0
    with Reader(path) as r:
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        for _ in r.messages(connections=conns):
            n += 1
    return n


def cdr_figures(msgs, repeat):
    from auv_sim.bags import cdr
    from auv_sim.bags.bag import typestore

    store = typestore()
    odom = [data for topic, _, data in msgs if topic.endswith('/odom')][:20000]
    dec = cdr.odometry_decoder()
    t_ours = _best(lambda: [dec(d) for d in odom], repeat) / len(odom)
    t_lib = _best(lambda: [store.deserialize_cdr(d, 'nav_msgs/msg/Odometry') for d in odom],
                  repeat) / len(odom)
    enc = cdr.OdometryEncoder('world', 'leader/base_link')
    objs = [store.deserialize_cdr(d, 'nav_msgs/msg/Odometry') for d in odom[:5000]]
    t_enc = _best(lambda: [enc.pack(1, 2, 1.0, 2.0, 0.1, 0.9, 1.0, 0.1, 0.01)
                           for _ in range(5000)], repeat) / 5000
    t_ser = _best(lambda: [store.serialize_cdr(o, 'nav_msgs/msg/Odometry') for o in objs],
                  repeat) / 5000
    return t_ours, t_lib, t_enc, t_ser


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('bag')
    p.add_argument('--repeat', type=int, default=3)
    args = p.parse_args()
    topics, msgs = _load(args.bag)
    n = len(msgs)
    print(f'{n} messages on {len(topics)} topics, '
          f'{sum(len(m[2]) for m in msgs) / n:.0f} bytes of CDR each on average')
    tmp = Path(tempfile.mkdtemp(prefix='bench_bag_'))
    try:
        written = {}
        for name, fn in (('auv_sim BagWriter', write_ours), ('mcap Writer', write_mcap),
                         ('rosbags Writer', write_rosbags)):
            k = [0]

            def once(fn=fn, k=k):
                k[0] += 1
                dst = tmp / f'{fn.__name__}_{k[0]}'
                fn(dst, topics, msgs)
                written[fn.__name__] = dst

            secs = _best(once, args.repeat)
            print(f'write  {name:22s} {n / secs / 1e3:8.1f}k messages/s')
        odom = [t for t in topics if t.endswith('/odom')]
        for name, fn in (('auv_sim open_bag', read_ours), ('mcap make_reader', read_mcap),
                         ('rosbags Reader', read_rosbags)):
            secs = _best(lambda fn=fn: fn(args.bag), args.repeat)
            secs_odom = _best(lambda fn=fn: fn(args.bag, odom), args.repeat)
            print(f'read   {name:22s} {n / secs / 1e3:8.1f}k messages/s all, '
                  f'{secs_odom:6.2f} s for the {len(odom)} odometry topics')
        t_ours, t_lib, t_enc, t_ser = cdr_figures(msgs, args.repeat)
        print(f'CDR    Odometry decode: hand-written {t_ours * 1e6:.2f} us, '
              f'typestore {t_lib * 1e6:.2f} us ({t_lib / t_ours:.1f}x)')
        print(f'CDR    Odometry encode: hand-written {t_enc * 1e6:.2f} us, '
              f'typestore {t_ser * 1e6:.2f} us ({t_ser / t_enc:.1f}x)')
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
