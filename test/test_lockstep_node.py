"""auv_sim.graph.lockstep_node: what a node waits for once it is told to stop.

A node that has done its steps waits for its last messages to be acknowledged before it
goes (:func:`~auv_sim.graph.lockstep_node.wait_for_acknowledgements`). A reader whose
process was killed never says that it left, and with the infinite lease of
config/fastdds_localhost.xml it stays matched for good: the wait must end at one deadline
for all the node's publishers, not a timeout for each, which added up past the time
launch gives a node after SIGINT (a guidance node with two such publishers needed SIGTERM).

Run as a script this file is the test's peers: ``reader`` subscribes to TOPICS,
``writer`` publishes on them and waits for acknowledgements, once with the reader alive
and once after the test killed it.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

TOPICS = ['/ack_wait/a', '/ack_wait/b', '/ack_wait/c']
#: s the writer waits in all for each round
TIMEOUT = 1.5


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def _peer(role: str, marker: str = '') -> None:
    import rclpy
    from std_msgs.msg import UInt32

    from auv_sim.graph.lockstep_node import wait_for_acknowledgements

    rclpy.init()
    node = rclpy.create_node(f'ack_wait_{role}')
    if role == 'reader':
        for topic in TOPICS:
            node.create_subscription(UInt32, topic, lambda _msg: None, _qos())
        rclpy.spin(node)
        return
    pubs = [node.create_publisher(UInt32, topic, _qos()) for topic in TOPICS]
    while any(p.get_subscription_count() < 1 for p in pubs):
        rclpy.spin_once(node, timeout_sec=0.05)
    rounds = []
    for round_ in ('alive', 'killed'):
        if round_ == 'killed':
            print('matched', flush=True)
            while not Path(marker).exists():
                time.sleep(0.05)
        for p in pubs:
            p.publish(UInt32(data=1))
        t0 = time.monotonic()
        left = wait_for_acknowledgements(pubs, TIMEOUT)
        rounds.append({'round': round_, 'left': left, 'waited': time.monotonic() - t0,
                       'matched': [p.get_subscription_count() for p in pubs]})
    print(json.dumps(rounds), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def test_the_wait_for_acknowledgements_has_one_deadline_for_all_publishers(rosprocs,
                                                                           tmp_path):
    me = str(Path(__file__).resolve())
    marker = tmp_path / 'killed'
    reader = rosprocs.python('reader', me, 'reader')
    writer = rosprocs.python('writer', me, 'writer', str(marker))
    writer.wait_for_log('matched', 60)
    reader.kill_group()
    marker.touch()
    assert writer.wait(60) == 0, writer.tail()
    alive, killed = json.loads(writer.log().strip().splitlines()[-1])
    # acknowledged at once while the reader lives
    assert alive['left'] == [] and alive['waited'] < TIMEOUT, alive
    # the killed reader is still matched on every topic, and acknowledges nothing
    assert killed['matched'] == [1, 1, 1] and killed['left'] == TOPICS, killed
    # the wait ends at the one deadline; a timeout for each publisher: 3 x TIMEOUT
    assert TIMEOUT - 0.05 <= killed['waited'] < 2 * TIMEOUT, killed


if __name__ == '__main__':
    _peer(*sys.argv[1:])
