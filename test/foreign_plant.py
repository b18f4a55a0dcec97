"""A plant that is not ours: a plain rclpy node with its own RK4 of (38)/(40), default QoS.

What a user's simulator does, reduced to the contract of the free-running controller: it
publishes ``/<v>/odom`` (nav_msgs/Odometry, twist in the body frame) and ``/clock`` at
its step, takes ``/<v>/thruster/surge_force`` and ``/<v>/thruster/yaw_moment``
(geometry_msgs/WrenchStamped) as they arrive and holds the last of each (zero-order
hold), saturated. It runs at ``--rate`` times real time. It imports nothing of auv_etc.

At the end it writes a JSON file: the state at every step and each command received
with its stamp and the plant time it arrived at.
"""
from __future__ import annotations

import argparse
import json
import math
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock


def rhs(s, t1, t2, a, b, c, d, kappa):
    """(38)/(40): kinematics in the world frame, the body-frame dynamics."""
    x, y, psi, u, v, r = s
    return (u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi), r,
            v * r / c - a * u + t1, -c * u * r - b * v, kappa * u * v - d * r + t2)


def rk4(s, t1, t2, h, p):
    k1 = rhs(s, t1, t2, *p)
    k2 = rhs([s[i] + 0.5 * h * k1[i] for i in range(6)], t1, t2, *p)
    k3 = rhs([s[i] + 0.5 * h * k2[i] for i in range(6)], t1, t2, *p)
    k4 = rhs([s[i] + h * k3[i] for i in range(6)], t1, t2, *p)
    return [s[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(6)]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--vehicle', default='auv')
    ap.add_argument('--dt', type=float, default=0.01)
    ap.add_argument('--duration', type=float, required=True)
    ap.add_argument('--rate', type=float, default=1.0)
    ap.add_argument('--model', type=float, nargs=5, required=True)       # a b c d kappa
    ap.add_argument('--limits', type=float, nargs=2, required=True)
    ap.add_argument('--initial', type=float, nargs=6, required=True)
    ap.add_argument('--wait-for-subscriber', type=float, default=20.0)
    ap.add_argument('--out', required=True)
    args = ap.parse_args()

    rclpy.init()
    node = rclpy.create_node('foreign_plant')
    v = args.vehicle
    odom_pub = node.create_publisher(Odometry, f'/{v}/odom', 10)
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    held = [0.0, 0.0]
    received = []
    now = [0]

    def on_command(channel, field):
        def cb(msg):
            held[channel] = field(msg.wrench)
            received.append((channel, msg.header.stamp.sec * 10 ** 9
                             + msg.header.stamp.nanosec, now[0], held[channel]))
        return cb

    subs = [node.create_subscription(WrenchStamped, f'/{v}/thruster/surge_force',
                                     on_command(0, lambda w: w.force.x), 10),
            node.create_subscription(WrenchStamped, f'/{v}/thruster/yaw_moment',
                                     on_command(1, lambda w: w.torque.z), 10)]
    # a simulator would not wait; this one does, for the controller on every topic, so
    # that its first commands are not lost to discovery
    deadline = time.monotonic() + args.wait_for_subscriber
    while (odom_pub.get_subscription_count() == 0
           or any(s.get_publisher_count() == 0 for s in subs)) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    s = list(args.initial)
    dt_ns = round(args.dt * 1e9)
    steps = round(args.duration / args.dt)
    states = []
    start = time.monotonic()
    for k in range(steps + 1):
        t_ns = k * dt_ns
        now[0] = t_ns
        stamp = divmod(t_ns, 10 ** 9)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = stamp
        clock_pub.publish(clock)
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        msg.header.frame_id, msg.child_frame_id = 'world', f'{v}/base_link'
        msg.pose.pose.position.x, msg.pose.pose.position.y = s[0], s[1]
        msg.pose.pose.orientation.z = math.sin(0.5 * s[2])
        msg.pose.pose.orientation.w = math.cos(0.5 * s[2])
        msg.twist.twist.linear.x, msg.twist.twist.linear.y = s[3], s[4]
        msg.twist.twist.angular.z = s[5]
        odom_pub.publish(msg)
        states.append(list(s))
        # take commands until this step's end on the wall clock, then integrate the step
        # with the last command of each channel (what a thruster does: hold it)
        wall_end = start + (k + 1) * args.dt / args.rate
        while True:
            left = wall_end - time.monotonic()
            if left <= 0:
                break
            rclpy.spin_once(node, timeout_sec=left)
        t1 = max(-args.limits[0], min(args.limits[0], held[0]))
        t2 = max(-args.limits[1], min(args.limits[1], held[1]))
        s = rk4(s, t1, t2, args.dt, args.model)
    wall = time.monotonic() - start
    with open(args.out, 'w') as f:
        json.dump({'dt': args.dt, 'states': states, 'received': received,
                   'wall': wall}, f)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
