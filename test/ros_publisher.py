"""Test helper process: publishes known messages on doc/explanation/design.md topics, in
lockstep-free bursts.

``python test/ros_publisher.py --count N [--wait-subs 1] [--rate HZ]``: waits until every
publisher has ``--wait-subs`` subscriptions, publishes steps k = 0..N-1 (one message per
topic per step, contents from :func:`make_messages`), logs ``published N steps`` and then
stays alive (``--linger`` s) so in-flight messages are delivered. Tests rebuild the same
messages with :func:`make_messages` to compare bag contents byte for byte.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

DT_NS = 10_000_000

TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/leader/odom': 'nav_msgs/msg/Odometry',
    '/follower_1/sonar/leader_pose': 'geometry_msgs/msg/PoseStamped',
    '/leader/thruster/surge_force': 'geometry_msgs/msg/WrenchStamped',
    '/formation/leader_velocity': 'geometry_msgs/msg/TwistStamped',
    '/sim/leader_controller/status': 'sensor_msgs/msg/JointState',
}


def make_messages(k: int) -> dict:
    """topic -> message object of step k (deterministic); thruster every 3rd step only."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    ns = k * DT_NS
    stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    out = {}
    clock = Clock()
    clock.clock = stamp
    out['/clock'] = clock
    odom = Odometry()
    odom.header.stamp = stamp
    odom.header.frame_id = 'world'
    odom.child_frame_id = 'leader/base_link'
    odom.pose.pose.position.x = 15.0 + 0.01 * k
    odom.pose.pose.position.y = 15.0 + math.sin(0.01 * k)
    odom.pose.pose.orientation.z = math.sin(0.35)
    odom.pose.pose.orientation.w = math.cos(0.35)
    odom.twist.twist.linear.x = 1.0
    odom.twist.twist.angular.z = 0.02 * math.cos(0.001 * k)
    out['/leader/odom'] = odom
    pose = PoseStamped()
    pose.header.stamp = stamp
    pose.header.frame_id = 'world'
    pose.pose.position.x = odom.pose.pose.position.x
    pose.pose.position.y = odom.pose.pose.position.y
    out['/follower_1/sonar/leader_pose'] = pose
    if k % 3 == 0:
        wrench = WrenchStamped()
        wrench.header.stamp = stamp
        wrench.header.frame_id = 'leader/base_link'
        wrench.wrench.force.x = 0.5 + 1e-3 * k
        out['/leader/thruster/surge_force'] = wrench
    if k % 7 == 0:
        twist = TwistStamped()
        twist.header.stamp = stamp
        twist.header.frame_id = 'leader/base_link'
        twist.twist.linear.x = 1.0 + 1e-4 * k
        out['/formation/leader_velocity'] = twist
    status = JointState()
    status.header.stamp = stamp
    status.name = ['step', 'tau_u_held', 'tau_u_events']
    status.position = [float(k), 0.5 + 1e-3 * (k - k % 3), float(k // 3 + 1)]
    out['/sim/leader_controller/status'] = status
    return out


def expected_counts(count: int) -> dict:
    counts = {t: 0 for t in TOPICS}
    for k in range(count):
        for topic in make_messages(k):
            counts[topic] += 1
    return counts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('--count', type=int, default=100)
    parser.add_argument('--wait-subs', type=int, default=1)
    parser.add_argument('--rate', type=float, default=0.0, help='steps/s, 0: as fast as possible')
    parser.add_argument('--linger', type=float, default=60.0)
    parser.add_argument('--topics', default=','.join(TOPICS))
    parser.add_argument('--wait-ready', action='store_true',
                        help="also wait for the recorder's ready status (start it with "
                             'status_subscribers:=1): a publisher can see a subscription '
                             'before the subscription has matched it, and messages sent '
                             'then are lost')
    parser.add_argument('--watch-status', default='',
                        help='also subscribe to this JointState status topic and log '
                             '"status step <step>" for each message')
    args, ros_args = parser.parse_known_args(argv)

    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from auv_sim.graph.recorder_node import _import_type

    rclpy.init(args=ros_args)
    node = rclpy.create_node('test_publisher')
    # a history that holds the whole run: a reliable writer repairs a lost sample only
    # while it still has it, and at 2000 steps/s a KEEP_LAST 1000 history turns over in
    # 0.5 s, less than a loaded machine may keep a reader from running
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1000, args.count),
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    topics = [t for t in args.topics.split(',') if t]
    pubs = {t: node.create_publisher(_import_type(TOPICS[t]), t, qos) for t in topics}
    if args.watch_status:
        from sensor_msgs.msg import JointState

        def on_status(msg):
            print(f'status step {int(msg.position[0])}', flush=True)

        node.create_subscription(JointState, args.watch_status, on_status, qos)
    ready = []
    if args.wait_ready:
        from sensor_msgs.msg import JointState

        node.create_subscription(JointState, '/sim/recorder/status',
                                 lambda msg: ready.append(msg.position[0] == -1.0), qos)
    try:
        deadline = time.monotonic() + 30
        while any(p.get_subscription_count() < args.wait_subs for p in pubs.values()) or (
                args.wait_ready and not any(ready)):
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() > deadline:
                print('timed out waiting for subscribers', flush=True)
                return 1
        print('publishers matched', flush=True)
        t0 = time.monotonic()
        for k in range(args.count):
            for topic, msg in make_messages(k).items():
                if topic in pubs:
                    pubs[topic].publish(msg)
            if args.rate > 0:
                delay = t0 + (k + 1) / args.rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if k % 1000 == 999:
                print(f'step {k + 1}', flush=True)
        elapsed = time.monotonic() - t0
        print(f'published {args.count} steps in {elapsed:.3f} s', flush=True)
        end = time.monotonic() + args.linger
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
