"""Test helper process: subscribe (raw CDR) to some topics and write what arrived as JSON.

``python test/replay_listener.py --out FILE --topic /a=pkg/msg/T [--topic ...]
[--expect N] [--timeout S] [--idle S]``

Every received message is kept as ``[topic, receive time (monotonic s), header stamp (ns),
sha256 of the CDR bytes]``. Stops when ``--expect`` messages (all topics together) have
arrived, when nothing arrived for ``--idle`` s after the first message, at ``--timeout``,
or on SIGINT; then writes the JSON (``{"messages": [...], "reason": ...}``).
"""
from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import signal
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--out', required=True)
    ap.add_argument('--topic', action='append', default=[])
    ap.add_argument('--expect', type=int, default=0)
    ap.add_argument('--timeout', type=float, default=60.0)
    ap.add_argument('--idle', type=float, default=0.0)
    ap.add_argument('--best-effort', action='store_true')
    ns = ap.parse_args()

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from auv_sim.bags.bag import header_stamp_ns

    rclpy.init()
    node = rclpy.create_node('replay_listener')
    got = []
    qos = QoSProfile(depth=1000)
    if ns.best_effort:
        qos.reliability = ReliabilityPolicy.BEST_EFFORT

    def make_cb(topic):
        def cb(data):
            try:
                stamp = header_stamp_ns(data)
            except Exception:  # noqa: BLE001
                stamp = -1
            got.append([topic, time.monotonic(), stamp, hashlib.sha256(data).hexdigest()])
        return cb

    subs = []
    for spec in ns.topic:
        topic, msgtype = spec.split('=')
        pkg, kind, name = msgtype.split('/')
        cls = getattr(importlib.import_module(f'{pkg}.{kind}'), name)
        subs.append(node.create_subscription(cls, topic, make_cb(topic), qos, raw=True))
    print('listening', flush=True)
    start = time.monotonic()
    reason = 'timeout'
    signal.signal(signal.SIGTERM, lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            now = time.monotonic()
            if ns.expect and len(got) >= ns.expect:
                reason = 'expected'
                # a little longer: catch any surplus (duplicates would show)
                end = now + 0.3
                while time.monotonic() < end:
                    rclpy.spin_once(node, timeout_sec=0.05)
                break
            if ns.idle and got and now - got[-1][1] > ns.idle:
                reason = 'idle'
                break
            if now - start > ns.timeout:
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        reason = 'interrupted'
    finally:
        with open(ns.out, 'w') as fh:
            json.dump({'messages': got, 'reason': reason}, fh)
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'done {len(got)} {reason}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
